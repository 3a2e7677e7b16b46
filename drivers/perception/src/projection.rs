//! From the sonar image to the seabed and the world, under a flat-seabed assumption.
//!
//! An FLS measures only the slant range `r` and the bearing `theta` of an echo; its elevation
//! `el` inside the vertical aperture is lost. A point of the Cartesian fan image at
//! `(x, y)` (sonar metres in the fan plane, see [`crate::polar`]) has `r = hypot(x, y)`,
//! `theta = atan2(y, x)`, and lies along the sonar-frame direction
//! `d(el) = (cos el cos theta, cos el sin theta, sin el)` (x boresight, y starboard, z down,
//! `el > 0` below the boresight). Assuming the seabed is a horizontal plane `altitude` below the
//! vehicle origin (the DVL altitude) and the echo comes from `height` above it, the elevation is
//! the one that puts `p = nav + R_wb (mount + R_bs r d(el))` on the plane
//! `z = nav_z + altitude - height`; of the two solutions the one nearest the boresight is kept.
//!
//! The sonar's horizontal frame (`center_sonar_m` of a link detection) has its origin at the
//! sonar, x along the horizontal projection of the boresight, y to starboard, both horizontal.
//! Rotations are ZYX Euler angles (yaw, pitch, roll), NED world and body x forward, y
//! starboard, z down. Errors of the assumption: a sloping seabed or an echo at another height
//! shifts the point along the beam by about `dz / tan(depression)`.

use catena_bus::msg::Mounting;
use nalgebra::{Rotation3, Vector3};

/// Vehicle navigation estimate and sonar mounting at ping time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SonarPose {
    /// Vehicle origin, world NED m.
    pub position_ned_m: [f64; 3],
    /// Vehicle roll, pitch, yaw, rad.
    pub orientation_rad: [f64; 3],
    /// Sonar mounting on the vehicle.
    pub mounting: Mounting,
    /// Vehicle origin above the seabed, m.
    pub altitude_m: f64,
}

/// A point on the seabed found from an image position.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SeabedPoint {
    /// In the sonar's horizontal frame, m.
    pub sonar_m: [f64; 2],
    /// In the world, NED m (z on the plane the point was solved on).
    pub world_ned_m: [f64; 3],
    /// Elevation angle solved for, rad (positive below the boresight).
    pub elevation_rad: f64,
}

/// Vehicle attitude: ZYX Euler (roll, pitch, yaw), aerospace convention (+pitch = nose up).
fn rot(rpy: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(rpy[0], rpy[1], rpy[2])
}

/// FLS mounting: `Rz(yaw) Ry(-pitch) Rx(roll)`, so a positive mounting pitch (the tilt)
/// looks down, as `catena_bus::msg::Mounting` documents and the simulator renders.
fn mount_rot(rpy: [f64; 3]) -> Rotation3<f64> {
    Rotation3::from_euler_angles(rpy[0], -rpy[1], rpy[2])
}

impl SonarPose {
    fn r_wb(&self) -> Rotation3<f64> {
        rot(self.orientation_rad)
    }

    fn r_ws(&self) -> Rotation3<f64> {
        self.r_wb() * mount_rot(self.mounting.orientation_rad)
    }

    /// Sonar origin in the world, NED m.
    pub fn sonar_origin_ned(&self) -> Vector3<f64> {
        Vector3::from(self.position_ned_m)
            + self.r_wb() * Vector3::from(self.mounting.position_body_m)
    }

    /// Unit horizontal axes (x, y) of the sonar's horizontal frame, in NED.
    pub fn horizontal_axes(&self) -> ([f64; 2], [f64; 2]) {
        let b = self.r_ws() * Vector3::x();
        let n = (b.x * b.x + b.y * b.y).sqrt();
        let x = if n > 1e-9 {
            [b.x / n, b.y / n]
        } else {
            // Looking straight down: fall back to the vehicle heading.
            let y = self.orientation_rad[2] + self.mounting.orientation_rad[2];
            [y.cos(), y.sin()]
        };
        (x, [-x[1], x[0]])
    }

    /// Heading of the sonar's horizontal x axis in the world, rad (0 = north, + to east).
    pub fn horizontal_heading_rad(&self) -> f64 {
        let (x, _) = self.horizontal_axes();
        x[1].atan2(x[0])
    }

    /// The seabed point (at `height_m` above the seabed) seen at image position
    /// `(x_m, y_m)`; `None` when that slant range cannot reach the plane.
    pub fn image_to_seabed(&self, x_m: f64, y_m: f64, height_m: f64) -> Option<SeabedPoint> {
        let r = x_m.hypot(y_m);
        if !(r.is_finite() && r > 1e-6) {
            return None;
        }
        let theta = y_m.atan2(x_m);
        let r_ws = self.r_ws();
        let v1 = r_ws * Vector3::new(theta.cos(), theta.sin(), 0.0);
        let v2 = r_ws * Vector3::z();
        let mount_w = self.r_wb() * Vector3::from(self.mounting.position_body_m);
        // z(el) relative to the vehicle: mount_w.z + r (cos el v1.z + sin el v2.z).
        let a = r * v1.z;
        let b = r * v2.z;
        let c = self.altitude_m - height_m - mount_w.z;
        let rho = a.hypot(b);
        if rho < 1e-12 || c.abs() > rho {
            return None;
        }
        let base = b.atan2(a);
        let delta = (c / rho).acos();
        let e1 = wrap_pi(base + delta);
        let e2 = wrap_pi(base - delta);
        let el = if e1.abs() <= e2.abs() { e1 } else { e2 };
        let dir = r_ws * Vector3::new(el.cos() * theta.cos(), el.cos() * theta.sin(), el.sin());
        let rel = mount_w + r * dir; // from the vehicle origin, world axes
        let world = Vector3::from(self.position_ned_m) + rel;
        let from_sonar = world - self.sonar_origin_ned();
        let (hx, hy) = self.horizontal_axes();
        Some(SeabedPoint {
            sonar_m: [
                from_sonar.x * hx[0] + from_sonar.y * hx[1],
                from_sonar.x * hy[0] + from_sonar.y * hy[1],
            ],
            world_ned_m: [world.x, world.y, world.z],
            elevation_rad: el,
        })
    }

    /// A point of the sonar's horizontal frame (m) in the world (NED, at depth `z_ned_m`).
    pub fn sonar_horizontal_to_world(&self, p: [f64; 2], z_ned_m: f64) -> [f64; 3] {
        let o = self.sonar_origin_ned();
        let (hx, hy) = self.horizontal_axes();
        [
            o.x + p[0] * hx[0] + p[1] * hy[0],
            o.y + p[0] * hx[1] + p[1] * hy[1],
            z_ned_m,
        ]
    }

    /// Depth of the seabed below this pose (NED z), m.
    pub fn seabed_z_ned(&self) -> f64 {
        self.position_ned_m[2] + self.altitude_m
    }

    /// Image position `(x, y)` (fan plane, sonar metres) at which a world point appears: the
    /// exact forward model the inverse above undoes (range and bearing of the point in the
    /// sonar frame). For tests and evaluation.
    pub fn world_to_image(&self, p_ned: [f64; 3]) -> [f64; 2] {
        let rel = Vector3::from(p_ned) - self.sonar_origin_ned();
        let s = self.r_ws().inverse() * rel;
        let r = s.norm();
        let theta = s.y.atan2(s.x);
        [r * theta.cos(), r * theta.sin()]
    }
}

fn wrap_pi(a: f64) -> f64 {
    (a + std::f64::consts::PI).rem_euclid(2.0 * std::f64::consts::PI) - std::f64::consts::PI
}

#[cfg(test)]
mod tests {
    use super::*;

    fn pose(yaw: f64, roll: f64, pitch: f64) -> SonarPose {
        SonarPose {
            position_ned_m: [10.0, -4.0, 5.0],
            orientation_rad: [roll, pitch, yaw],
            mounting: Mounting {
                position_body_m: [0.6, 0.0, 0.3],
                orientation_rad: [0.0, 15f64.to_radians(), 0.0],
            },
            altitude_m: 1.2,
        }
    }

    #[test]
    fn seabed_points_round_trip_through_the_image() {
        for (yaw, roll, pitch) in [(0.0, 0.0, 0.0), (0.7, 0.02, -0.03), (-2.5, -0.03, 0.04)] {
            let p = pose(yaw, roll, pitch);
            let height = 0.07;
            let z = p.seabed_z_ned() - height;
            for (fx, fy) in [(2.0, 0.0), (1.5, 0.3), (3.0, -0.6)] {
                // A point fx ahead, fy to starboard of the sonar, horizontally.
                let w = p.sonar_horizontal_to_world([fx, fy], z);
                let img = p.world_to_image(w);
                let back = p.image_to_seabed(img[0], img[1], height).unwrap();
                for k in 0..3 {
                    assert!(
                        (back.world_ned_m[k] - w[k]).abs() < 1e-9,
                        "{k}: {back:?} vs {w:?}"
                    );
                }
                assert!((back.sonar_m[0] - fx).abs() < 1e-9 && (back.sonar_m[1] - fy).abs() < 1e-9);
                // Elevation inside a 14 deg aperture for these points.
                assert!(back.elevation_rad.abs() < 0.3, "{}", back.elevation_rad);
            }
        }
    }

    #[test]
    fn slant_range_is_longer_than_ground_range() {
        let p = pose(0.0, 0.0, 0.0);
        let s = p.image_to_seabed(2.0, 0.0, 0.0).unwrap();
        assert!(s.sonar_m[0] < 2.0 && s.sonar_m[0] > 1.5, "{s:?}");
        assert!(s.sonar_m[1].abs() < 1e-9);
        // Bearing to starboard stays to starboard.
        let s = p.image_to_seabed(2.0, 0.3, 0.0).unwrap();
        assert!(s.sonar_m[1] > 0.25, "{s:?}");
    }

    #[test]
    fn unreachable_ranges_are_none() {
        let p = pose(0.0, 0.0, 0.0);
        // The seabed is ~0.9 m below the sonar: a 0.5 m range never reaches it.
        assert!(p.image_to_seabed(0.5, 0.0, 0.0).is_none());
        assert!(p.image_to_seabed(0.0, 0.0, 0.0).is_none());
        assert!(p.image_to_seabed(f64::NAN, 0.0, 0.0).is_none());
    }

    #[test]
    fn world_heading_follows_yaw() {
        let p = pose(std::f64::consts::FRAC_PI_2, 0.0, 0.0);
        assert!((p.horizontal_heading_rad() - std::f64::consts::FRAC_PI_2).abs() < 1e-12);
        // A point ahead of the sonar is east of it.
        let w = p.sonar_horizontal_to_world([2.0, 0.0], 6.0);
        let o = p.sonar_origin_ned();
        assert!((w[1] - o.y - 2.0).abs() < 1e-12 && (w[0] - o.x).abs() < 1e-12);
    }
}
