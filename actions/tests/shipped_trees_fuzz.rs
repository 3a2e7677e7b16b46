//! Mutated copies of every shipped tree (`trees/*.yaml`, read at test time) loaded with the
//! real registry (generic and vehicle leaves, disconnected vehicle link), built and ticked:
//! never a panic; every error is located. Mutations come from a fixed-seed generator, so a
//! failure reproduces.

use std::path::{Path, PathBuf};

use catena_engine::{LoadOptions, Mission};

struct Lcg(u64);
impl Lcg {
    fn next(&mut self) -> u64 {
        // Knuth's MMIX constants.
        self.0 = self
            .0
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        self.0 >> 33
    }
    fn below(&mut self, n: usize) -> usize {
        (self.next() % n.max(1) as u64) as usize
    }
}

const SNIPPETS: &[&str] = &[
    ":",
    "- ",
    "{",
    "}",
    "[",
    "]",
    "\"",
    "'",
    "\n",
    "  ",
    "&a ",
    "*a",
    "\"{x}\"",
    "-1",
    "0",
    "1e309",
    "-.inf",
    ".nan",
    "children: []",
    "child: AlwaysSuccess",
    "name: n",
    "Sequence",
    "Parallel",
    "Wait",
    "\t",
    "#",
    "null",
    "[[0, 0]]",
    "[1, 2, 3]",
    "true",
    "\"{area}\"",
    "-0.5",
    "99999999",
];

fn shipped() -> Vec<(PathBuf, String)> {
    let dir = Path::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../trees"));
    let mut v: Vec<(PathBuf, String)> = std::fs::read_dir(dir)
        .expect("trees/")
        .filter_map(Result::ok)
        .map(|e| e.path())
        .filter(|p| p.extension().is_some_and(|x| x == "yaml"))
        .filter_map(|p| std::fs::read_to_string(&p).ok().map(|t| (p, t)))
        .collect();
    v.sort();
    v
}

fn mutate(text: &str, rng: &mut Lcg) -> String {
    let mut s: Vec<char> = text.chars().collect();
    for _ in 0..1 + rng.below(3) {
        let n = s.len();
        match rng.below(5) {
            0 if n > 0 => {
                let p = rng.below(n);
                let l = 1 + rng.below(15);
                s.drain(p..(p + l).min(n));
            }
            1 | 2 => {
                let p = rng.below(n + 1);
                let snip = SNIPPETS[rng.below(SNIPPETS.len())];
                s.splice(p..p, snip.chars());
            }
            3 => {
                // Replace a number or word with a snippet.
                let p = rng.below(n.max(1));
                let end = s[p.min(n)..]
                    .iter()
                    .position(|c| c.is_whitespace() || *c == ',')
                    .map_or(n, |i| p + i);
                let snip = SNIPPETS[rng.below(SNIPPETS.len())];
                s.splice(p.min(n)..end, snip.chars());
            }
            _ => {
                let lines: Vec<String> = s
                    .iter()
                    .collect::<String>()
                    .lines()
                    .map(str::to_string)
                    .collect();
                if lines.len() > 1 {
                    let mut lines = lines;
                    let a = rng.below(lines.len());
                    let b = rng.below(lines.len());
                    lines.swap(a, b);
                    s = lines.join("\n").chars().collect();
                }
            }
        }
    }
    s.into_iter().collect()
}

fn exercise(path: &Path, text: &str) -> bool {
    let reg = catena_actions::standard_registry();
    let opts = LoadOptions::default();
    let result = Mission::from_source(path, text, &reg, &opts).and_then(|m| {
        if !m.has_main() {
            return Ok(None);
        }
        m.build(&reg, &opts).map(Some)
    });
    match result {
        Ok(Some(mut tree)) => {
            for k in 0..30 {
                let _ = tree.tick(k as f64 * 0.1);
            }
            let _ = tree.halt(3.0);
            let _ = tree.halt(3.1);
            true
        }
        Ok(None) => true,
        Err(e) => {
            assert!(e.error_count() > 0);
            for d in e.errors() {
                assert!(d.span.line >= 1 && d.span.col >= 1, "{d}");
            }
            false
        }
    }
}

#[test]
fn shipped_trees_are_valid() {
    for (p, t) in shipped() {
        assert!(exercise(&p, &t), "{} must load", p.display());
    }
}

#[test]
fn mutated_shipped_trees_never_panic() {
    let files = shipped();
    assert!(!files.is_empty());
    let mut rng = Lcg(0x5eed_cafe);
    let mut loaded = 0;
    let cases = 3000;
    for _ in 0..cases {
        let (p, t) = &files[rng.below(files.len())];
        let m = mutate(t, &mut rng);
        if exercise(p, &m) {
            loaded += 1;
        }
    }
    // Many mutations (comments, values) keep the tree valid: those were ticked too.
    assert!(loaded > 100, "only {loaded} of {cases} mutations loaded");
}
