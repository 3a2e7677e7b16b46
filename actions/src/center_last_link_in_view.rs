//! `CenterLastLinkInView`: keep the farthest perceivable link in the middle of the FLS field of
//! view (paper 2.3, the yaw-rate half of the dual controller). Runs until halted; it only adds
//! a look-at point to the motion another leaf requests in the same tick.
//!
//! Beyond the paper: when the farthest link is closer than `lookahead_m` (horizontally) and the
//! detections around it agree on the chain's direction, the look-at point is carried on along
//! that direction, away from the vehicle, to `lookahead_m` from it. Near the farthest link the
//! sonar then looks where the next links must be instead of at a link about to leave the
//! window, which turns the vehicle onto the chain after a survey crossing and keeps the chain
//! ahead through bends.

use catena_engine::{Leaf, LeafCtx, LeafKind, LeafResult, PortSpec, PortType, Status};

use crate::vehicle::{horizontal_distance, Shared, RECENT_WINDOW_S};

struct CenterLastLinkInView {
    link: Shared,
}

pub fn kind(link: Shared) -> LeafKind {
    LeafKind::action(
        "CenterLastLinkInView",
        "Turn so that the planner's farthest perceivable link stays in the middle of the sonar image (runs until halted)",
        move |_| Ok(Box::new(CenterLastLinkInView { link: link.clone() })),
    )
    .port(
        PortSpec::input(
            "lookahead_m",
            PortType::F64,
            "when the farthest link is nearer than this, look this far along the chain instead, m (0 = the paper's plain look-at)",
        )
        .with_default(2.0),
    )
    .port(
        PortSpec::input(
            "axis_radius_m",
            PortType::F64,
            "detections within this of the farthest link give the chain's local direction, m",
        )
        .with_default(1.5),
    )
}

/// The look-at point: `farthest` (NED m), carried along the chain direction `axis_rad`
/// (modulo pi) until it is `lookahead_m` from `vehicle` horizontally, on the side of the axis
/// that points away from the vehicle. `farthest` itself when it is already that far, or when
/// there is no axis.
pub fn look_ahead_point(
    vehicle_ned_m: [f64; 3],
    vehicle_yaw_rad: f64,
    farthest_ned_m: [f64; 3],
    axis_rad: Option<f64>,
    lookahead_m: f64,
) -> [f64; 3] {
    let Some(axis) = axis_rad else {
        return farthest_ned_m;
    };
    let d = horizontal_distance(vehicle_ned_m, farthest_ned_m);
    if lookahead_m <= 0.0 || d >= lookahead_m {
        return farthest_ned_m;
    }
    let (mut ux, mut uy) = (axis.cos(), axis.sin());
    let (rx, ry) = (
        farthest_ned_m[0] - vehicle_ned_m[0],
        farthest_ned_m[1] - vehicle_ned_m[1],
    );
    // Away from the vehicle; when the vehicle sits on the link, the way it is facing.
    let along = rx * ux + ry * uy;
    let sign = if along.abs() > 0.05 {
        along.signum()
    } else {
        (vehicle_yaw_rad.cos() * ux + vehicle_yaw_rad.sin() * uy).signum()
    };
    ux *= sign;
    uy *= sign;
    // Smallest t >= 0 with |r + t u| = lookahead.
    let b = rx * ux + ry * uy;
    let c = rx * rx + ry * ry - lookahead_m * lookahead_m;
    let t = -b + (b * b - c).max(0.0).sqrt();
    [
        farthest_ned_m[0] + t * ux,
        farthest_ned_m[1] + t * uy,
        farthest_ned_m[2],
    ]
}

impl Leaf for CenterLastLinkInView {
    fn start(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        self.running(ctx)
    }

    fn running(&mut self, ctx: &mut LeafCtx<'_>) -> LeafResult {
        let lookahead_m: f64 = ctx.input("lookahead_m")?;
        let axis_radius_m: f64 = ctx.input("axis_radius_m")?;
        let mut link = self.link.borrow_mut();
        let Some(w) = link.waypoints().copied() else {
            return Ok(Status::Running);
        };
        if w.has_farthest != 1 {
            return Ok(Status::Running);
        }
        let target = match link.nav() {
            Some(nav) => {
                let axis = link
                    .chain_axis_near_rad(RECENT_WINDOW_S, Some((w.farthest_ned_m, axis_radius_m)))
                    .or_else(|| link.chain_axis_rad(RECENT_WINDOW_S));
                look_ahead_point(
                    nav.position_ned_m,
                    nav.orientation_rad[2],
                    w.farthest_ned_m,
                    axis,
                    lookahead_m,
                )
            }
            None => w.farthest_ned_m,
        };
        link.request_look_at(target);
        Ok(Status::Running)
    }
}

#[cfg(test)]
mod tests {
    use super::look_ahead_point;
    use std::f64::consts::FRAC_PI_2;

    fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
        ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
    }

    #[test]
    fn far_link_is_looked_at_directly() {
        let p = look_ahead_point([0.0; 3], 0.0, [3.0, 0.0, 1.0], Some(FRAC_PI_2), 2.0);
        assert_eq!(p, [3.0, 0.0, 1.0]);
    }

    #[test]
    fn near_link_is_carried_along_the_chain_away_from_the_vehicle() {
        // Chain along east (yaw pi/2); the vehicle 1 m south-west of the farthest link.
        let v = [0.0, 0.0, 0.0];
        let f = [0.7, 0.7, 5.0];
        let p = look_ahead_point(v, 0.0, f, Some(FRAC_PI_2), 2.0);
        assert!((dist(v, p) - 2.0).abs() < 1e-9, "{p:?}");
        assert!((p[0] - 0.7).abs() < 1e-12 && p[1] > 0.7 && p[2] == 5.0);
        // The same axis given the other way round (modulo pi) gives the same point.
        let q = look_ahead_point(v, 0.0, f, Some(-FRAC_PI_2), 2.0);
        assert!(dist(p, q) < 1e-9);
    }

    #[test]
    fn on_the_link_the_heading_picks_the_side() {
        let f = [0.0, 0.0, 0.0];
        let east = look_ahead_point([0.0; 3], 1.4, f, Some(FRAC_PI_2), 2.0);
        let west = look_ahead_point([0.0; 3], -1.4, f, Some(FRAC_PI_2), 2.0);
        assert!(east[1] > 1.99 && west[1] < -1.99);
    }

    #[test]
    fn no_axis_or_no_lookahead_is_the_paper_behaviour() {
        let f = [0.5, 0.0, 0.0];
        assert_eq!(look_ahead_point([0.0; 3], 0.0, f, None, 2.0), f);
        assert_eq!(look_ahead_point([0.0; 3], 0.0, f, Some(0.3), 0.0), f);
    }
}
