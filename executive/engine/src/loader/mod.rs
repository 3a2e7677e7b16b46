//! Loading missions: YAML files (with includes) -> checked [`Mission`] -> runnable [`Tree`].
//!
//! Every problem is collected and reported at once as `file:line:col: message`.

pub(crate) mod ast;
pub(crate) mod build;
pub(crate) mod check;

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};
use std::sync::Arc;

use crate::builtin;
use crate::diag::{did_you_mean, sort_diagnostics, Diagnostic, LoadError, Span};
use crate::mock::Mocks;
use crate::registry::Registry;
use crate::tree::Tree;
use crate::value::Value;
use crate::yaml::YNode;
use ast::{MissionDoc, SubtreeAst};

/// Most files one mission may include (transitively).
const MAX_FILES: usize = 256;

/// Options for loading and building.
#[derive(Clone, Default)]
pub struct LoadOptions {
    /// Initial blackboard values that replace the mission's (`--set KEY=VALUE`).
    pub overrides: Vec<(String, Value)>,
    /// Leaves to replace by scripted mocks.
    pub mocks: Mocks,
    /// Keys written from outside the tree (by the launcher), so reading them is no warning.
    pub external_keys: Vec<String>,
    /// An override of a key the mission never uses is an error, not a warning (`catena run`:
    /// a misspelt `--set` must not run the mission with the value it meant to change).
    pub strict_overrides: bool,
}

impl LoadOptions {
    pub fn with_overrides(overrides: Vec<(String, Value)>) -> Self {
        LoadOptions {
            overrides,
            ..Default::default()
        }
    }
}

/// A loaded and checked mission: its files, trees and initial values.
pub struct Mission {
    name: String,
    description: String,
    file: PathBuf,
    docs: Vec<MissionDoc>,
    initial: BTreeMap<String, Value>,
    warnings: Vec<Diagnostic>,
    leaf_kinds: BTreeSet<String>,
}

fn display_path(p: &Path) -> Arc<str> {
    Arc::from(p.to_string_lossy().as_ref())
}

fn yaml_files_near(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> = std::fs::read_dir(dir)
        .map(|rd| {
            rd.filter_map(Result::ok)
                .filter_map(|e| e.file_name().into_string().ok())
                .filter(|n| n.ends_with(".yaml") || n.ends_with(".yml"))
                .collect()
        })
        .unwrap_or_default();
    v.sort();
    v
}

/// Reads and parses one file; a problem is recorded and gives `None`.
fn read_doc(
    path: &Path,
    text: Option<&str>,
    extra_keys: &[&str],
    d: &mut Vec<Diagnostic>,
) -> Option<MissionDoc> {
    let file = display_path(path);
    let owned;
    let text = match text {
        Some(t) => t,
        None => match crate::diag::read_source(path, &file) {
            Ok(t) => {
                owned = t;
                &owned
            }
            Err(e) => {
                d.push(e);
                return None;
            }
        },
    };
    match crate::yaml::parse_with(text, &file) {
        Ok(root) => Some(ast::parse_mission(
            root.as_ref(),
            &file,
            path.to_path_buf(),
            extra_keys,
            d,
        )),
        Err(e) => {
            d.push(e);
            None
        }
    }
}

impl Mission {
    /// Loads `path` and its includes and checks every tree.
    pub fn load(
        path: &Path,
        registry: &Registry,
        opts: &LoadOptions,
    ) -> Result<Mission, LoadError> {
        Self::load_inner(path, None, None, &[], registry, opts)
    }

    /// Like [`Mission::load`], with the main file's text given (includes are read from disk
    /// relative to `path`).
    pub fn from_source(
        path: &Path,
        text: &str,
        registry: &Registry,
        opts: &LoadOptions,
    ) -> Result<Mission, LoadError> {
        Self::load_inner(path, Some(text), None, &[], registry, opts)
    }

    /// From an already parsed document whose other top-level keys are `extra_keys` (test files).
    pub(crate) fn from_yaml(
        path: &Path,
        root: &YNode,
        extra_keys: &[&str],
        registry: &Registry,
        opts: &LoadOptions,
    ) -> Result<Mission, LoadError> {
        Self::load_inner(path, None, Some(root), extra_keys, registry, opts)
    }

    fn load_inner(
        path: &Path,
        text: Option<&str>,
        root: Option<&YNode>,
        extra_keys: &[&str],
        registry: &Registry,
        opts: &LoadOptions,
    ) -> Result<Mission, LoadError> {
        let mut d: Vec<Diagnostic> = Vec::new();
        let first = match root {
            Some(r) => Some(ast::parse_mission(
                Some(r),
                &display_path(path),
                path.to_path_buf(),
                extra_keys,
                &mut d,
            )),
            None => read_doc(path, text, extra_keys, &mut d),
        };
        let Some(first) = first else {
            return Err(LoadError::new(d));
        };
        // Includes, breadth first; a file included twice is read once.
        let mut docs = vec![first];
        let mut seen: BTreeSet<PathBuf> = BTreeSet::new();
        seen.insert(std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf()));
        let mut i = 0;
        while i < docs.len() {
            let includes = docs[i].includes.clone();
            let dir = docs[i]
                .path
                .parent()
                .map(Path::to_path_buf)
                .unwrap_or_default();
            for (inc, span) in includes {
                let p = dir.join(&inc);
                let canon = match std::fs::canonicalize(&p) {
                    Ok(c) => c,
                    Err(_) => {
                        let near = yaml_files_near(&dir);
                        d.push(Diagnostic::error(
                            &span,
                            format!(
                                "include '{inc}' does not exist ({}){}",
                                p.display(),
                                did_you_mean(&inc, near.iter().map(String::as_str))
                            ),
                        ));
                        continue;
                    }
                };
                if !seen.insert(canon) {
                    continue;
                }
                if docs.len() >= MAX_FILES {
                    d.push(Diagnostic::error(
                        &span,
                        format!("more than {MAX_FILES} included files"),
                    ));
                    break;
                }
                if let Some(doc) = read_doc(&p, None, &[], &mut d) {
                    if let Some(m) = &doc.main {
                        d.push(Diagnostic::warning(
                            &m.kind_span,
                            "the main tree of an included file is not used (only its subtrees and blackboard)",
                        ));
                    }
                    docs.push(doc);
                }
            }
            i += 1;
        }

        // Subtrees of all files; names unique and not shadowing node kinds.
        let mut subtrees: BTreeMap<String, &SubtreeAst> = BTreeMap::new();
        for doc in &docs {
            for st in &doc.subtrees {
                if builtin::find(&st.name).is_some() || registry.get(&st.name).is_some() {
                    d.push(Diagnostic::error(
                        &st.span,
                        format!("subtree '{}' has the name of a node kind", st.name),
                    ));
                } else if let Some(prev) = subtrees.get(&st.name) {
                    d.push(Diagnostic::error(
                        &st.span,
                        format!(
                            "subtree '{}' is defined twice (first at {})",
                            st.name, prev.span
                        ),
                    ));
                } else {
                    subtrees.insert(st.name.clone(), st);
                }
            }
        }

        // Initial values: overrides, then the main file, then includes in order.
        let mut initial: BTreeMap<String, Value> = BTreeMap::new();
        for (k, v) in &opts.overrides {
            initial.insert(k.clone(), v.clone());
        }
        for doc in &docs {
            for (k, _, v) in &doc.blackboard {
                initial.entry(k.clone()).or_insert_with(|| v.clone());
            }
        }

        let mock_targets: BTreeSet<String> = opts.mocks.targets().map(str::to_string).collect();
        let mut checker = check::Checker {
            registry,
            subtrees: &subtrees,
            mock_targets: &mock_targets,
            initial: &initial,
            diags: Vec::new(),
            reads: Vec::new(),
            writes: BTreeSet::new(),
            uses: BTreeMap::new(),
            leaf_kinds: BTreeMap::new(),
            own_nodes: BTreeMap::new(),
            main_span: docs[0].main.as_ref().map(|m| m.kind_span.clone()),
            subtree_ranges: BTreeMap::new(),
        };
        checker.infer_subtree_ranges();
        if let Some(main) = &docs[0].main {
            checker.check_tree(main, None, None);
        }
        for st in subtrees.values() {
            if let Some(m) = &st.main {
                checker.check_tree(m, Some(st.name.clone()), Some(st));
            }
        }
        checker.check_structure();
        checker
            .writes
            .extend(opts.mocks.output_keys().map(str::to_string));
        checker.writes.extend(opts.external_keys.iter().cloned());
        checker.key_warnings();
        // An override of a key the mission never mentions is most likely a typo.
        let mut used: BTreeSet<&str> = checker.reads.iter().map(|(k, _)| k.as_str()).collect();
        used.extend(checker.writes.iter().map(String::as_str));
        let declared: BTreeSet<&str> = docs
            .iter()
            .flat_map(|doc| doc.blackboard.iter().map(|(k, _, _)| k.as_str()))
            .collect();
        used.extend(declared.iter().copied());
        let mut unused_overrides = Vec::new();
        for (k, _) in &opts.overrides {
            if !used.contains(k.as_str()) {
                let diagnostic = if opts.strict_overrides {
                    Diagnostic::error
                } else {
                    Diagnostic::warning
                };
                unused_overrides.push(diagnostic(
                    &Span::file_start(&docs[0].file),
                    format!(
                        "initial value for '{k}' given, but the mission does not use this key{}",
                        did_you_mean(k, used.iter().copied())
                    ),
                ));
            }
        }
        checker.diags.extend(unused_overrides);
        let leaf_kinds = checker.reachable_leaf_kinds();
        d.append(&mut checker.diags);
        sort_diagnostics(&mut d);
        if d.iter().any(Diagnostic::is_error) {
            return Err(LoadError::new(d));
        }
        let first = &docs[0];
        let name = first
            .mission
            .clone()
            .filter(|m| !m.is_empty())
            .unwrap_or_else(|| {
                path.file_stem()
                    .map(|s| s.to_string_lossy().trim_end_matches(".test").to_string())
                    .unwrap_or_else(|| "mission".to_string())
            });
        Ok(Mission {
            name,
            description: first.description.clone().unwrap_or_default(),
            file: path.to_path_buf(),
            initial,
            warnings: d,
            leaf_kinds,
            docs,
        })
    }

    pub fn name(&self) -> &str {
        &self.name
    }
    pub fn description(&self) -> &str {
        &self.description
    }
    pub fn file(&self) -> &Path {
        &self.file
    }
    /// Whether the file has a `main:` tree (files with only subtrees are libraries).
    pub fn has_main(&self) -> bool {
        self.docs[0].main.is_some()
    }
    /// Warnings found while loading.
    pub fn warnings(&self) -> &[Diagnostic] {
        &self.warnings
    }
    /// Registered leaf kinds used by the main tree (through its subtrees too), in name order.
    pub fn leaf_kinds(&self) -> &BTreeSet<String> {
        &self.leaf_kinds
    }
    /// Initial blackboard values (overrides applied).
    pub fn initial_blackboard(&self) -> &BTreeMap<String, Value> {
        &self.initial
    }
    /// Names of the subtrees defined in the file and its includes.
    pub fn subtree_names(&self) -> Vec<String> {
        let mut v: Vec<String> = self
            .docs
            .iter()
            .flat_map(|d| d.subtrees.iter().map(|s| s.name.clone()))
            .collect();
        v.sort();
        v
    }
    /// Every file read (the mission file first).
    pub fn files(&self) -> Vec<PathBuf> {
        self.docs.iter().map(|d| d.path.clone()).collect()
    }

    /// Fails, located at the file's start, when the mission file has no `main:` tree (it only
    /// defines subtrees for others to include): what [`Mission::build`] would refuse, without
    /// building.
    pub fn check_runnable(&self) -> Result<(), LoadError> {
        match self.docs[0].main {
            Some(_) => Ok(()),
            None => Err(self.no_main()),
        }
    }

    fn no_main(&self) -> LoadError {
        LoadError::new(vec![Diagnostic::error(
            &Span::file_start(&self.docs[0].file),
            "no main: tree to run (this file only defines subtrees)",
        )])
    }

    /// Builds a runnable tree. The registry's factories are called once per leaf; mocks in
    /// `opts` replace leaves (they must also have been given to `load`).
    pub fn build(&self, registry: &Registry, opts: &LoadOptions) -> Result<Tree, LoadError> {
        let first = &self.docs[0];
        let Some(main) = &first.main else {
            return Err(self.no_main());
        };
        let mut subtrees: BTreeMap<String, &SubtreeAst> = BTreeMap::new();
        for doc in &self.docs {
            for st in &doc.subtrees {
                subtrees.entry(st.name.clone()).or_insert(st);
            }
        }
        let mock_targets: BTreeSet<String> = opts.mocks.targets().map(str::to_string).collect();
        let mut b = build::Builder {
            registry,
            subtrees: &subtrees,
            mocks: &opts.mocks,
            mock_targets: &mock_targets,
            bb: crate::blackboard::Blackboard::new(),
            errors: Vec::new(),
        };
        for (k, v) in &self.initial {
            b.bb.set(k, v.clone());
        }
        let root_path: Arc<str> = Arc::from(build::root_segment(main));
        let root = b.build(main, root_path, &build::Scope::default(), 0);
        match root {
            Some(root) if b.errors.is_empty() => Ok(Tree {
                name: self.name.clone(),
                root,
                bb: b.bb,
                ticks: 0,
                observer: None,
                warnings: self.warnings.clone(),
                leaf_kinds: self.leaf_kinds.clone(),
            }),
            _ => {
                let mut e = b.errors;
                if e.is_empty() {
                    e.push(Diagnostic::error(
                        &main.kind_span,
                        "the tree could not be built",
                    ));
                }
                Err(LoadError::new(e))
            }
        }
    }
}

/// Loads, checks and builds in one go (what `catena run` does).
pub fn load_tree(path: &Path, registry: &Registry, opts: &LoadOptions) -> Result<Tree, LoadError> {
    Mission::load(path, registry, opts)?.build(registry, opts)
}
