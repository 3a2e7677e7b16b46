//! Grouping of template detections (the paper's robustness step): the template detections of
//! the last m enhanced images are moved into the newest image's coordinates with the
//! registration displacements, and a link part is valid when at least k detections of the same
//! template type fall within a neighbourhood.
//!
//! Positions are in the Cartesian fan image, in sonar metres (x forward, y starboard, the fan
//! plane; see [`crate::polar`]). Orientations as in [`crate::templates`], in [-pi/2, pi/2).
//!
//! "Same type" takes the symmetry of a link into account: a lower-left corner at orientation phi
//! is the very same appearance as an upper-right corner at phi + pi, so when moving a detection
//! turns its orientation past ±pi/2 it changes type to its half-turn counterpart, and the
//! clustering compares corner detections by their appearance (family and full-turn direction).
//! (Every type has a half-turn counterpart: the straight side on the left at phi is the one on
//! the right at phi + pi.)

use crate::templates::{is_odd_half_turn, wrap_axial, PartType};
use nalgebra::{Isometry2, Point2};
use std::collections::VecDeque;
use std::f64::consts::PI;

/// One template's location in one enhanced image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TemplateDetection {
    pub part: PartType,
    /// Template orientation, rad, [-pi/2, pi/2).
    pub orientation_rad: f64,
    /// Anchor of the part, sonar metres (x forward, y starboard).
    pub position_m: [f64; 2],
    /// NCC score.
    pub score: f64,
}

impl TemplateDetection {
    /// The detection expressed in another image's coordinates: `to_new` maps positions of the
    /// image it was found in to the new image (`p_new = to_new * p_old`).
    pub fn moved(&self, to_new: &Isometry2<f64>) -> TemplateDetection {
        let p = to_new * Point2::new(self.position_m[0], self.position_m[1]);
        let raw = self.orientation_rad + to_new.rotation.angle();
        let wrapped = wrap_axial(raw);
        // Did the orientation cross the ±pi/2 seam? Then the part is its half-turn counterpart.
        let part = if is_odd_half_turn(raw, wrapped) {
            self.part.rotated_half_turn()
        } else {
            self.part
        };
        TemplateDetection {
            part,
            orientation_rad: wrapped,
            position_m: [p.x, p.y],
            score: self.score,
        }
    }

    /// Appearance key: (family, direction over a full turn). Families of half-turn
    /// counterparts: 0 = {lower-left, upper-right}, 1 = {upper-left, lower-right},
    /// 2 = {straight-left, straight-right}.
    fn appearance(&self) -> (u8, f64) {
        match self.part {
            PartType::CornerLowerLeft => (0, self.orientation_rad),
            PartType::CornerUpperRight => (0, self.orientation_rad + PI),
            PartType::CornerUpperLeft => (1, self.orientation_rad),
            PartType::CornerLowerRight => (1, self.orientation_rad + PI),
            PartType::StraightLeft => (2, self.orientation_rad),
            PartType::StraightRight => (2, self.orientation_rad + PI),
            PartType::EdgeLowerEnd => (3, self.orientation_rad),
            PartType::EdgeUpperEnd => (3, self.orientation_rad + PI),
            // Its own counterpart: compared axially (family 4).
            PartType::EdgeMiddle => (4, self.orientation_rad),
        }
    }
}

/// A valid link part: a cluster of at least k template detections.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupedPart {
    pub part: PartType,
    /// Orientation, rad, [-pi/2, pi/2): score-weighted mean of the members.
    pub orientation_rad: f64,
    /// Score-weighted mean anchor position, sonar metres (newest image).
    pub position_m: [f64; 2],
    /// Mean NCC score of the members.
    pub score: f64,
    /// Number of template detections in the cluster.
    pub support: usize,
}

/// Parameters of [`group`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct GroupingParams {
    /// k.
    pub min_detections: usize,
    /// Neighbourhood radius, m.
    pub radius_m: f64,
    /// Largest orientation difference between members, rad.
    pub angle_tolerance_rad: f64,
}

fn angle_diff(a: f64, b: f64, period: f64) -> f64 {
    let d = (a - b).rem_euclid(period);
    d.min(period - d)
}

/// Clusters detections (all in one image's coordinates) into valid link parts.
///
/// Greedy and deterministic: the detection with the most compatible neighbours (same
/// appearance family, within the radius and the angle tolerance; ties by score, then input
/// order) seeds a cluster made of those neighbours; they are removed and the search repeats
/// while a seed has at least `min_detections` members.
pub fn group(detections: &[TemplateDetection], p: &GroupingParams) -> Vec<GroupedPart> {
    let keys: Vec<(u8, f64)> = detections.iter().map(|d| d.appearance()).collect();
    let compatible = |i: usize, j: usize| -> bool {
        let (fi, ai) = keys[i];
        let (fj, aj) = keys[j];
        if fi != fj {
            return false;
        }
        let period = if fi == 4 { PI } else { 2.0 * PI };
        if angle_diff(ai, aj, period) > p.angle_tolerance_rad {
            return false;
        }
        let (a, b) = (detections[i].position_m, detections[j].position_m);
        (a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) <= p.radius_m * p.radius_m
    };
    // Neighbour lists once (O(n^2) pair tests), then greedy seeds with incrementally
    // maintained counts of alive compatible neighbours (each detection is its own neighbour).
    let n = detections.len();
    let mut neigh: Vec<Vec<usize>> = vec![Vec::new(); n];
    for i in 0..n {
        neigh[i].push(i);
        for j in i + 1..n {
            if compatible(i, j) {
                neigh[i].push(j);
                neigh[j].push(i);
            }
        }
    }
    let mut count: Vec<usize> = neigh.iter().map(|v| v.len()).collect();
    let mut alive = vec![true; n];
    let mut out = Vec::new();
    loop {
        let mut best: Option<usize> = None;
        for i in 0..n {
            if !alive[i] {
                continue;
            }
            let better = match best {
                None => true,
                Some(b) => {
                    count[i] > count[b]
                        || (count[i] == count[b] && detections[i].score > detections[b].score)
                }
            };
            if better {
                best = Some(i);
            }
        }
        let Some(seed) = best else { break };
        if count[seed] < p.min_detections.max(1) {
            break;
        }
        let members: Vec<usize> = neigh[seed].iter().copied().filter(|&j| alive[j]).collect();
        for &j in &members {
            alive[j] = false;
        }
        for &j in &members {
            for &k in &neigh[j] {
                count[k] = count[k].saturating_sub(1);
            }
        }
        out.push(summarise(detections, &keys, &members, keys[seed]));
    }
    out
}

fn summarise(
    d: &[TemplateDetection],
    keys: &[(u8, f64)],
    members: &[usize],
    seed_key: (u8, f64),
) -> GroupedPart {
    let wsum: f64 = members.iter().map(|&j| d[j].score.max(1e-3)).sum();
    let mut pos = [0.0; 2];
    // Circular mean of the appearance direction (axial for family 4: doubled angles).
    let (family, seed_dir) = seed_key;
    let mult = if family == 4 { 2.0 } else { 1.0 };
    let (mut cs, mut sn) = (0.0, 0.0);
    for &j in members {
        let w = d[j].score.max(1e-3) / wsum;
        pos[0] += w * d[j].position_m[0];
        pos[1] += w * d[j].position_m[1];
        cs += w * (mult * keys[j].1).cos();
        sn += w * (mult * keys[j].1).sin();
    }
    let dir = if cs == 0.0 && sn == 0.0 {
        seed_dir
    } else {
        sn.atan2(cs) / mult
    };
    // Back from (family, direction) to (type, orientation in [-pi/2, pi/2)).
    let base = match family {
        0 => PartType::CornerLowerLeft,
        1 => PartType::CornerUpperLeft,
        2 => PartType::StraightLeft,
        3 => PartType::EdgeLowerEnd,
        _ => PartType::EdgeMiddle,
    };
    let w = wrap_axial(dir);
    let (part, orientation) = if is_odd_half_turn(dir, w) {
        (base.rotated_half_turn(), w)
    } else {
        (base, w)
    };
    GroupedPart {
        part,
        orientation_rad: orientation,
        position_m: pos,
        score: members.iter().map(|&j| d[j].score).sum::<f64>() / members.len() as f64,
        support: members.len(),
    }
}

/// The detections of the last m enhanced images, kept in the newest image's coordinates.
#[derive(Debug, Clone, Default)]
pub struct Accumulator {
    capacity: usize,
    images: VecDeque<Vec<TemplateDetection>>,
}

impl Accumulator {
    /// Keeps the detections of `images` (m) enhanced images.
    pub fn new(images: usize) -> Self {
        Self {
            capacity: images.max(1),
            images: VecDeque::new(),
        }
    }

    /// Adds the detections of a new enhanced image. `prev_to_new` maps the previous enhanced
    /// image's coordinates to the new one's (from the composed registrations); every stored
    /// detection is moved with it. The oldest image beyond m is dropped.
    pub fn push(&mut self, prev_to_new: &Isometry2<f64>, detections: Vec<TemplateDetection>) {
        for img in self.images.iter_mut() {
            for d in img.iter_mut() {
                *d = d.moved(prev_to_new);
            }
        }
        self.images.push_back(detections);
        while self.images.len() > self.capacity {
            self.images.pop_front();
        }
    }

    /// Number of images held (<= m).
    pub fn len(&self) -> usize {
        self.images.len()
    }

    pub fn is_empty(&self) -> bool {
        self.images.is_empty()
    }

    /// True when m images are held.
    pub fn is_full(&self) -> bool {
        self.images.len() == self.capacity
    }

    /// Every held detection (oldest image first), in the newest image's coordinates.
    pub fn detections(&self) -> Vec<TemplateDetection> {
        self.images.iter().flatten().copied().collect()
    }

    /// Forgets everything (e.g. after a gap in the frames).
    pub fn clear(&mut self) {
        self.images.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::Vector2;

    fn det(part: PartType, phi: f64, x: f64, y: f64, score: f64) -> TemplateDetection {
        TemplateDetection {
            part,
            orientation_rad: phi,
            position_m: [x, y],
            score,
        }
    }

    fn params() -> GroupingParams {
        GroupingParams {
            min_detections: 3,
            radius_m: 0.05,
            angle_tolerance_rad: 0.6,
        }
    }

    #[test]
    fn k_detections_in_a_neighbourhood_make_a_part_and_outliers_do_not() {
        let d = vec![
            det(PartType::CornerLowerLeft, 0.0, 1.00, 0.00, 0.8),
            det(PartType::CornerLowerLeft, 0.1, 1.02, 0.01, 0.7),
            det(PartType::CornerLowerLeft, -0.1, 0.99, -0.01, 0.9),
            // Same place, other type: not counted for the corner.
            det(PartType::StraightLeft, 0.0, 1.00, 0.00, 0.9),
            // Far away, same type.
            det(PartType::CornerLowerLeft, 0.0, 1.50, 0.30, 0.9),
            det(PartType::CornerLowerLeft, 0.0, 1.30, -0.30, 0.9),
        ];
        let g = group(&d, &params());
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].part, PartType::CornerLowerLeft);
        assert_eq!(g[0].support, 3);
        assert!((g[0].position_m[0] - 1.0035).abs() < 0.01);
        assert!(g[0].orientation_rad.abs() < 0.05);
        assert!((g[0].score - 0.8).abs() < 1e-9);
        // With k = 4 nothing is valid.
        let p4 = GroupingParams {
            min_detections: 4,
            ..params()
        };
        assert!(group(&d, &p4).is_empty());
    }

    #[test]
    fn corners_across_the_orientation_seam_are_one_part() {
        // A corner whose orientation is about +pi/2: some detections come out as lower-left
        // near +pi/2, others as upper-right near -pi/2 (the same appearance).
        let d = vec![
            det(PartType::CornerLowerLeft, 1.50, 1.0, 0.0, 0.8),
            det(PartType::CornerUpperRight, -1.50, 1.0, 0.01, 0.8),
            det(PartType::CornerUpperRight, -1.55, 1.01, 0.0, 0.8),
        ];
        let g = group(&d, &params());
        assert_eq!(g.len(), 1);
        assert_eq!(g[0].support, 3);
        // Mean direction is ~ pi/2 + 0.03: reported as upper-right at ~ -pi/2 + 0.03... either way
        // within 0.05 rad of the seam.
        assert!(g[0].orientation_rad.abs() > 1.5, "{:?}", g[0]);
        // A lower-left at 0 and an upper-right at 0 are different appearances.
        let d = vec![
            det(PartType::CornerLowerLeft, 0.0, 1.0, 0.0, 0.8),
            det(PartType::CornerUpperRight, 0.0, 1.0, 0.0, 0.8),
            det(PartType::CornerLowerLeft, 0.0, 1.0, 0.0, 0.8),
        ];
        assert!(group(&d, &params()).is_empty());
    }

    #[test]
    fn straight_sides_pair_with_their_counterpart_across_the_seam() {
        let d = vec![
            det(PartType::StraightRight, -1.55, 1.0, 0.0, 0.8),
            det(PartType::StraightLeft, 1.55, 1.0, 0.0, 0.8),
            det(PartType::StraightLeft, 1.50, 1.0, 0.0, 0.8),
        ];
        let g = group(&d, &params());
        assert_eq!(g.len(), 1);
        assert!(g[0].orientation_rad.abs() > 1.5);
        // Left and right at the same orientation are different parts.
        let d = vec![
            det(PartType::StraightRight, 0.0, 1.0, 0.0, 0.8),
            det(PartType::StraightLeft, 0.0, 1.0, 0.0, 0.8),
            det(PartType::StraightLeft, 0.0, 1.0, 0.0, 0.8),
        ];
        assert!(group(&d, &params()).is_empty());
    }

    #[test]
    fn moving_a_detection_follows_the_registration_and_flips_type_at_the_seam() {
        // The sonar moved 0.1 m forward: a fixed point comes 0.1 m nearer (x - 0.1) in the new
        // image; and it yawed 0.2 rad to starboard: points turn by -0.2 rad.
        let to_new = Isometry2::new(Vector2::new(-0.1, 0.0), 0.0);
        let m = det(PartType::CornerLowerLeft, 0.3, 2.0, 0.1, 0.5).moved(&to_new);
        assert!((m.position_m[0] - 1.9).abs() < 1e-12 && (m.position_m[1] - 0.1).abs() < 1e-12);
        assert_eq!(m.part, PartType::CornerLowerLeft);
        let turn = Isometry2::new(Vector2::zeros(), -0.2);
        let m = det(PartType::CornerLowerLeft, -1.5, 2.0, 0.0, 0.5).moved(&turn);
        assert_eq!(m.part, PartType::CornerUpperRight);
        assert!((m.orientation_rad - (-1.7 + PI)).abs() < 1e-12);
        assert!((m.position_m[0] - 2.0 * 0.2f64.cos()).abs() < 1e-12);
    }

    #[test]
    fn accumulator_keeps_m_images_in_the_newest_coordinates() {
        let mut acc = Accumulator::new(3);
        let step = Isometry2::new(Vector2::new(-0.05, 0.0), 0.0);
        for i in 0..5 {
            // The same fixed corner, seen 5 cm nearer in each new image.
            acc.push(
                &step,
                vec![det(
                    PartType::StraightLeft,
                    0.0,
                    2.0 - 0.05 * i as f64,
                    0.0,
                    0.9,
                )],
            );
        }
        assert!(acc.is_full());
        let d = acc.detections();
        assert_eq!(d.len(), 3);
        for x in &d {
            assert!((x.position_m[0] - 1.8).abs() < 1e-9, "{x:?}");
        }
        acc.clear();
        assert!(acc.is_empty());
    }
}
