//! `GoTo`: go along a straight line to a point (at a depth, or at an altitude) and succeed
//! when the controller reports it reached.

use catena_engine::{Halt, Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{horizontal_distance, MotionRequest, Shared, StopOnHalt};

struct GoTo {
    link: Shared,
    stop: StopOnHalt,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "GoTo",
        "Go to a point [north, east, down] (or at altitude_m above the seabed) and succeed when reached",
        move |_| Ok(Box::new(GoTo { link: link.clone(), stop: StopOnHalt::default() })),
    )
    .port(PortSpec::input("target", PortType::Point3, "[north, east, down] NED m").required())
    .port(PortSpec::input("altitude_m", PortType::F64, "keep this altitude instead of the target depth, m").optional().with_range(0.2, 100.0))
    .port(PortSpec::input("speed_m_s", PortType::F64, "speed along the line, m/s").with_default(0.3).with_range(0.01, 1.0))
    .port(PortSpec::input("tolerance_m", PortType::F64, "arrival tolerance, m").with_default(0.3).with_range(0.01, 10.0))
}

impl Leaf for GoTo {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let target: Vec<f64> = ctx.input("target")?;
        if target.len() != 3 || target.iter().any(|v| !v.is_finite()) {
            return Err(ctx.failure(
                "bad_input",
                format!("target must be [north, east, down], got {target:?}"),
            ));
        }
        let target = [target[0], target[1], target[2]];
        let altitude_m: Option<f64> = ctx.opt_input("altitude_m")?;
        let speed_m_s: f64 = ctx.input("speed_m_s")?;
        let tolerance_m: f64 = ctx.input("tolerance_m")?;
        let mut link = self.link.borrow_mut();
        let arrived = match link.nav() {
            Some(n) => {
                let h = horizontal_distance(n.position_ned_m, target);
                let v = match altitude_m {
                    Some(a) if n.altitude_valid == 1 => (n.altitude_m - a).abs(),
                    Some(_) => 0.0,
                    None => (n.position_ned_m[2] - target[2]).abs(),
                };
                (h * h + v * v).sqrt() <= tolerance_m
            }
            None => false,
        };
        if arrived {
            return Ok(Status::Success);
        }
        link.request_motion(MotionRequest::Waypoint {
            target_ned_m: target,
            altitude_m,
            speed_m_s,
            tolerance_m,
        });
        Ok(Status::Running)
    }

    fn halt(&mut self, ctx: &mut LeafCtx<'_>) -> Halt {
        self.stop.halt(&mut self.link.borrow_mut(), ctx.path())
    }
}
