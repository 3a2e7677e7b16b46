//! Thruster allocation: wrench (X, Y, Z, N) -> five thruster setpoints.
//!
//! The thruster matrix `B` (4 x 5) maps thrusts to the controlled wrench: column `i` is
//! `(d_i.x, d_i.y, d_i.z, (p_i x d_i).z) * f_max_i` for thruster `i` at `p_i` pushing along
//! `d_i` (body frame), so it acts on normalised thrusts `phi_i = f_i / f_max_i` in [-1, 1].
//! With the Girona 500 geometry (Stonefish positions, `../shared/notes/vehicle-and-sensors.md`)
//! the surge pair gives X and, differentially, N (lever 0.26 m); the heave pair gives Z; the
//! sway thruster gives Y with a small N (lever 0.06 m aft). Roll and pitch moments are not
//! controlled (the vehicle is passively stable in both).
//!
//! Allocation (COLA2): the pseudo-inverse `B+ = B^T (B B^T)^-1` gives, for each DOF, the
//! minimum-norm thrust pattern producing a unit of it. DOFs are added in priority order
//! (default yaw, surge, sway, heave), each scaled by the largest factor in [0, 1] that keeps
//! every thruster within [-1, 1] given what the higher-priority DOFs already use. A feasible
//! wrench is reproduced exactly; an infeasible one loses the low-priority DOFs first.
//! Setpoints invert the thrust law `f = f_max * u * |u|`: `u = sign(phi) * sqrt(|phi|)`.

use catena_bus::msg::NUM_THRUSTERS;
use nalgebra::{SMatrix, SVector};

use crate::config::ControllerConfig;
use crate::error::ConfigError;

/// Thruster matrix type: rows X, Y, Z, N; columns thrusters.
pub type ThrusterMatrix = SMatrix<f64, 4, NUM_THRUSTERS>;

/// Result of one allocation.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Allocation {
    /// Setpoints in [-1, 1], thruster order of `ThrusterSetpoints`.
    pub setpoints: [f64; NUM_THRUSTERS],
    /// Thrust of each thruster, N.
    pub thrust_n: [f64; NUM_THRUSTERS],
    /// Wrench these thrusts produce (X, Y, Z N; N N m).
    pub achieved: [f64; 4],
    /// Fraction of each DOF's request that was served, DOF order (1 = all).
    pub served: [f64; 4],
}

/// The allocator of one vehicle geometry.
#[derive(Debug, Clone)]
pub struct Allocator {
    /// Wrench per unit normalised thrust.
    b: ThrusterMatrix,
    /// Pseudo-inverse of `b` (5 x 4).
    b_pinv: SMatrix<f64, NUM_THRUSTERS, 4>,
    max_thrust_n: [f64; NUM_THRUSTERS],
    /// DOF indices in service order.
    priority: [usize; 4],
}

impl Allocator {
    /// Builds the matrix from the configured thrusters. Errors when the geometry cannot
    /// produce one of the four DOFs (singular `B B^T`).
    pub fn new(cfg: &ControllerConfig) -> Result<Self, ConfigError> {
        if cfg.thrusters.len() != NUM_THRUSTERS {
            return Err(ConfigError::Allocation(format!(
                "expected {NUM_THRUSTERS} thrusters, got {}",
                cfg.thrusters.len()
            )));
        }
        let priority = cfg.priority_indices().map_err(ConfigError::Allocation)?;
        let mut b = ThrusterMatrix::zeros();
        let mut max_thrust_n = [0.0; NUM_THRUSTERS];
        for (i, t) in cfg.thrusters.iter().enumerate() {
            let n = t.direction_body.iter().map(|v| v * v).sum::<f64>().sqrt();
            if n.is_nan() || n <= 1e-9 || t.max_thrust_n.is_nan() || t.max_thrust_n <= 0.0 {
                return Err(ConfigError::Allocation(format!(
                    "thruster {i} ({}) has a zero direction or no thrust",
                    t.name
                )));
            }
            let d = t.direction_body.map(|v| v / n);
            let p = t.position_body_m;
            let yaw_moment = p[0] * d[1] - p[1] * d[0];
            let col = SVector::<f64, 4>::new(d[0], d[1], d[2], yaw_moment) * t.max_thrust_n;
            b.set_column(i, &col);
            max_thrust_n[i] = t.max_thrust_n;
        }
        Self::from_matrix(b, max_thrust_n, priority)
    }

    /// Builds the allocator from a matrix acting on normalised thrusts.
    pub fn from_matrix(
        b: ThrusterMatrix,
        max_thrust_n: [f64; NUM_THRUSTERS],
        priority: [usize; 4],
    ) -> Result<Self, ConfigError> {
        let bbt = b * b.transpose();
        // Relative conditioning test: a DOF no thruster can produce has a zero row.
        let scale = bbt.diagonal().max().max(1e-300);
        let inv = bbt
            .try_inverse()
            .filter(|_| bbt.determinant().abs() > 1e-12 * scale.powi(4))
            .ok_or_else(|| {
                let dead: Vec<&str> = (0..4)
                    .filter(|&r| b.row(r).norm() < 1e-9)
                    .map(|r| crate::config::DOF_NAMES[r])
                    .collect();
                ConfigError::Allocation(if dead.is_empty() {
                    "the thrusters cannot produce the four DOFs independently".to_string()
                } else {
                    format!("no thruster produces {}", dead.join(", "))
                })
            })?;
        Ok(Self {
            b,
            b_pinv: b.transpose() * inv,
            max_thrust_n,
            priority,
        })
    }

    /// Wrench per unit normalised thrust (4 x 5).
    pub fn matrix(&self) -> &ThrusterMatrix {
        &self.b
    }

    /// Largest wrench each DOF can get alone (no other DOF requested), N / N m.
    pub fn max_wrench_alone(&self) -> [f64; 4] {
        let mut out = [0.0; 4];
        for (dof, o) in out.iter_mut().enumerate() {
            let col = self.b_pinv.column(dof);
            let m = col.amax();
            *o = if m > 0.0 { 1.0 / m } else { 0.0 };
        }
        out
    }

    /// Thrust pattern for the wrench, with priority saturation scaling.
    pub fn allocate(&self, wrench: &[f64; 4]) -> Allocation {
        let mut phi = SVector::<f64, NUM_THRUSTERS>::zeros();
        let mut served = [0.0; 4];
        for &dof in &self.priority {
            let w = if wrench[dof].is_finite() {
                wrench[dof]
            } else {
                0.0
            };
            if w == 0.0 {
                served[dof] = 1.0;
                continue;
            }
            let c = self.b_pinv.column(dof) * w;
            let mut s: f64 = 1.0;
            for i in 0..NUM_THRUSTERS {
                let ci = c[i];
                if ci.abs() < 1e-15 {
                    continue;
                }
                let room = if ci > 0.0 {
                    (1.0 - phi[i]) / ci
                } else {
                    (-1.0 - phi[i]) / ci
                };
                s = s.min(room.max(0.0));
            }
            phi += c * s;
            served[dof] = s;
        }
        let mut setpoints = [0.0; NUM_THRUSTERS];
        let mut thrust_n = [0.0; NUM_THRUSTERS];
        for i in 0..NUM_THRUSTERS {
            let p = phi[i].clamp(-1.0, 1.0);
            phi[i] = p;
            setpoints[i] = p.signum() * p.abs().sqrt();
            if p == 0.0 {
                setpoints[i] = 0.0;
            }
            thrust_n[i] = p * self.max_thrust_n[i];
        }
        let a = self.b * phi;
        Allocation {
            setpoints,
            thrust_n,
            achieved: [a[0], a[1], a[2], a[3]],
            served,
        }
    }
}

/// Thrust of a thruster of maximum `max_thrust_n` at setpoint `u` (`f = f_max u |u|`).
pub fn thrust_from_setpoint(u: f64, max_thrust_n: f64) -> f64 {
    max_thrust_n * u * u.abs()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn alloc() -> Allocator {
        Allocator::new(&ControllerConfig::default()).unwrap()
    }

    /// Wrench the thrusters produce from the setpoints, recomputed from the geometry
    /// (independently of the allocator's matrix).
    fn wrench_of(setpoints: &[f64; NUM_THRUSTERS]) -> [f64; 4] {
        let cfg = ControllerConfig::default();
        let mut w = [0.0; 4];
        for (t, &u) in cfg.thrusters.iter().zip(setpoints) {
            let f = thrust_from_setpoint(u, t.max_thrust_n);
            let (p, d) = (t.position_body_m, t.direction_body);
            w[0] += f * d[0];
            w[1] += f * d[1];
            w[2] += f * d[2];
            w[3] += f * (p[0] * d[1] - p[1] * d[0]);
        }
        w
    }

    fn close(a: &[f64; 4], b: &[f64; 4], tol: f64) -> bool {
        a.iter().zip(b).all(|(x, y)| (x - y).abs() <= tol)
    }

    #[test]
    fn the_girona500_matrix_has_the_expected_levers() {
        let b = alloc().matrix().clone_owned() / 100.0;
        // Port surge thruster: +X, +N (lever 0.26 m: pushing the port side turns to starboard).
        assert_eq!(b.column(0).as_slice(), &[1.0, 0.0, 0.0, 0.26]);
        assert_eq!(b.column(1).as_slice(), &[1.0, 0.0, 0.0, -0.26]);
        assert_eq!(b.column(2).as_slice(), &[0.0, 0.0, 1.0, 0.0]);
        assert_eq!(b.column(3).as_slice(), &[0.0, 0.0, 1.0, 0.0]);
        assert_eq!(b.column(4).as_slice(), &[0.0, 1.0, 0.0, -0.06]);
    }

    #[test]
    fn a_feasible_wrench_is_reproduced_exactly() {
        let a = alloc();
        for w in [
            [40.0, 0.0, 0.0, 0.0],
            [0.0, 30.0, 0.0, 0.0],
            [0.0, 0.0, -50.0, 0.0],
            [0.0, 0.0, 0.0, 10.0],
            [25.0, -20.0, 35.0, -8.0],
        ] {
            let out = a.allocate(&w);
            assert!(
                close(&out.achieved, &w, 1e-9),
                "{w:?} -> {:?}",
                out.achieved
            );
            assert!(close(&wrench_of(&out.setpoints), &w, 1e-9));
            assert_eq!(out.served, [1.0; 4]);
            assert!(out.setpoints.iter().all(|u| u.abs() <= 1.0));
        }
    }

    #[test]
    fn saturation_keeps_yaw_before_surge() {
        let a = alloc();
        // 500 N surge is far beyond 2 x 100 N; 30 N m of yaw is feasible alone.
        let out = a.allocate(&[500.0, 0.0, 0.0, 30.0]);
        assert!((out.achieved[3] - 30.0).abs() < 1e-9, "{:?}", out.achieved);
        assert_eq!(out.served[3], 1.0);
        assert!(out.served[0] < 1.0);
        // Surge got what was left: yaw takes 30 / 0.52 = 57.7 N of differential thrust, so the
        // port thruster has 42.3 N left, which both surge thrusters add: X = 84.6 N.
        let left = 2.0 * (100.0 - 30.0 / 0.52);
        assert!((out.achieved[0] - left).abs() < 1e-9, "{:?}", out.achieved);
        assert!((out.setpoints[0] - 1.0).abs() < 1e-12);
        assert!(out.setpoints.iter().all(|u| u.abs() <= 1.0));
        // Direction is kept: no surge of the wrong sign, no spurious sway or heave.
        assert!(close(&wrench_of(&out.setpoints), &out.achieved, 1e-9));
        assert!(out.achieved[1].abs() < 1e-9 && out.achieved[2].abs() < 1e-9);
    }

    #[test]
    fn lower_priorities_lose_first() {
        let a = alloc();
        // Heave is last: its thrusters are separate, so it is still served...
        let out = a.allocate(&[0.0, 0.0, 150.0, 0.0]);
        assert!((out.achieved[2] - 150.0).abs() < 1e-9);
        // ...but sway's yaw side-effect is cancelled by the surge pair only after yaw has taken
        // its share: with a yaw demand at the limit, sway is cut.
        let n_max = a.max_wrench_alone()[3];
        let out = a.allocate(&[0.0, 100.0, 0.0, n_max]);
        assert!((out.achieved[3] - n_max).abs() < 1e-6, "{:?}", out.achieved);
        assert!(out.served[1] < 1.0);
    }

    #[test]
    fn setpoints_invert_the_quadratic_thrust_law() {
        let a = alloc();
        let out = a.allocate(&[50.0, 0.0, 0.0, 0.0]);
        // 25 N per surge thruster = 100 * u * |u| -> u = 0.5.
        assert!((out.setpoints[0] - 0.5).abs() < 1e-12);
        assert!((out.setpoints[1] - 0.5).abs() < 1e-12);
        assert!((thrust_from_setpoint(out.setpoints[0], 100.0) - 25.0).abs() < 1e-9);
        let out = a.allocate(&[-50.0, 0.0, 0.0, 0.0]);
        assert!((out.setpoints[0] + 0.5).abs() < 1e-12);
    }

    #[test]
    fn a_geometry_without_sway_is_refused() {
        let mut cfg = ControllerConfig::default();
        cfg.thrusters[4].direction_body = [1.0, 0.0, 0.0];
        let e = Allocator::new(&cfg).unwrap_err().to_string();
        assert!(e.contains("sway"), "{e}");
    }
}
