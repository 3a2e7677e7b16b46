//! `Wait`: succeeds once `duration_s` seconds of engine time have passed since it started.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status, TIME_EPS_S};

pub fn kind() -> LeafKind {
    LeafKind::action(
        "Wait",
        "Succeeds after duration_s seconds of engine time (running until then)",
        |_| Ok(Box::new(Wait { until_s: 0.0 })),
    )
    .port(PortSpec::input(
        "duration_s",
        PortType::F64,
        "seconds of engine time, >= 0",
    ))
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
        if !(d >= 0.0 && d.is_finite()) {
            return Err(ctx.failure("bad_input", format!("duration_s = {d}: must be >= 0")));
        }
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
}
