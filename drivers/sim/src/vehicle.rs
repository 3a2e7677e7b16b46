//! Girona 500-class vehicle: Fossen rigid-body + hydrodynamic model, five thrusters.
//!
//! Model (Fossen, *Handbook of Marine Craft Hydrodynamics and Motion Control*, 2011, ch. 6-8):
//! `M nu_r_dot + C(nu_r) nu_r + D(nu_r) nu_r + g(eta) = tau` on the velocity relative to the
//! water `nu_r = nu - nu_c` (irrotational, constant current), so the vehicle drifts with the
//! current. Actuated: surge, sway, heave and yaw (the paper's 4 DOF, Ribas et al. 2012).
//! Roll and pitch are integrated too but only restored passively by the buoyancy/gravity
//! couple (the Girona 500's floats sit on top, its heavy hull below), so they stay small.
//!
//! Parameter sources (see `../shared/notes/vehicle-and-sensors.md`):
//! - mass 98 kg, buoyancy 100 kg (slightly positive): COLA2 simulator
//!   `cola2_sim/config/dynamics.yaml` and UWSim `dynamics_g500.yaml`;
//! - added mass 0.5 m on translations: COLA2 simulator;
//! - linear damping (u, v, w, r) = (0, 65, 0, 130), quadratic (148, 148, 148, 180): COLA2 sim;
//! - yaw inertia: the simulators' 8 kg m^2 is low for a 1.5 m x 1 m body, so the inertia of a
//!   uniform 98 kg box of that size is used (Izz = m (1.5^2 + 1^2) / 12 = 26.5 kg m^2), plus 50 %
//!   added inertia; roll/pitch likewise (Ribas et al. 2012 give the 1.5 x 1 x 1 m envelope);
//! - thrusters: positions from Stonefish's Girona 500 model, f = f_max u |u| with f_max = 100 N
//!   (lower end of the 100-150 N of the public sims), first-order lag tau = 0.2 s.
//!   The same geometry is the controller's allocation contract (`/tmp/team/notes/control.md`).
//!
//! Frames: world NED; body x forward, y starboard, z down; the body origin is the centre of
//! gravity. Angles in rad, yaw 0 = north, positive towards east.

use nalgebra::{Matrix3, Rotation3, Vector3};
use serde::Serialize;

use catena_bus::msg::NUM_THRUSTERS;

/// Gravity, m/s^2.
pub const GRAVITY_M_S2: f64 = 9.81;
/// Water density used for buoyancy, kg/m^3 (buoyancy is given as displaced mass, so only
/// documents the convention).
pub const WATER_DENSITY_KG_M3: f64 = 1025.0;

/// One thruster: where it is and where it pushes for a positive setpoint.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Thruster {
    /// Position in the body frame, m.
    pub position_body_m: [f64; 3],
    /// Unit direction of the force for a positive setpoint, body frame.
    pub direction_body: [f64; 3],
}

/// Physical parameters (SI units).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct VehicleParams {
    pub mass_kg: f64,
    /// Mass of the displaced water, kg (buoyancy = this x g, upwards).
    pub buoyancy_kg: f64,
    /// Centre of buoyancy in the body frame, m (above the centre of gravity: negative z).
    pub center_of_buoyancy_body_m: [f64; 3],
    /// Rigid-body inertia about x, y, z, kg m^2.
    pub inertia_kg_m2: [f64; 3],
    /// Added mass on u, v, w (kg) and added inertia on p, q, r (kg m^2).
    pub added_mass: [f64; 6],
    /// Linear damping on u, v, w (N s/m) and p, q, r (N m s/rad).
    pub linear_damping: [f64; 6],
    /// Quadratic damping on u, v, w (N s^2/m^2) and p, q, r (N m s^2/rad^2).
    pub quadratic_damping: [f64; 6],
    /// Thrusters in the order surge port, surge starboard, heave bow, heave stern, sway.
    pub thrusters: [Thruster; NUM_THRUSTERS],
    /// Thrust at setpoint 1, N (thrust = max u |u|).
    pub max_thrust_n: f64,
    /// Thruster first-order time constant, s.
    pub thruster_tau_s: f64,
    /// Setpoints older than this (sim time) are replaced by zero, s.
    pub setpoint_timeout_s: f64,
    /// Distance from the origin down to the bottom of the hull, m (seabed contact).
    pub hull_below_origin_m: f64,
}

impl Default for VehicleParams {
    fn default() -> Self {
        let m = 98.0;
        let ixx = m * (1.0 * 1.0 + 1.0 * 1.0) / 12.0;
        let iyy = m * (1.5 * 1.5 + 1.0 * 1.0) / 12.0;
        let izz = m * (1.5 * 1.5 + 1.0 * 1.0) / 12.0;
        VehicleParams {
            mass_kg: m,
            buoyancy_kg: 100.0,
            // Floats on top: buoyancy centre ~0.1 m above the centre of gravity (passive
            // roll/pitch stability; Ribas et al. 2012 describe the vehicle as passively stable).
            center_of_buoyancy_body_m: [0.0, 0.0, -0.1],
            inertia_kg_m2: [ixx, iyy, izz],
            added_mass: [0.5 * m, 0.5 * m, 0.5 * m, 0.5 * ixx, 0.5 * iyy, 0.5 * izz],
            linear_damping: [0.0, 65.0, 0.0, 130.0, 130.0, 130.0],
            quadratic_damping: [148.0, 148.0, 148.0, 180.0, 180.0, 180.0],
            thrusters: [
                Thruster {
                    position_body_m: [-0.33, -0.26, -0.02],
                    direction_body: [1.0, 0.0, 0.0],
                },
                Thruster {
                    position_body_m: [-0.33, 0.26, -0.02],
                    direction_body: [1.0, 0.0, 0.0],
                },
                Thruster {
                    position_body_m: [0.53, 0.0, -0.31],
                    direction_body: [0.0, 0.0, 1.0],
                },
                Thruster {
                    position_body_m: [-0.58, 0.0, -0.31],
                    direction_body: [0.0, 0.0, 1.0],
                },
                Thruster {
                    position_body_m: [-0.06, 0.03, -0.02],
                    direction_body: [0.0, 1.0, 0.0],
                },
            ],
            max_thrust_n: 100.0,
            thruster_tau_s: 0.2,
            setpoint_timeout_s: 0.5,
            hull_below_origin_m: 0.4,
        }
    }
}

impl VehicleParams {
    /// The 6 x 5 thruster matrix: body wrench (X, Y, Z, K, M, N) per newton of each thruster.
    pub fn thruster_matrix(&self) -> [[f64; NUM_THRUSTERS]; 6] {
        let mut b = [[0.0; NUM_THRUSTERS]; 6];
        for (j, t) in self.thrusters.iter().enumerate() {
            let d = Vector3::from(t.direction_body);
            let r = Vector3::from(t.position_body_m);
            let m = r.cross(&d);
            for i in 0..3 {
                b[i][j] = d[i];
                b[i + 3][j] = m[i];
            }
        }
        b
    }
}

/// Vehicle state. Position NED m, orientation (roll, pitch, yaw) rad, body velocities over
/// the ground (u, v, w) m/s and (p, q, r) rad/s.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize)]
pub struct VehicleState {
    pub position_ned_m: [f64; 3],
    pub orientation_rad: [f64; 3],
    pub velocity_body_m_s: [f64; 3],
    pub rate_body_rad_s: [f64; 3],
}

impl VehicleState {
    /// Body-to-world rotation.
    pub fn rotation(&self) -> Rotation3<f64> {
        let [r, p, y] = self.orientation_rad;
        Rotation3::from_euler_angles(r, p, y)
    }
}

/// The simulated vehicle. Time is the vehicle's own simulated time (s), advanced by `step`.
#[derive(Debug, Clone)]
pub struct Vehicle {
    pub params: VehicleParams,
    state: VehicleState,
    /// Lagged (actual) normalised thruster commands, -1..1.
    actual: [f64; NUM_THRUSTERS],
    /// Last commanded setpoints and the time they arrived.
    commanded: [f64; NUM_THRUSTERS],
    commanded_at_s: Option<f64>,
    current_ned_m_s: Vector3<f64>,
    time_s: f64,
    seabed_contacts: u64,
    thruster_b: [[f64; NUM_THRUSTERS]; 6],
}

impl Vehicle {
    pub fn new(params: VehicleParams, start: VehicleState) -> Vehicle {
        let thruster_b = params.thruster_matrix();
        Vehicle {
            params,
            state: start,
            actual: [0.0; NUM_THRUSTERS],
            commanded: [0.0; NUM_THRUSTERS],
            commanded_at_s: None,
            current_ned_m_s: Vector3::zeros(),
            time_s: 0.0,
            seabed_contacts: 0,
            thruster_b,
        }
    }

    /// Water current in the world frame, m/s (constant; the water moves, the vehicle drifts).
    pub fn set_current(&mut self, current_ned_m_s: Vector3<f64>) {
        self.current_ned_m_s = current_ned_m_s;
    }

    /// New thruster setpoints (normalised, clamped to -1..1; non-finite values count as 0),
    /// received at the vehicle's current time.
    pub fn command(&mut self, setpoints: &[f64; NUM_THRUSTERS]) {
        for (c, s) in self.commanded.iter_mut().zip(setpoints) {
            *c = if s.is_finite() {
                s.clamp(-1.0, 1.0)
            } else {
                0.0
            };
        }
        self.commanded_at_s = Some(self.time_s);
    }

    /// The setpoints in force now: zero when none arrived for `setpoint_timeout_s`.
    pub fn effective_setpoints(&self) -> [f64; NUM_THRUSTERS] {
        match self.commanded_at_s {
            Some(t) if self.time_s - t <= self.params.setpoint_timeout_s + 1e-9 => self.commanded,
            _ => [0.0; NUM_THRUSTERS],
        }
    }

    pub fn state(&self) -> &VehicleState {
        &self.state
    }

    pub fn set_state(&mut self, s: VehicleState) {
        self.state = s;
    }

    pub fn time_s(&self) -> f64 {
        self.time_s
    }

    /// Thrust of each thruster now, N.
    pub fn thrust_n(&self) -> [f64; NUM_THRUSTERS] {
        self.actual.map(|a| self.params.max_thrust_n * a * a.abs())
    }

    /// Number of steps in which the hull touched the seabed (and was stopped by it).
    pub fn seabed_contacts(&self) -> u64 {
        self.seabed_contacts
    }

    /// Advances the vehicle by `dt_s`. `seabed_z_m` is the seabed depth below the vehicle,
    /// used for contact (the hull cannot go through it; the surface is z = 0).
    pub fn step(&mut self, dt_s: f64, seabed_z_m: f64) {
        if !(dt_s > 0.0 && dt_s.is_finite()) {
            return;
        }
        // Sub-steps of at most 10 ms for RK4.
        let n = (dt_s / 0.01).ceil().max(1.0) as usize;
        let h = dt_s / n as f64;
        for _ in 0..n {
            let cmd = self.effective_setpoints();
            let alpha = 1.0 - (-h / self.params.thruster_tau_s.max(1e-6)).exp();
            for (a, c) in self.actual.iter_mut().zip(cmd) {
                *a += (c - *a) * alpha;
            }
            let thrust = self.thrust_n();
            let mut tau = [0.0; 6];
            for (i, row) in self.thruster_b.iter().enumerate() {
                tau[i] = row.iter().zip(&thrust).map(|(b, f)| b * f).sum();
            }
            let x0 = pack(&self.state);
            let k1 = self.deriv(&x0, &tau);
            let k2 = self.deriv(&add(&x0, &k1, h / 2.0), &tau);
            let k3 = self.deriv(&add(&x0, &k2, h / 2.0), &tau);
            let k4 = self.deriv(&add(&x0, &k3, h), &tau);
            let mut x = x0;
            for i in 0..12 {
                x[i] += h / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
            }
            self.state = unpack(&x);
            self.constrain(seabed_z_m);
            self.time_s += h;
        }
    }

    fn constrain(&mut self, seabed_z_m: f64) {
        let s = &mut self.state;
        s.orientation_rad[2] = wrap_pi(s.orientation_rad[2]);
        let r = s.rotation();
        // World vertical velocity of the origin.
        let v_ned = r * Vector3::from(s.velocity_body_m_s);
        let fix = |v_ned: Vector3<f64>, s: &mut VehicleState| {
            let vb = r.inverse() * v_ned;
            s.velocity_body_m_s = vb.into();
        };
        if s.position_ned_m[2] < 0.0 {
            s.position_ned_m[2] = 0.0;
            if v_ned.z < 0.0 {
                fix(Vector3::new(v_ned.x, v_ned.y, 0.0), s);
            }
        }
        let floor = seabed_z_m - self.params.hull_below_origin_m;
        if seabed_z_m.is_finite() && s.position_ned_m[2] > floor {
            s.position_ned_m[2] = floor;
            self.seabed_contacts += 1;
            if v_ned.z > 0.0 {
                fix(Vector3::new(v_ned.x, v_ned.y, 0.0), s);
            }
        }
    }

    /// State derivative. x = [x y z roll pitch yaw u v w p q r].
    fn deriv(&self, x: &[f64; 12], tau: &[f64; 6]) -> [f64; 12] {
        let p = &self.params;
        let (roll, pitch, yaw) = (x[3], x[4], x[5]);
        let rot = Rotation3::from_euler_angles(roll, pitch, yaw);
        let nu = Vector3::new(x[6], x[7], x[8]);
        let omega = Vector3::new(x[9], x[10], x[11]);
        // Current in the body frame and the velocity relative to the water.
        let nu_c = rot.inverse() * self.current_ned_m_s;
        let nu_r = nu - nu_c;

        let m = [
            p.mass_kg + p.added_mass[0],
            p.mass_kg + p.added_mass[1],
            p.mass_kg + p.added_mass[2],
        ];
        let inertia = [
            p.inertia_kg_m2[0] + p.added_mass[3],
            p.inertia_kg_m2[1] + p.added_mass[4],
            p.inertia_kg_m2[2] + p.added_mass[5],
        ];
        // Coriolis and centripetal terms (diagonal M): C(nu) nu = omega x (M nu).
        let mnu = Vector3::new(m[0] * nu_r.x, m[1] * nu_r.y, m[2] * nu_r.z);
        let c_lin = omega.cross(&mnu);
        let iw = Vector3::new(
            inertia[0] * omega.x,
            inertia[1] * omega.y,
            inertia[2] * omega.z,
        );
        let c_rot = omega.cross(&iw) + nu_r.cross(&mnu);
        // Damping on the relative velocity.
        let d = |i: usize, v: f64| (p.linear_damping[i] + p.quadratic_damping[i] * v.abs()) * v;
        // Gravity and buoyancy in the body frame.
        let w = p.mass_kg * GRAVITY_M_S2;
        let b = p.buoyancy_kg * GRAVITY_M_S2;
        let down_body = rot.inverse() * Vector3::new(0.0, 0.0, 1.0);
        let f_grav = down_body * w;
        let f_buoy = -down_body * b;
        let m_restoring = Vector3::from(p.center_of_buoyancy_body_m).cross(&f_buoy);
        let f = f_grav + f_buoy;

        let mut acc = [0.0; 6];
        for i in 0..3 {
            acc[i] = (tau[i] - c_lin[i] - d(i, nu_r[i]) + f[i]) / m[i];
            acc[i + 3] = (tau[i + 3] - c_rot[i] - d(i + 3, omega[i]) + m_restoring[i]) / inertia[i];
        }
        // nu = nu_r + nu_c and d(nu_c)/dt = -omega x nu_c for a constant world current.
        let dnu_c = -omega.cross(&nu_c);
        let pos_dot = rot * nu;
        let (sr, cr) = roll.sin_cos();
        let cp = pitch.cos().max(1e-3);
        let tp = pitch.tan();
        let roll_dot = omega.x + (omega.y * sr + omega.z * cr) * tp;
        let pitch_dot = omega.y * cr - omega.z * sr;
        let yaw_dot = (omega.y * sr + omega.z * cr) / cp;
        [
            pos_dot.x,
            pos_dot.y,
            pos_dot.z,
            roll_dot,
            pitch_dot,
            yaw_dot,
            acc[0] + dnu_c.x,
            acc[1] + dnu_c.y,
            acc[2] + dnu_c.z,
            acc[3],
            acc[4],
            acc[5],
        ]
    }
}

fn pack(s: &VehicleState) -> [f64; 12] {
    let mut x = [0.0; 12];
    x[0..3].copy_from_slice(&s.position_ned_m);
    x[3..6].copy_from_slice(&s.orientation_rad);
    x[6..9].copy_from_slice(&s.velocity_body_m_s);
    x[9..12].copy_from_slice(&s.rate_body_rad_s);
    x
}

fn unpack(x: &[f64; 12]) -> VehicleState {
    VehicleState {
        position_ned_m: [x[0], x[1], x[2]],
        orientation_rad: [x[3], x[4], x[5]],
        velocity_body_m_s: [x[6], x[7], x[8]],
        rate_body_rad_s: [x[9], x[10], x[11]],
    }
}

fn add(x: &[f64; 12], k: &[f64; 12], h: f64) -> [f64; 12] {
    let mut y = *x;
    for i in 0..12 {
        y[i] += k[i] * h;
    }
    y
}

/// Wraps an angle to (-pi, pi].
pub fn wrap_pi(a: f64) -> f64 {
    let two_pi = 2.0 * std::f64::consts::PI;
    let mut w = a % two_pi;
    if w <= -std::f64::consts::PI {
        w += two_pi;
    } else if w > std::f64::consts::PI {
        w -= two_pi;
    }
    w
}

/// Rotation matrix from (roll, pitch, yaw), body to world (ZYX convention).
pub fn rotation_from_euler(rpy: [f64; 3]) -> Matrix3<f64> {
    *Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2]).matrix()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn start() -> VehicleState {
        VehicleState {
            position_ned_m: [0.0, 0.0, 5.0],
            ..Default::default()
        }
    }

    fn run(v: &mut Vehicle, seconds: f64, sp: Option<[f64; 5]>) {
        let steps = (seconds / 0.01).round() as usize;
        for _ in 0..steps {
            if let Some(sp) = sp {
                v.command(&sp);
            }
            v.step(0.01, 100.0);
        }
    }

    #[test]
    fn full_surge_reaches_a_girona_like_terminal_speed() {
        let mut v = Vehicle::new(VehicleParams::default(), start());
        run(&mut v, 40.0, Some([1.0, 1.0, 0.0, 0.0, 0.0]));
        let u = v.state().velocity_body_m_s[0];
        // 2 x 100 N against 148 u^2: sqrt(200/148) = 1.16 m/s (Girona 500: ~1 m/s class)
        assert!((u - (200.0f64 / 148.0).sqrt()).abs() < 0.02, "u = {u}");
        assert!(
            v.state().orientation_rad[2].abs() < 1e-6,
            "symmetric thrust must not turn"
        );
        assert!(
            v.state().orientation_rad[1].abs() < 0.05,
            "pitch stays small"
        );
    }

    #[test]
    fn thrust_stops_half_a_second_after_the_last_setpoint() {
        let mut v = Vehicle::new(VehicleParams::default(), start());
        run(&mut v, 2.0, Some([0.5, 0.5, 0.0, 0.0, 0.0]));
        assert!(v.thrust_n()[0] > 20.0);
        run(&mut v, 0.45, None);
        assert!(v.effective_setpoints()[0] > 0.0, "still within 0.5 s");
        run(&mut v, 0.1, None);
        assert_eq!(v.effective_setpoints(), [0.0; 5]);
        run(&mut v, 2.0, None);
        assert!(v.thrust_n()[0].abs() < 0.1, "lag decays to zero");
    }

    #[test]
    fn differential_surge_turns_to_starboard_and_positive_buoyancy_rises() {
        let mut v = Vehicle::new(VehicleParams::default(), start());
        run(&mut v, 3.0, Some([0.6, -0.6, 0.0, 0.0, 0.0]));
        assert!(
            v.state().rate_body_rad_s[2] > 0.05,
            "port forward -> +yaw rate"
        );
        let mut v = Vehicle::new(VehicleParams::default(), start());
        run(&mut v, 10.0, Some([0.0; 5]));
        assert!(v.state().position_ned_m[2] < 4.5, "rises: B > W");
    }

    #[test]
    fn current_carries_the_vehicle_and_setpoints_saturate() {
        let mut v = Vehicle::new(VehicleParams::default(), start());
        v.set_current(Vector3::new(0.0, 0.2, 0.0));
        run(&mut v, 60.0, Some([0.0, 0.0, 0.1, 0.1, 0.0]));
        let ve = v.state().rotation() * Vector3::from(v.state().velocity_body_m_s);
        assert!((ve.y - 0.2).abs() < 0.02, "drifts with the water: {ve:?}");
        let mut w = Vehicle::new(VehicleParams::default(), start());
        w.command(&[5.0, f64::NAN, 0.0, 0.0, 0.0]);
        assert_eq!(w.effective_setpoints()[0], 1.0);
        assert_eq!(w.effective_setpoints()[1], 0.0);
    }

    #[test]
    fn roll_and_pitch_are_passively_restored() {
        let mut s = start();
        s.orientation_rad = [0.3, -0.2, 1.0];
        let mut v = Vehicle::new(VehicleParams::default(), s);
        run(&mut v, 15.0, Some([0.5, 0.5, 0.3, 0.3, 0.4]));
        let [r, p, _] = v.state().orientation_rad;
        assert!(r.abs() < 0.01 && p.abs() < 0.03, "roll {r} pitch {p}");
    }

    #[test]
    fn the_seabed_and_the_surface_stop_the_vehicle() {
        let mut v = Vehicle::new(VehicleParams::default(), start());
        for _ in 0..2000 {
            v.command(&[0.0, 0.0, 1.0, 1.0, 0.0]);
            v.step(0.01, 7.0);
        }
        assert!((v.state().position_ned_m[2] - 6.6).abs() < 1e-9);
        assert!(v.seabed_contacts() > 0);
        let mut v = Vehicle::new(VehicleParams::default(), start());
        for _ in 0..4000 {
            v.command(&[0.0, 0.0, -1.0, -1.0, 0.0]);
            v.step(0.01, 7.0);
        }
        assert_eq!(v.state().position_ned_m[2], 0.0);
    }
}
