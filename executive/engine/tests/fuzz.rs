//! Mutated copies of the shipped trees (every `trees/*.yaml`, read at test time) fed to the
//! loader, the builder and a few ticks: never a panic, and errors are always located.
//!
//! Leaf kinds are replaced by mocks (the engine does not depend on the actions crate; the
//! actions crate runs the same mutations against its real registry).

use std::path::{Path, PathBuf};

use catena_engine::{LoadOptions, Mission, MockSpec, Mocks, Registry, Status};
use proptest::prelude::*;

fn shipped() -> Vec<(PathBuf, String)> {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../trees"));
    let mut v: Vec<(PathBuf, String)> = std::fs::read_dir(dir)
        .expect("trees/ exists")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .filter_map(|p| std::fs::read_to_string(&p).ok().map(|t| (p, t)))
        .collect();
    v.sort();
    assert!(!v.is_empty());
    v
}

/// Every capitalised word: a superset of the leaf kinds used.
fn kinds(text: &str) -> Vec<String> {
    let mut k: Vec<String> = text
        .split(|c: char| !c.is_ascii_alphanumeric() && c != '_')
        .filter(|w| w.chars().next().is_some_and(|c| c.is_ascii_uppercase()))
        .map(str::to_string)
        .collect();
    k.sort();
    k.dedup();
    k
}

#[derive(Clone, Debug)]
enum Mutation {
    Delete(usize, usize),
    Insert(usize, String),
    DuplicateLine(usize),
    SwapLines(usize, usize),
    Reindent(usize, usize),
    Truncate(usize),
    ReplaceWord(usize, String),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let snippet = prop_oneof![
        Just(":".to_string()),
        Just("- ".to_string()),
        Just("{".to_string()),
        Just("}".to_string()),
        Just("[".to_string()),
        Just("]".to_string()),
        Just("\"".to_string()),
        Just("'".to_string()),
        Just("\n".to_string()),
        Just("  ".to_string()),
        Just("&a ".to_string()),
        Just("*a".to_string()),
        Just("{key}".to_string()),
        Just("\"{x}\"".to_string()),
        Just("-1".to_string()),
        Just("1e309".to_string()),
        Just("children: []".to_string()),
        Just("child: X".to_string()),
        Just("name: n".to_string()),
        Just("Sequence".to_string()),
        Just("Parallel".to_string()),
        Just("!!str".to_string()),
        Just("\t".to_string()),
        Just("#".to_string()),
        Just("null".to_string()),
        Just("ü".to_string()),
        "[a-zA-Z_{}\\[\\]:,\"' -]{1,8}",
    ];
    prop_oneof![
        (any::<usize>(), 1usize..20).prop_map(|(p, l)| Mutation::Delete(p, l)),
        (any::<usize>(), snippet.clone()).prop_map(|(p, s)| Mutation::Insert(p, s)),
        any::<usize>().prop_map(Mutation::DuplicateLine),
        (any::<usize>(), any::<usize>()).prop_map(|(a, b)| Mutation::SwapLines(a, b)),
        (any::<usize>(), 0usize..6).prop_map(|(l, d)| Mutation::Reindent(l, d)),
        any::<usize>().prop_map(Mutation::Truncate),
        (any::<usize>(), snippet).prop_map(|(p, s)| Mutation::ReplaceWord(p, s)),
    ]
}

fn apply(text: &str, m: &Mutation) -> String {
    let chars: Vec<char> = text.chars().collect();
    let n = chars.len().max(1);
    let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
    let nl = lines.len().max(1);
    match m {
        Mutation::Delete(p, l) => {
            let p = p % n;
            let e = (p + l).min(chars.len());
            chars[..p.min(chars.len())]
                .iter()
                .chain(&chars[e..])
                .collect()
        }
        Mutation::Insert(p, s) => {
            let p = p % (chars.len() + 1);
            chars[..p].iter().collect::<String>() + s + &chars[p..].iter().collect::<String>()
        }
        Mutation::DuplicateLine(l) => {
            if !lines.is_empty() {
                let l = l % nl;
                let dup = lines[l].clone();
                lines.insert(l, dup);
            }
            lines.join("\n")
        }
        Mutation::SwapLines(a, b) => {
            if !lines.is_empty() {
                lines.swap(a % nl, b % nl);
            }
            lines.join("\n")
        }
        Mutation::Reindent(l, d) => {
            if !lines.is_empty() {
                let l = l % nl;
                let t = lines[l].trim_start().to_string();
                lines[l] = " ".repeat(*d * 2) + &t;
            }
            lines.join("\n")
        }
        Mutation::Truncate(p) => chars[..p % n].iter().collect(),
        Mutation::ReplaceWord(p, s) => {
            let p = p % n;
            let start = chars[..p]
                .iter()
                .rposition(|c| c.is_whitespace())
                .map_or(0, |i| i + 1);
            let end = chars[p..]
                .iter()
                .position(|c| c.is_whitespace())
                .map_or(chars.len(), |i| p + i);
            chars[..start].iter().collect::<String>() + s + &chars[end..].iter().collect::<String>()
        }
    }
}

fn exercise(path: &Path, text: &str, kinds: &[String]) {
    let mut mocks = Mocks::new();
    for k in kinds {
        mocks.by_kind(
            k,
            MockSpec::new([Status::Running, Status::Success, Status::Failure]).halt_ticks(1),
        );
    }
    let reg = Registry::new();
    let opts = LoadOptions {
        mocks,
        ..Default::default()
    };
    match Mission::from_source(path, text, &reg, &opts) {
        Ok(m) => {
            if m.has_main() {
                match m.build(&reg, &opts) {
                    Ok(mut t) => {
                        for k in 0..20 {
                            let _ = t.tick(k as f64 * 0.5);
                        }
                        let _ = t.halt(10.0);
                        let _ = catena_engine::render::text(&t);
                        let _ = catena_engine::render::dot(&t);
                    }
                    Err(e) => check_located(path, &e),
                }
            }
        }
        Err(e) => check_located(path, &e),
    }
}

fn check_located(_path: &Path, e: &catena_engine::LoadError) {
    assert!(e.error_count() > 0, "an error result carries errors");
    for d in e.errors() {
        assert!(d.span.line >= 1 && d.span.col >= 1, "{d}");
        let shown = d.to_string();
        let file = d.span.file.to_string();
        assert!(shown.starts_with(&file), "{shown}");
        assert!(!file.is_empty(), "{shown}");
        assert!(shown.len() < 2000, "diagnostics stay short: {shown}");
    }
}

#[test]
fn shipped_trees_load_unmutated() {
    for (p, t) in shipped() {
        let k = kinds(&t);
        exercise(&p, &t, &k);
    }
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 2000, failure_persistence: None, ..ProptestConfig::default() })]
    #[test]
    fn mutated_shipped_trees_never_panic(file in any::<usize>(), muts in proptest::collection::vec(mutation(), 1..4)) {
        let files = shipped();
        let (path, text) = &files[file % files.len()];
        let k = kinds(text);
        let mut t = text.clone();
        for m in &muts {
            t = apply(&t, m);
        }
        exercise(path, &t, &k);
    }
}

#[test]
fn pathological_inputs() {
    let p = Path::new("x.yaml");
    for text in [
        "",
        "\0",
        "---\n---\n",
        "main: &a [*a]",
        "main: *nope",
        "[".repeat(10_000).as_str(),
        "main:\n".repeat(3).as_str(),
        "main: { Sequence: [",
        "main: !!binary aGVsbG8=",
        "main: { Repeat: { num_cycles: 99999999999999999999999, child: A } }",
        "main: { Timeout: { timeout_s: .nan, child: A } }",
        "main: { Timeout: { timeout_s: \"{t}\", child: A } }\nblackboard: { t: .inf }",
        "include: [/]\nmain: A",
        "include: [.]\nmain: A",
        "include: [\"\"]",
        "include: [x.yaml]\nmain: A",
    ] {
        exercise(p, text, &["A".to_string()]);
    }
}
