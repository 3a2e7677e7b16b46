//! `Wait`: succeeds once `duration_s` seconds of engine time have passed since it started.

use catena_engine::{
    Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status, Value, TIME_EPS_S,
};

pub fn kind() -> LeafKind {
    LeafKind::action(
        "Wait",
        "Succeeds after duration_s seconds of engine time (running until then)",
        |init| {
            // A literal duration is checked at load time (`catena validate`); a "{key}" one
            // when the leaf starts.
            if let Some(d) = init.literal("duration_s").and_then(Value::as_f64) {
                check_duration(d)?;
            }
            Ok(Box::new(Wait { until_s: 0.0 }))
        },
    )
    .port(PortSpec::input(
        "duration_s",
        PortType::F64,
        "seconds of engine time, >= 0",
    ))
}

fn check_duration(d: f64) -> Result<(), String> {
    if d >= 0.0 && d.is_finite() {
        Ok(())
    } else {
        Err(format!("duration_s = {d}: must be a finite number >= 0"))
    }
}

struct Wait {
    until_s: f64,
}

impl Wait {
    fn poll(&self, now_s: f64) -> Status {
        if now_s >= self.until_s - TIME_EPS_S {
            Status::Success
        } else {
            Status::Running
        }
    }
}

impl Leaf for Wait {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let d: f64 = ctx.input("duration_s")?;
        check_duration(d).map_err(|e| ctx.failure("bad_input", e))?;
        self.until_s = ctx.now_s() + d;
        Ok(self.poll(ctx.now_s()))
    }
    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        Ok(self.poll(ctx.now_s()))
    }
}

#[cfg(test)]
mod tests {
    use crate::testing::tree;
    use catena_engine::Status;

    #[test]
    fn waits_on_the_engine_clock() {
        let mut t = tree("main: { Wait: { duration_s: 2.0 } }");
        // Ticked every 0.1 s from t = 0: running for 20 ticks, success on the 21st.
        let trace: Vec<Status> = (0..21).map(|k| t.tick(k as f64 * 0.1).status).collect();
        assert!(trace[..20].iter().all(|s| *s == Status::Running));
        assert_eq!(trace[20], Status::Success);
        // Faster than real time: an hour passes in two ticks.
        let mut h = tree("main: { Wait: { duration_s: 3600 } }");
        assert_eq!(h.tick(0.0).status, Status::Running);
        assert_eq!(h.tick(3600.0).status, Status::Success);
        let mut z = tree("main: { Wait: { duration_s: 0 } }");
        assert_eq!(z.tick(5.0).status, Status::Success);
    }

    #[test]
    fn duration_from_the_blackboard() {
        let mut t = tree("blackboard: { d: -1.0 }\nmain: { Wait: { duration_s: \"{d}\" } }");
        let r = t.tick(0.0);
        assert_eq!(r.status, Status::Failure);
        assert_eq!(r.failure.unwrap().code, "bad_input");
    }

    #[test]
    fn a_bad_literal_duration_is_a_located_load_error() {
        let mut reg = catena_engine::Registry::new();
        crate::register_standard(&mut reg).unwrap();
        let opts = catena_engine::LoadOptions::default();
        for bad in ["-1", ".inf"] {
            let src = format!("main:\n  Wait: {{ duration_s: {bad} }}\n");
            let m = catena_engine::Mission::from_source(
                std::path::Path::new("t.yaml"),
                &src,
                &reg,
                &opts,
            )
            .unwrap();
            let e = m.build(&reg, &opts).err().unwrap().to_string();
            assert!(
                e.starts_with("t.yaml:2:3: error: Wait: duration_s = "),
                "{e}"
            );
            assert!(e.ends_with("must be a finite number >= 0"), "{e}");
        }
        // NaN is no number for any f64 port: refused when the file loads.
        let src = "main:\n  Wait: { duration_s: .nan }\n";
        let e =
            catena_engine::Mission::from_source(std::path::Path::new("t.yaml"), src, &reg, &opts)
                .err()
                .unwrap()
                .to_string();
        assert!(e.starts_with("t.yaml:2:") && e.contains("got NaN"), "{e}");
    }
}
