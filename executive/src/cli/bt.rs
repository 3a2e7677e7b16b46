//! `catena validate | show | nodes | test`: mission files and their tests, without a vehicle.
//!
//! Diagnostics (`file:line:col: error: message`) go to stderr, results to stdout. Exit code 1
//! when any file has an error or any test fails.

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use anyhow::Context as _;
use catena_engine::{node_kinds, parse_set, LoadOptions, Mission, PortDir, Registry};

#[derive(clap::Args)]
pub struct ValidateArgs {
    /// Mission files (a directory means every *.yaml in it).
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
    /// Override an initial blackboard value (VALUE is YAML), as `catena run` does.
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(clap::Args)]
pub struct ShowArgs {
    pub file: PathBuf,
    /// Print Graphviz instead of an indented tree.
    #[arg(long)]
    pub dot: bool,
    /// Override an initial blackboard value (VALUE is YAML).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub set: Vec<String>,
}

#[derive(clap::Args)]
pub struct NodesArgs {
    /// Print JSON instead of text.
    #[arg(long)]
    pub json: bool,
    /// Only these kinds.
    pub kinds: Vec<String>,
}

#[derive(clap::Args)]
pub struct TestArgs {
    /// Test files (*.test.yaml); a directory means every *.test.yaml below it.
    #[arg(required = true)]
    pub files: Vec<PathBuf>,
}

fn registry() -> Registry {
    catena_actions::standard_registry()
}

fn overrides(set: &[String]) -> anyhow::Result<LoadOptions> {
    let mut o = Vec::new();
    for s in set {
        o.push(parse_set(s).map_err(anyhow::Error::msg)?);
    }
    Ok(LoadOptions::with_overrides(o))
}

/// Files, with directories expanded (sorted): `*.yaml` directly inside for missions,
/// `*.test.yaml` at any depth for tests.
fn expand(files: &[PathBuf], tests: bool) -> anyhow::Result<Vec<PathBuf>> {
    let mut out = Vec::new();
    for f in files {
        if f.is_dir() {
            let mut found = Vec::new();
            let mut dirs = vec![f.clone()];
            while let Some(d) = dirs.pop() {
                let rd =
                    std::fs::read_dir(&d).with_context(|| format!("reading {}", d.display()))?;
                for e in rd {
                    let p = e?.path();
                    let name = p
                        .file_name()
                        .map(|n| n.to_string_lossy().to_string())
                        .unwrap_or_default();
                    if p.is_dir() {
                        if tests {
                            dirs.push(p);
                        }
                    } else {
                        let is_test = name.ends_with(".test.yaml");
                        let wanted = if tests {
                            is_test
                        } else {
                            name.ends_with(".yaml") && !is_test
                        };
                        if wanted {
                            found.push(p);
                        }
                    }
                }
            }
            found.sort();
            if found.is_empty() {
                anyhow::bail!(
                    "{}: no {} files",
                    f.display(),
                    if tests { "*.test.yaml" } else { "*.yaml" }
                );
            }
            out.extend(found);
        } else {
            out.push(f.clone());
        }
    }
    Ok(out)
}

pub fn validate(a: ValidateArgs) -> anyhow::Result<ExitCode> {
    let reg = registry();
    let opts = overrides(&a.set)?;
    let mut bad = 0;
    let files = expand(&a.files, false)?;
    for f in &files {
        match Mission::load(f, &reg, &opts) {
            Ok(m) => {
                for w in m.warnings() {
                    eprintln!("{w}");
                }
                if !m.has_main() {
                    outln!(
                        "ok {}: library of {} ({})",
                        f.display(),
                        count(m.subtree_names().len(), "subtree"),
                        count(m.warnings().len(), "warning")
                    );
                    continue;
                }
                match m.build(&reg, &opts) {
                    Ok(tree) => {
                        let leaves: Vec<&str> = m.leaf_kinds().iter().map(String::as_str).collect();
                        outln!(
                            "ok {}: mission '{}', {}, leaves: {} ({})",
                            f.display(),
                            m.name(),
                            count(tree.node_count(), "node"),
                            if leaves.is_empty() {
                                "none".to_string()
                            } else {
                                leaves.join(", ")
                            },
                            count(m.warnings().len(), "warning")
                        );
                    }
                    Err(e) => {
                        bad += 1;
                        report_failed(f, &e)?;
                    }
                }
            }
            Err(e) => {
                bad += 1;
                report_failed(f, &e)?;
            }
        }
    }
    Ok(if bad == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}

/// The diagnostics on stderr, the verdict on stdout.
fn report_failed(file: &Path, e: &catena_engine::LoadError) -> Result<(), super::StdoutError> {
    eprintln!("{e}");
    outln!(
        "FAILED {}: {}",
        file.display(),
        count(e.error_count(), "error")
    );
    Ok(())
}

/// `1 error`, `2 errors`.
fn count(n: usize, noun: &str) -> String {
    if n == 1 {
        format!("1 {noun}")
    } else {
        format!("{n} {noun}s")
    }
}

fn load(
    file: &Path,
    set: &[String],
) -> anyhow::Result<Result<(Mission, catena_engine::Tree), catena_engine::LoadError>> {
    let reg = registry();
    let opts = overrides(set)?;
    Ok(Mission::load(file, &reg, &opts).and_then(|m| {
        let t = m.build(&reg, &opts)?;
        Ok((m, t))
    }))
}

pub fn show(a: ShowArgs) -> anyhow::Result<ExitCode> {
    match load(&a.file, &a.set)? {
        Ok((m, tree)) => {
            for w in m.warnings() {
                eprintln!("{w}");
            }
            if a.dot {
                out!("{}", catena_engine::render::dot(&tree));
            } else {
                let desc = m
                    .description()
                    .split_whitespace()
                    .collect::<Vec<_>>()
                    .join(" ");
                outln!(
                    "mission {}{}",
                    m.name(),
                    if desc.is_empty() {
                        String::new()
                    } else {
                        format!(": {desc}")
                    }
                );
                let bb = m.initial_blackboard();
                if !bb.is_empty() {
                    let kv: Vec<String> = bb.iter().map(|(k, v)| format!("{k}: {v}")).collect();
                    outln!("blackboard {{ {} }}", kv.join(", "));
                }
                out!("{}", catena_engine::render::text(&tree));
            }
            Ok(ExitCode::SUCCESS)
        }
        Err(e) => {
            eprintln!("{e}");
            Ok(ExitCode::FAILURE)
        }
    }
}

pub fn nodes(a: NodesArgs) -> anyhow::Result<ExitCode> {
    let reg = registry();
    let mut kinds = node_kinds(&reg);
    if !a.kinds.is_empty() {
        for k in &a.kinds {
            if !kinds.iter().any(|i| &i.name == k) {
                let names: Vec<&str> = kinds.iter().map(|i| i.name.as_str()).collect();
                anyhow::bail!(
                    "unknown node kind '{k}'{}",
                    catena_engine::did_you_mean(k, names)
                );
            }
        }
        kinds.retain(|i| a.kinds.contains(&i.name));
    }
    if a.json {
        let v: Vec<serde_json::Value> = kinds
            .iter()
            .map(|k| {
                serde_json::json!({
                    "name": k.name,
                    "category": k.category.as_str(),
                    "doc": k.doc,
                    "children": k.children,
                    "ports": k.ports.iter().map(|p| serde_json::json!({
                        "name": p.name,
                        "direction": p.dir.as_str(),
                        "type": p.ty.name(),
                        "required": p.required && p.default.is_none(),
                        "default": p.default,
                        "range": p.range.map(|(lo, hi)| [lo, hi]),
                        "doc": p.doc,
                    })).collect::<Vec<_>>(),
                })
            })
            .collect();
        outln!("{}", serde_json::to_string_pretty(&v)?);
        return Ok(ExitCode::SUCCESS);
    }
    for k in &kinds {
        let children = match k.children.as_str() {
            "0" => String::new(),
            c => format!(", children {c}"),
        };
        outln!("{} ({}{children})", k.name, k.category.as_str());
        outln!("    {}", k.doc);
        for p in &k.ports {
            let dir = match p.dir {
                PortDir::In => "in   ",
                PortDir::Out => "out  ",
                PortDir::InOut => "inout",
            };
            let req = match (&p.default, p.required) {
                (Some(d), _) => format!(" = {d}"),
                (None, true) => " (required)".to_string(),
                (None, false) => " (optional)".to_string(),
            };
            let range = p
                .range
                .map(|(lo, hi)| format!(" in {lo}..={hi}"))
                .unwrap_or_default();
            outln!("    {dir} {}: {}{req}{range}  {}", p.name, p.ty, p.doc);
        }
    }
    Ok(ExitCode::SUCCESS)
}

pub fn test(a: TestArgs) -> anyhow::Result<ExitCode> {
    let reg = registry();
    let files = expand(&a.files, true)?;
    let (mut passed, mut failed) = (0, 0);
    for f in &files {
        let outcome = catena_engine::testfile::run_test_file(f, &reg);
        out!("{}", outcome.report());
        if outcome.passed() {
            passed += 1;
        } else {
            failed += 1;
        }
    }
    outln!("{passed} passed, {failed} failed");
    Ok(if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    })
}
