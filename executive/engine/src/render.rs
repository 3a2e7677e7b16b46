//! `catena show`: a tree as indented text or as Graphviz.

use std::fmt::Write as _;

use crate::node::Category;
use crate::tree::{NodeInfo, Tree};

fn label(n: &NodeInfo) -> String {
    let mut s = n.kind.to_string();
    if let Some(name) = &n.name {
        let _ = write!(s, " \"{name}\"");
    }
    match n.category {
        Category::SubTree => s.push_str(" (subtree)"),
        Category::Mock => s.push_str(" (mock)"),
        _ => {}
    }
    if !n.params.is_empty() {
        let p: Vec<String> = n.params.iter().map(|(k, v)| format!("{k}: {v}")).collect();
        let _ = write!(s, "  {{ {} }}", p.join(", "));
    }
    s
}

/// Indented tree, subtrees expanded under their use:
///
/// ```text
/// Sequence "search-then-wait"
/// ├── Wait  { duration_s: 2.0 }
/// └── RetryUntilSuccessful  { num_attempts: 3 }
///     └── CheckBlackboard  { key: "{altitude_m}", op: ">", value: 1.0 }
/// ```
pub fn text(tree: &Tree) -> String {
    let nodes = tree.nodes();
    let mut out = String::new();
    // For each depth, whether the ancestor at that depth has later siblings.
    let mut open: Vec<bool> = Vec::new();
    for (i, n) in nodes.iter().enumerate() {
        let last = !nodes[i + 1..]
            .iter()
            .take_while(|m| m.depth >= n.depth)
            .any(|m| m.depth == n.depth);
        open.truncate(n.depth);
        if n.depth > 0 {
            for d in 1..n.depth {
                out.push_str(if open.get(d).copied().unwrap_or(false) {
                    "│   "
                } else {
                    "    "
                });
            }
            out.push_str(if last { "└── " } else { "├── " });
        }
        out.push_str(&label(n));
        out.push('\n');
        open.push(!last);
    }
    out
}

fn dot_escape(s: &str) -> String {
    s.replace('\\', "\\\\")
        .replace('"', "\\\"")
        .replace('\n', "\\n")
}

/// Graphviz `digraph`: controls as boxes, decorators as rounded boxes, actions as ellipses,
/// conditions as dashed ellipses, subtree uses as 3-D boxes, mocks as dotted ellipses.
pub fn dot(tree: &Tree) -> String {
    let nodes = tree.nodes();
    let mut out = String::new();
    let _ = writeln!(out, "digraph \"{}\" {{", dot_escape(tree.name()));
    out.push_str("  rankdir=TB;\n  node [fontname=\"Helvetica\", fontsize=11];\n");
    let mut parents: Vec<usize> = Vec::new();
    for (i, n) in nodes.iter().enumerate() {
        let (shape, style) = match n.category {
            Category::Control => ("box", "solid"),
            Category::Decorator => ("box", "rounded"),
            Category::Action => ("ellipse", "solid"),
            Category::Condition => ("ellipse", "dashed"),
            Category::SubTree => ("box3d", "solid"),
            Category::Mock => ("ellipse", "dotted"),
        };
        // Lines of the label, joined with Graphviz's `\n` escape.
        let mut lines = vec![dot_escape(&n.kind)];
        if let Some(name) = &n.name {
            lines.push(dot_escape(name));
        }
        for (k, v) in &n.params {
            lines.push(dot_escape(&format!("{k}: {v}")));
        }
        let _ = writeln!(
            out,
            "  n{i} [label=\"{}\", shape={shape}, style={style}];",
            lines.join("\\n")
        );
        parents.truncate(n.depth);
        if let Some(p) = parents.last() {
            let _ = writeln!(out, "  n{p} -> n{i};");
        }
        parents.push(i);
    }
    out.push_str("}\n");
    out
}

#[cfg(test)]
mod tests {
    use crate::{LoadOptions, Mission, MockSpec, Mocks, Registry, Status};
    use std::path::Path;

    fn tree() -> crate::Tree {
        let mut m = Mocks::new();
        m.by_kind("Leaf", MockSpec::new([Status::Success]));
        let opts = LoadOptions {
            mocks: m,
            ..Default::default()
        };
        let reg = Registry::new();
        Mission::from_source(
            Path::new("r.yaml"),
            "main: { Sequence: { name: root, children: [ { Leaf: { say: \"a \\\"b\\\"\" } }, { Inverter: { child: Leaf } } ] } }",
            &reg,
            &opts,
        )
        .and_then(|mi| mi.build(&reg, &opts))
        .unwrap_or_else(|e| panic!("{e}"))
    }

    #[test]
    fn text_is_an_indented_tree() {
        assert_eq!(
            super::text(&tree()),
            "Sequence \"root\"\n├── Leaf (mock)  { say: \"a \\\"b\\\"\" }\n└── Inverter\n    └── Leaf (mock)\n"
        );
    }

    #[test]
    fn dot_is_one_line_per_node_and_edge() {
        let d = super::dot(&tree());
        assert!(d.starts_with("digraph \"r\" {"), "{d}");
        assert!(
            d.contains("n0 [label=\"Sequence\\nroot\", shape=box, style=solid];"),
            "{d}"
        );
        assert!(
            d.contains("n0 -> n1;") && d.contains("n0 -> n2;") && d.contains("n2 -> n3;"),
            "{d}"
        );
        assert!(
            d.contains("label=\"Leaf\\nsay: \\\"a \\\\\\\"b\\\\\\\"\\\"\""),
            "{d}"
        );
        assert_eq!(d.lines().count(), 3 + 4 + 3 + 1, "{d}");
    }
}
