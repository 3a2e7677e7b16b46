//! A small test-only vehicle: 4-DOF (surge, sway, heave, yaw) Fossen-like rigid body with the
//! Girona 500 figures of `../shared/notes/vehicle-and-sensors.md` (COLA2 / UWSim simulator
//! parameters), thrusters with a first-order lag and the quadratic thrust law. It is written
//! here, independently of the controller's code (its own thruster geometry sums), so the
//! closed-loop tests are an honest check — and it does not use catena-sim.

#![allow(dead_code)]
// Index loops over the fixed DOF / thruster arrays read like the equations.
#![allow(clippy::needless_range_loop)]

use catena_bus::msg::NavState;
use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use rand_distr::{Distribution, Normal};

/// Physical parameters of the test vehicle.
#[derive(Debug, Clone)]
pub struct PlantParams {
    /// Rigid-body mass, kg.
    pub mass_kg: f64,
    /// Added mass on u, v, w, kg.
    pub added_mass_kg: [f64; 3],
    /// Yaw inertia including added inertia, kg m^2.
    pub izz_kg_m2: f64,
    /// Linear damping on (u, v, w, r).
    pub linear_damping: [f64; 4],
    /// Quadratic damping on (u, v, w, r).
    pub quadratic_damping: [f64; 4],
    /// Buoyancy expressed as a mass, kg (buoyancy force = this * g).
    pub buoyancy_kg: f64,
    /// Thruster positions, body m, order surge port, surge stbd, heave bow, heave stern, sway.
    pub thruster_pos_m: [[f64; 3]; 5],
    /// Thruster force directions (body).
    pub thruster_dir: [[f64; 3]; 5],
    pub max_thrust_n: f64,
    pub thruster_tau_s: f64,
    /// Water current, NED m/s.
    pub current_ned_m_s: [f64; 3],
}

impl Default for PlantParams {
    fn default() -> Self {
        Self {
            mass_kg: 98.0,
            added_mass_kg: [49.0, 49.0, 49.0],
            // The notes find the simulators' 8 kg m^2 low: a 98 kg, 1.5 m x 1 m box has
            // 26.5 kg m^2, plus 50% added inertia.
            izz_kg_m2: 1.5 * 98.0 * (1.5 * 1.5 + 1.0) / 12.0,
            linear_damping: [0.0, 65.0, 0.0, 130.0],
            quadratic_damping: [148.0, 148.0, 148.0, 180.0],
            buoyancy_kg: 100.0,
            thruster_pos_m: [
                [-0.33, -0.26, -0.02],
                [-0.33, 0.26, -0.02],
                [0.53, 0.0, -0.31],
                [-0.58, 0.0, -0.31],
                [-0.06, 0.03, -0.02],
            ],
            thruster_dir: [
                [1.0, 0.0, 0.0],
                [1.0, 0.0, 0.0],
                [0.0, 0.0, 1.0],
                [0.0, 0.0, 1.0],
                [0.0, 1.0, 0.0],
            ],
            max_thrust_n: 100.0,
            thruster_tau_s: 0.2,
            current_ned_m_s: [0.0; 3],
        }
    }
}

/// Seabed depth as a function of (north, east), m.
pub type Seabed = fn(f64, f64) -> f64;

pub fn flat_seabed_17m(_x: f64, _y: f64) -> f64 {
    17.0
}

pub struct Plant {
    pub p: PlantParams,
    /// x, y, z (NED m), yaw (rad).
    pub eta: [f64; 4],
    /// u, v, w (m/s), r (rad/s) relative to the ground.
    pub nu: [f64; 4],
    /// Current thrust of each thruster, N.
    pub thrust_n: [f64; 5],
    pub seabed: Seabed,
}

impl Plant {
    pub fn new(p: PlantParams, eta: [f64; 4]) -> Self {
        Self {
            p,
            eta,
            nu: [0.0; 4],
            thrust_n: [0.0; 5],
            seabed: flat_seabed_17m,
        }
    }

    pub fn altitude_m(&self) -> f64 {
        (self.seabed)(self.eta[0], self.eta[1]) - self.eta[2]
    }

    /// Advances by `dt_s` with the thruster setpoints held, in substeps of 1 ms.
    pub fn step(&mut self, setpoints: &[f64; 5], dt_s: f64) {
        let n = (dt_s / 0.001).round().max(1.0) as usize;
        let h = dt_s / n as f64;
        for _ in 0..n {
            self.substep(setpoints, h);
        }
    }

    fn substep(&mut self, sp: &[f64; 5], h: f64) {
        let p = &self.p;
        // Thrusters: quadratic law, saturation, first-order lag.
        let mut tau = [0.0; 4];
        for i in 0..5 {
            let u = sp[i].clamp(-1.0, 1.0);
            let cmd = p.max_thrust_n * u * u.abs();
            self.thrust_n[i] += (cmd - self.thrust_n[i]) * (h / (p.thruster_tau_s + h));
            let f = self.thrust_n[i];
            let (pos, d) = (p.thruster_pos_m[i], p.thruster_dir[i]);
            tau[0] += f * d[0];
            tau[1] += f * d[1];
            tau[2] += f * d[2];
            tau[3] += f * (pos[0] * d[1] - pos[1] * d[0]);
        }
        let (s, c) = self.eta[3].sin_cos();
        // Velocity relative to the water, body frame.
        let cur = p.current_ned_m_s;
        let cur_b = [c * cur[0] + s * cur[1], -s * cur[0] + c * cur[1], cur[2]];
        let rel = [
            self.nu[0] - cur_b[0],
            self.nu[1] - cur_b[1],
            self.nu[2] - cur_b[2],
            self.nu[3],
        ];
        let mut damp = [0.0; 4];
        for i in 0..4 {
            damp[i] = (p.linear_damping[i] + p.quadratic_damping[i] * rel[i].abs()) * rel[i];
        }
        let m = [
            p.mass_kg + p.added_mass_kg[0],
            p.mass_kg + p.added_mass_kg[1],
            p.mass_kg + p.added_mass_kg[2],
        ];
        let g = 9.81;
        let net_down = (p.mass_kg - p.buoyancy_kg) * g;
        let (u, v, r) = (self.nu[0], self.nu[1], self.nu[3]);
        let acc = [
            (tau[0] + m[1] * v * r - damp[0]) / m[0],
            (tau[1] - m[0] * u * r - damp[1]) / m[1],
            (tau[2] + net_down - damp[2]) / m[2],
            (tau[3] + (m[0] - m[1]) * u * v - damp[3]) / p.izz_kg_m2,
        ];
        for i in 0..4 {
            self.nu[i] += acc[i] * h;
        }
        let (u, v, w, r) = (self.nu[0], self.nu[1], self.nu[2], self.nu[3]);
        self.eta[0] += (c * u - s * v) * h;
        self.eta[1] += (s * u + c * v) * h;
        self.eta[2] += w * h;
        self.eta[3] += r * h;
        let two_pi = std::f64::consts::TAU;
        self.eta[3] =
            (self.eta[3] + std::f64::consts::PI).rem_euclid(two_pi) - std::f64::consts::PI;
    }

    /// The navigation estimate a navigator would publish: the state, with optional Gaussian
    /// noise (std dev position m, velocity m/s, yaw rad) from a seeded generator.
    pub fn nav(&self, noise: Option<(&mut ChaCha8Rng, [f64; 3])>) -> NavState {
        let mut n = NavState {
            position_ned_m: [self.eta[0], self.eta[1], self.eta[2]],
            velocity_body_m_s: [self.nu[0], self.nu[1], self.nu[2]],
            orientation_rad: [0.0, 0.0, self.eta[3]],
            rate_body_rad_s: [0.0, 0.0, self.nu[3]],
            altitude_m: self.altitude_m(),
            altitude_valid: 1,
            valid: 1,
            ..Default::default()
        };
        if let Some((rng, [sp, sv, sy])) = noise {
            let np = Normal::new(0.0, sp).unwrap();
            let nv = Normal::new(0.0, sv).unwrap();
            let ny = Normal::new(0.0, sy).unwrap();
            for i in 0..3 {
                n.position_ned_m[i] += np.sample(rng);
                n.velocity_body_m_s[i] += nv.sample(rng);
            }
            n.orientation_rad[2] += ny.sample(rng);
            n.altitude_m += np.sample(rng);
        }
        n
    }
}

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}
