//! The plugin leaf API: typed ports, defaults, references, outputs, shared non-Send state,
//! stateful start/running/halt, factories, subtree port remapping, Rust mocks.

use std::cell::RefCell;
use std::path::Path;
use std::rc::Rc;

use catena_engine::{
    Halt, Leaf, LeafCtx, LeafKind, LeafResult, LoadOptions, Mission, MockSpec, Mocks, PortSpec,
    PortType, Registry, Status, Tree, Value,
};

/// What a vehicle link would be: shared by every leaf, not Send.
#[derive(Default)]
struct Link {
    commands: Vec<String>,
    stopped_after: u32,
}
type Shared = Rc<RefCell<Link>>;

/// Drives to a target at a speed; finishes when the engine time passes `start + dist/speed`;
/// takes `stop_ticks` halt calls to stop.
struct Drive {
    link: Shared,
    until_s: f64,
    stop_ticks: u32,
    halting: u32,
}

impl Leaf for Drive {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let speed: f64 = ctx.input("speed_m_s")?;
        let path: Vec<[f64; 2]> = ctx.input("path")?;
        let label: Option<String> = ctx.opt_input("label")?;
        if speed <= 0.0 {
            return Err(ctx.failure("bad_speed", format!("speed {speed}")));
        }
        let dist: f64 = path
            .windows(2)
            .map(|w| ((w[1][0] - w[0][0]).powi(2) + (w[1][1] - w[0][1]).powi(2)).sqrt())
            .sum();
        self.until_s = ctx.now_s() + dist / speed;
        self.link.borrow_mut().commands.push(format!(
            "go {dist} m at {speed} {}",
            label.unwrap_or_default()
        ));
        Ok(Status::Running)
    }
    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        if ctx.now_s() >= self.until_s {
            ctx.output("arrived_at_s", ctx.now_s())?;
            ctx.output("legs", 1)?;
            return Ok(Status::Success);
        }
        Ok(Status::Running)
    }
    fn halt(&mut self, _ctx: &mut LeafCtx<'_>) -> Halt {
        if self.halting == 0 {
            self.link.borrow_mut().commands.push("stop".into());
        }
        self.halting += 1;
        if self.halting > self.stop_ticks {
            self.link.borrow_mut().stopped_after = self.halting;
            self.halting = 0;
            Halt::Done
        } else {
            Halt::Halting
        }
    }
}

fn registry(link: &Shared) -> Registry {
    let mut r = Registry::new();
    let l = link.clone();
    r.register(
        LeafKind::action("Drive", "drives along a path", move |init| {
            let stop_ticks = match init.literal("stop_ticks") {
                Some(v) => v
                    .as_i64()
                    .filter(|n| *n >= 0)
                    .ok_or("stop_ticks must be >= 0")? as u32,
                None => 0,
            };
            Ok(Box::new(Drive {
                link: l.clone(),
                until_s: 0.0,
                stop_ticks,
                halting: 0,
            }))
        })
        .port(PortSpec::input("speed_m_s", PortType::F64, "m/s").with_default(0.5))
        .port(PortSpec::input(
            "path",
            PortType::Points2,
            "NE waypoints, m",
        ))
        .port(PortSpec::input("label", PortType::Str, "").optional())
        .port(PortSpec::input("stop_ticks", PortType::I64, "ticks to stop").with_default(0))
        .port(PortSpec::output(
            "arrived_at_s",
            PortType::F64,
            "engine time of arrival",
        ))
        .port(PortSpec::output("legs", PortType::F64, "legs driven")),
    )
    .unwrap();
    r.register(
        LeafKind::action("Cruise", "reads a bounded speed", |_| Ok(Box::new(Cruise)))
            .port(PortSpec::input("speed_m_s", PortType::F64, "m/s").with_range(0.01, 1.0)),
    )
    .unwrap();
    r
}

struct Cruise;
impl Leaf for Cruise {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let _: f64 = ctx.input("speed_m_s")?;
        Ok(Status::Success)
    }
}

#[test]
fn a_value_out_of_its_port_range_at_run_time_is_bad_input() {
    let reg = registry(&Rc::default());
    let mut t = build(
        "main: { Cruise: { speed_m_s: \"{v}\" } }",
        &reg,
        Mocks::new(),
    );
    t.blackboard_mut().set("v", 0.5);
    assert_eq!(t.tick(0.0).status, Status::Success);
    t.blackboard_mut().set("v", 2.0);
    let f = t.tick(1.0).failure.expect("out of range");
    assert_eq!(f.code.as_ref(), "bad_input");
    assert!(
        f.message
            .contains("port 'speed_m_s' (blackboard 'v'): 2 is outside 0.01..=1"),
        "{}",
        f.message
    );
}

fn build(yaml: &str, reg: &Registry, mocks: Mocks) -> Tree {
    let opts = LoadOptions {
        mocks,
        ..Default::default()
    };
    Mission::from_source(Path::new("t.yaml"), yaml, reg, &opts)
        .and_then(|m| m.build(reg, &opts))
        .unwrap_or_else(|e| panic!("{e}"))
}

#[test]
fn typed_inputs_outputs_and_shared_state() {
    let link: Shared = Rc::default();
    let reg = registry(&link);
    let mut t = build(
        "blackboard: { route: [[0, 0], [3, 4]] }\nmain: { Drive: { path: \"{route}\", label: east, arrived_at_s: \"{t_arrived}\", legs: legs } }",
        &reg,
        Mocks::new(),
    );
    // 5 m at the default 0.5 m/s: 10 s of engine time.
    assert_eq!(t.tick(0.0).status, Status::Running);
    assert_eq!(t.tick(9.9).status, Status::Running);
    assert_eq!(t.tick(10.0).status, Status::Success);
    assert_eq!(t.blackboard().get("t_arrived"), Some(&Value::Float(10.0)));
    assert_eq!(
        t.blackboard().get("legs"),
        Some(&Value::Float(1.0)),
        "ints written to f64 ports are floats"
    );
    assert_eq!(link.borrow().commands, ["go 5 m at 0.5 east"]);
}

#[test]
fn a_leaf_failure_carries_its_reason_and_path() {
    let link: Shared = Rc::default();
    let reg = registry(&link);
    let mut t = build(
        "main: { Sequence: [ { Drive: { name: d, path: [[0, 0]], speed_m_s: -1 } } ] }",
        &reg,
        Mocks::new(),
    );
    let r = t.tick(0.0);
    let f = r.failure.unwrap();
    assert_eq!(
        (&*f.code, &*f.message, &*f.node_path),
        ("bad_speed", "speed -1", "Sequence/d")
    );
    // A reference without a value is a `missing_input` failure, not a panic.
    let mut u = build(
        "main: { Drive: { path: \"{nowhere}\" } }",
        &reg,
        Mocks::new(),
    );
    assert_eq!(u.tick(0.0).failure.unwrap().code, "missing_input");
    // A value of the wrong type at run time is `bad_input`.
    let mut v = build("main: { Drive: { path: \"{p}\" } }", &reg, Mocks::new());
    v.blackboard_mut().set("p", "north");
    assert_eq!(v.tick(0.0).failure.unwrap().code, "bad_input");
}

#[test]
fn halting_a_leaf_over_several_ticks() {
    let link: Shared = Rc::default();
    let reg = registry(&link);
    let mut t = build("main: { Timeout: { timeout_s: 1.0, child: { Drive: { path: [[0, 0], [100, 0]], stop_ticks: 2 } } } }", &reg, Mocks::new());
    assert_eq!(t.tick(0.0).status, Status::Running);
    assert_eq!(t.tick(1.0).status, Status::Running, "stopping");
    assert_eq!(t.tick(1.1).status, Status::Running, "still stopping");
    let r = t.tick(1.2);
    assert_eq!(r.status, Status::Failure);
    assert_eq!(r.failure.unwrap().code, "timeout");
    assert_eq!(
        link.borrow().commands.last().map(String::as_str),
        Some("stop")
    );
    assert_eq!(link.borrow().stopped_after, 3);
}

#[test]
fn factory_errors_are_located() {
    let link: Shared = Rc::default();
    let reg = registry(&link);
    let opts = LoadOptions::default();
    let m = Mission::from_source(
        Path::new("t.yaml"),
        "main:\n  Drive: { path: [[0, 0]], stop_ticks: -3 }\n",
        &reg,
        &opts,
    )
    .unwrap();
    let e = m.build(&reg, &opts).err().unwrap().to_string();
    assert_eq!(e, "t.yaml:2:3: error: Drive: stop_ticks must be >= 0");
}

#[test]
fn subtree_ports_remap_inputs_and_outputs() {
    let link: Shared = Rc::default();
    let reg = registry(&link);
    let yaml = r#"
blackboard: { square: [[0, 0], [1, 0]] }
main:
  Sequence:
    - Leg: { route: "{square}", done_at: "{first_s}" }
    - Leg: { route: [[0, 0], [0, 2]], speed_m_s: 2.0, done_at: "{second_s}" }
subtrees:
  Leg:
    ports:
      route: points2
      speed_m_s: { type: f64, default: 1.0 }
      done_at: { type: f64, direction: out }
    main: { Drive: { path: "{route}", speed_m_s: "{speed_m_s}", arrived_at_s: "{done_at}" } }
"#;
    let mut t = build(yaml, &reg, Mocks::new());
    let mut now = 0.0;
    let mut last = Status::Running;
    while last == Status::Running && now < 10.0 {
        last = t.tick(now).status;
        now += 0.5;
    }
    assert_eq!(last, Status::Success);
    // First leg 1 m at 1 m/s from t=0 -> 1.0; second 2 m at 2 m/s from t=1.0 -> 2.0.
    assert_eq!(t.blackboard().get("first_s"), Some(&Value::Float(1.0)));
    assert_eq!(t.blackboard().get("second_s"), Some(&Value::Float(2.0)));
    // Ports do not leak into the global blackboard.
    assert_eq!(t.blackboard().get("route"), None);
    assert_eq!(t.blackboard().get("done_at"), None);
}

#[test]
fn rust_mocks_record_ticks_inputs_and_halts_and_names_win_over_kinds() {
    let link: Shared = Rc::default();
    let reg = registry(&link);
    let mut mocks = Mocks::new();
    let by_kind = mocks.by_kind(
        "Drive",
        MockSpec::new([Status::Running, Status::Success]).output("arrived_at_s", 42.0),
    );
    let by_name = mocks.by_name("special", MockSpec::new([Status::Running]));
    let yaml = "blackboard: { v: 0.7 }
main: { Parallel: { success_count: 1, children: [ { Drive: { path: [[0, 0], [1, 1]], speed_m_s: \"{v}\", arrived_at_s: \"{t}\" } }, { Drive: { name: special, path: [[0, 0]] } } ] } }";
    let mut t = build(yaml, &reg, mocks);
    assert_eq!(t.tick(0.0).status, Status::Running);
    t.blackboard_mut().set("v", 0.9);
    assert_eq!(t.tick(0.1).status, Status::Success);
    assert!(
        link.borrow().commands.is_empty(),
        "the real leaves never ran"
    );
    let k = &by_kind.instances()[0];
    assert_eq!(k.path, "Parallel/Drive");
    assert_eq!(k.ticks.len(), 2);
    assert!(k.ticks[0].started && !k.ticks[1].started);
    assert_eq!(k.ticks[0].inputs.get("speed_m_s"), Some(&Value::Float(0.7)));
    assert_eq!(k.ticks[1].inputs.get("speed_m_s"), Some(&Value::Float(0.9)));
    assert_eq!(k.ticks[1].now_s, 0.1);
    assert_eq!(
        t.blackboard().get("t"),
        Some(&Value::Float(42.0)),
        "mock output through the port binding"
    );
    assert_eq!(by_name.matched(), 1);
    assert_eq!(
        by_name.halts(),
        1,
        "the other branch was halted when Parallel succeeded"
    );
    assert_eq!(by_kind.matched(), 1, "the named node took the name rule");
}

#[test]
fn leaf_kinds_of_a_mission() {
    let link: Shared = Rc::default();
    let reg = registry(&link);
    let opts = LoadOptions::default();
    let m = Mission::from_source(Path::new("t.yaml"), "main: { Sequence: [ L ] }\nsubtrees:\n  L: { Drive: { path: [[0, 0]] } }\n  Unused: { Inverter: { child: { Drive: { path: [[0,0]] } } } }\n", &reg, &opts).unwrap();
    assert_eq!(m.leaf_kinds().iter().collect::<Vec<_>>(), ["Drive"]);
}
