//! Node-ticks per second for a ~1,000-node tree of mixed controls, decorators and leaves.
//!
//! Run: `cargo bench -p catena-engine --bench tick`. Criterion reports the throughput in
//! node-ticks per second (elements/s); the time per node-tick is its inverse.

use std::path::Path;

use catena_engine::{
    Leaf, LeafCtx, LeafKind, LeafResult, LoadOptions, Mission, PortSpec, PortType, Registry,
    Status, Tree,
};
use criterion::{black_box, criterion_group, criterion_main, Criterion, Throughput};

/// A condition reading a port: succeeds while `{level} > threshold`.
struct Above;
impl Leaf for Above {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let v: f64 = ctx.input("value")?;
        let t: f64 = ctx.input("threshold")?;
        Ok(if v > t {
            Status::Success
        } else {
            Status::Failure
        })
    }
}

/// An action that runs for `period` ticks, then succeeds.
struct Busy {
    left: u32,
}
impl Leaf for Busy {
    fn start(&mut self, _ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.left = 3;
        Ok(Status::Running)
    }
    fn running(&mut self, _ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.left -= 1;
        Ok(if self.left == 0 {
            Status::Success
        } else {
            Status::Running
        })
    }
}

struct Done;
impl Leaf for Done {
    fn start(&mut self, _ctx: &mut LeafCtx<'_>) -> LeafResult {
        Ok(Status::Success)
    }
}

fn registry() -> Registry {
    let mut r = Registry::new();
    r.register(
        LeafKind::condition("Above", "", |_| Ok(Box::new(Above)))
            .port(PortSpec::input("value", PortType::F64, ""))
            .port(PortSpec::input("threshold", PortType::F64, "").with_default(0.0)),
    )
    .expect("register");
    r.register(LeafKind::action("Busy", "", |_| {
        Ok(Box::new(Busy { left: 0 }))
    }))
    .expect("register");
    r.register(LeafKind::action("Done", "", |_| Ok(Box::new(Done))))
        .expect("register");
    r
}

/// A tree of about `n` nodes of which most are ticked on every tick, as in a mission where
/// several behaviours run side by side: Parallel nodes with three branches and an action;
/// branches are ReactiveSequence / ReactiveFallback / Sequence nodes whose first children are
/// conditions (a blackboard reference, a literal, an inverted one; passing in sequences,
/// failing in fallbacks) and whose last child is the next Parallel, or an action that runs for
/// 3 ticks and restarts.
fn mission_yaml(n: usize) -> String {
    const BRANCHES: [&str; 3] = ["ReactiveSequence", "ReactiveFallback", "Sequence"];
    fn cond(fallback_like: bool, slot: usize) -> &'static str {
        match (fallback_like, slot % 3) {
            (false, 0) => "{ Above: { value: \"{level}\" } }",
            (false, 1) => "{ Above: { value: 2.0, threshold: 1.0 } }",
            (false, _) => {
                "{ Inverter: { child: { Above: { value: \"{level}\", threshold: 5.0 } } } }"
            }
            (true, 0) => "{ Above: { value: \"{level}\", threshold: 5.0 } }",
            (true, 1) => "{ Above: { value: 0.5, threshold: 1.0 } }",
            (true, _) => "{ Inverter: { child: { Above: { value: \"{level}\" } } } }",
        }
    }
    fn parallel(budget: usize, depth: usize, branches: usize, out: &mut String) {
        out.push_str("{ Parallel: [Busy");
        let each = budget.saturating_sub(2) / branches;
        for b in 0..branches {
            out.push_str(", ");
            branch(each, depth + b, out);
        }
        out.push_str("] }");
    }
    fn branch(budget: usize, depth: usize, out: &mut String) {
        let kind = BRANCHES[depth % 3];
        let fallback_like = kind.contains("Fallback");
        out.push_str(&format!("{{ {kind}: ["));
        for c in 0..3 {
            out.push_str(cond(fallback_like, c + depth));
            out.push_str(", ");
        }
        // Three conditions take about 4 nodes.
        let rest = budget.saturating_sub(5);
        if rest >= 12 {
            parallel(rest, depth + 1, 3, out);
        } else {
            out.push_str("Busy");
        }
        out.push_str("] }");
    }
    let mut out = String::from("blackboard: { level: 1.0 }\nmain: ");
    parallel(n, 0, 4, &mut out);
    out.push('\n');
    out
}

fn build(n: usize) -> Tree {
    let reg = registry();
    let opts = LoadOptions::default();
    let m = Mission::from_source(Path::new("bench.yaml"), &mission_yaml(n), &reg, &opts)
        .unwrap_or_else(|e| panic!("{e}"));
    m.build(&reg, &opts).unwrap_or_else(|e| panic!("{e}"))
}

fn bench(c: &mut Criterion) {
    let mut tree = build(1000);
    let nodes = tree.node_count();
    // Node ticks per root tick, averaged over a long run (the tree cycles).
    let warm = 3000;
    let before = tree.node_ticks();
    for k in 0..warm {
        tree.tick(k as f64 * 0.1);
    }
    let per_tick = (tree.node_ticks() - before) as f64 / warm as f64;
    eprintln!("tree: {nodes} nodes, {per_tick:.0} node-ticks per root tick");
    let mut g = c.benchmark_group("tick");
    g.throughput(Throughput::Elements(per_tick.round() as u64));
    let mut t = warm as f64 * 0.1;
    g.bench_function(format!("{nodes}_nodes"), |b| {
        b.iter(|| {
            t += 0.1;
            black_box(tree.tick(black_box(t)))
        })
    });
    g.finish();
    // The same figure without criterion, for the report.
    let start = std::time::Instant::now();
    let n0 = tree.node_ticks();
    for _ in 0..20_000 {
        t += 0.1;
        black_box(tree.tick(t));
    }
    let dt = start.elapsed().as_secs_f64();
    let nt = (tree.node_ticks() - n0) as f64;
    eprintln!(
        "{:.1} ns per node-tick, {:.1} M node-ticks/s",
        dt * 1e9 / nt,
        nt / dt / 1e6
    );
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(4)).warm_up_time(std::time::Duration::from_secs(1));
    targets = bench
}
criterion_main!(benches);
