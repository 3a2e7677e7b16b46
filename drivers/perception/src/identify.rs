//! Link identification, orientation estimation and centre estimation (paper, section 2.1).
//!
//! Input: the valid link parts of one detector cycle ([`GroupedPart`]s), with positions already
//! on the seabed in the sonar's horizontal frame (metres, x forward, y starboard), where the link
//! dimensions hold.
//!
//! - *Link identification*: because of the interlacing, the parts of one side of a link are the
//!   easiest to see together, so the heuristic sweeps the parts for the combination
//!   [lower-left corner, straight side, upper-left corner] or [lower-right corner, straight side,
//!   upper-right corner], then for their sub-combinations (pairs, and single parts if allowed),
//!   accepting a combination when the distances between its parts match the known link
//!   dimensions and its parts' template orientations agree with the direction they line up in.
//! - *Orientation estimation*: orthogonal regression (total least squares) of the parts' anchor
//!   positions — they lie on the side line, parallel to the link's long axis.
//! - *Centre estimation*: from each part, the known offset of its anchor from the link centre is
//!   projected back along the estimated orientation (2-D projection); the centre is the mean.
//!
//! Orientation conventions as in [`crate::templates`]. A link's parts are given in either of
//! their two equivalent labellings (a lower-left corner at phi is an upper-right corner at
//! phi + pi), so links near the ±pi/2 seam are found too.

use crate::config::{IdentifyConfig, LinkDimensions};
use crate::grouping::GroupedPart;
use crate::templates::{is_odd_half_turn, wrap_axial, PartType, Side};
use std::f64::consts::PI;

/// One identified link.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifiedLink {
    /// Centre, m (same frame as the input parts).
    pub centre_m: [f64; 2],
    /// Orientation of the long axis, rad, [-pi/2, pi/2).
    pub orientation_rad: f64,
    /// The parts that make the link: index into the input, its role and side.
    pub parts: Vec<(usize, PartType, Side)>,
    /// Mean NCC score of the parts.
    pub score: f64,
    /// Sum of the parts' template detections.
    pub support: usize,
}

impl IdentifiedLink {
    /// Bus bit set ([`catena_bus::msg::LinkPart`]) of the parts.
    pub fn part_bits(&self) -> u32 {
        self.parts.iter().fold(0, |b, &(_, p, s)| b | p.bus_bit(s))
    }
}

/// Orthogonal regression (total least squares) line direction through `points`, as an axial
/// angle in [-pi/2, pi/2); `None` for fewer than two distinct points.
pub fn fit_orientation(points: &[[f64; 2]]) -> Option<f64> {
    if points.len() < 2 {
        return None;
    }
    let n = points.len() as f64;
    let mx = points.iter().map(|p| p[0]).sum::<f64>() / n;
    let my = points.iter().map(|p| p[1]).sum::<f64>() / n;
    let (mut sxx, mut syy, mut sxy) = (0.0, 0.0, 0.0);
    for p in points {
        let (dx, dy) = (p[0] - mx, p[1] - my);
        sxx += dx * dx;
        syy += dy * dy;
        sxy += dx * dy;
    }
    if sxx + syy < 1e-18 {
        return None;
    }
    // Principal axis of the scatter matrix.
    Some(wrap_axial(0.5 * (2.0 * sxy).atan2(sxx - syy)))
}

/// Centre estimate from parts `(type, side, anchor position)` and an orientation `phi` (the
/// full-turn direction of the link's +X axis): mean of `position - (X a + Y b)`.
pub fn centre_from_parts(
    parts: &[(PartType, Side, [f64; 2])],
    phi: f64,
    link: &LinkDimensions,
) -> Option<[f64; 2]> {
    if parts.is_empty() {
        return None;
    }
    let (s, c) = phi.sin_cos();
    let (mut x, mut y) = (0.0, 0.0);
    for &(part, side, p) in parts {
        let a = part.anchor_link_frame(link, side);
        x += p[0] - (a[0] * c - a[1] * s);
        y += p[1] - (a[0] * s + a[1] * c);
    }
    let n = parts.len() as f64;
    Some([x / n, y / n])
}

/// One labelling of a grouped part: its type and full-turn direction.
#[derive(Debug, Clone, Copy)]
struct View {
    index: usize,
    part: PartType,
    dir: f64,
}

fn views(parts: &[GroupedPart]) -> Vec<View> {
    let mut v = Vec::new();
    for (index, p) in parts.iter().enumerate() {
        v.push(View {
            index,
            part: p.part,
            dir: p.orientation_rad,
        });
        v.push(View {
            index,
            part: p.part.rotated_half_turn(),
            dir: p.orientation_rad + PI,
        });
    }
    v
}

fn full_turn_diff(a: f64, b: f64) -> f64 {
    let d = (a - b).rem_euclid(2.0 * PI);
    d.min(2.0 * PI - d)
}

/// A candidate combination before selection.
#[derive(Debug, Clone)]
struct Candidate {
    link: IdentifiedLink,
    /// Full-turn direction of the link's +X axis used for the centre.
    dir: f64,
}

/// Tries one combination of views (roles in `roles`, all on `side`).
fn evaluate(
    combo: &[(View, PartType)],
    side: Side,
    parts: &[GroupedPart],
    link: &LinkDimensions,
    cfg: &IdentifyConfig,
) -> Option<Candidate> {
    let tol = cfg.distance_tolerance * link.outer_width_m;
    // Expected distances between anchors.
    for i in 0..combo.len() {
        for j in i + 1..combo.len() {
            let (vi, ri) = combo[i];
            let (vj, rj) = combo[j];
            let ai = ri.anchor_link_frame(link, side);
            let aj = rj.anchor_link_frame(link, side);
            let expected = ((ai[0] - aj[0]).powi(2) + (ai[1] - aj[1]).powi(2)).sqrt();
            let pi = parts[vi.index].position_m;
            let pj = parts[vj.index].position_m;
            let got = ((pi[0] - pj[0]).powi(2) + (pi[1] - pj[1]).powi(2)).sqrt();
            if (got - expected).abs() > tol {
                return None;
            }
        }
    }
    // Direction of the link's +X axis: from the anchors' line (oriented from lower to upper
    // anchor) or, for a single part, its template orientation.
    let dir = if combo.len() >= 2 {
        let pts: Vec<[f64; 2]> = combo.iter().map(|(v, _)| parts[v.index].position_m).collect();
        let axial = fit_orientation(&pts)?;
        // Orient along increasing X of the roles.
        let (lo, hi) = combo
            .iter()
            .map(|&(v, r)| (r.anchor_link_frame(link, side)[0], v))
            .fold((None::<(f64, View)>, None::<(f64, View)>), |(lo, hi), (x, v)| {
                let lo = match lo {
                    Some((lx, lv)) if lx <= x => Some((lx, lv)),
                    _ => Some((x, v)),
                };
                let hi = match hi {
                    Some((hx, hv)) if hx >= x => Some((hx, hv)),
                    _ => Some((x, v)),
                };
                (lo, hi)
            });
        let (lo, hi) = (lo?.1, hi?.1);
        let (pl, ph) = (parts[lo.index].position_m, parts[hi.index].position_m);
        let (ux, uy) = (ph[0] - pl[0], ph[1] - pl[1]);
        let (s, c) = axial.sin_cos();
        if ux * c + uy * s >= 0.0 {
            axial
        } else {
            axial + PI
        }
    } else {
        combo[0].0.dir
    };
    // Every part's template orientation must agree with that direction. The straight side is
    // axial: either of its views fits.
    for &(v, r) in combo {
        let ok = if r == PartType::Straight {
            full_turn_diff(v.dir, dir).min(full_turn_diff(v.dir + PI, dir))
                <= cfg.angle_tolerance_rad
        } else {
            full_turn_diff(v.dir, dir) <= cfg.angle_tolerance_rad
        };
        if !ok {
            return None;
        }
    }
    let with_pos: Vec<(PartType, Side, [f64; 2])> = combo
        .iter()
        .map(|&(v, r)| (r, side, parts[v.index].position_m))
        .collect();
    let centre = centre_from_parts(&with_pos, dir, link)?;
    // Report in the canonical half turn: flip the labels if needed.
    let canonical = wrap_axial(dir);
    let flipped = is_odd_half_turn(dir, canonical);
    let (out_side, relabel): (Side, fn(PartType) -> PartType) = if flipped {
        (
            match side {
                Side::Left => Side::Right,
                Side::Right => Side::Left,
            },
            PartType::rotated_half_turn,
        )
    } else {
        (side, |p| p)
    };
    let score = combo.iter().map(|(v, _)| parts[v.index].score).sum::<f64>() / combo.len() as f64;
    let support = combo.iter().map(|(v, _)| parts[v.index].support).sum();
    Some(Candidate {
        link: IdentifiedLink {
            centre_m: centre,
            orientation_rad: canonical,
            parts: combo
                .iter()
                .map(|&(v, r)| (v.index, relabel(r), out_side))
                .collect(),
            score,
            support,
        },
        dir,
    })
}

/// Identifies links among `parts` (see the module documentation). Deterministic: candidates
/// are ranked by number of parts, then support, then score, then input order; each part is
/// used by at most one link, and a candidate whose centre falls within
/// `duplicate_fraction * outer_width` of an accepted link (the other side of the same link)
/// is merged into it.
pub fn identify(
    parts: &[GroupedPart],
    link: &LinkDimensions,
    cfg: &IdentifyConfig,
) -> Vec<IdentifiedLink> {
    let vs = views(parts);
    let mut cands: Vec<Candidate> = Vec::new();
    for side in [Side::Left, Side::Right] {
        let (lower, upper) = match side {
            Side::Left => (PartType::CornerLowerLeft, PartType::CornerUpperLeft),
            Side::Right => (PartType::CornerLowerRight, PartType::CornerUpperRight),
        };
        let of = |t: PartType| -> Vec<View> { vs.iter().copied().filter(|v| v.part == t).collect() };
        let (lows, straights, ups) = (of(lower), of(PartType::Straight), of(upper));
        let mut push = |combo: &[(View, PartType)]| {
            let mut idx: Vec<usize> = combo.iter().map(|(v, _)| v.index).collect();
            idx.sort_unstable();
            idx.dedup();
            if idx.len() == combo.len() {
                if let Some(c) = evaluate(combo, side, parts, link, cfg) {
                    cands.push(c);
                }
            }
        };
        for &l in &lows {
            for &u in &ups {
                for &s in &straights {
                    push(&[(l, lower), (s, PartType::Straight), (u, upper)]);
                }
                push(&[(l, lower), (u, upper)]);
            }
            for &s in &straights {
                push(&[(l, lower), (s, PartType::Straight)]);
            }
        }
        for &s in &straights {
            for &u in &ups {
                push(&[(s, PartType::Straight), (u, upper)]);
            }
        }
        if cfg.allow_single_part {
            for &l in &lows {
                push(&[(l, lower)]);
            }
            for &u in &ups {
                push(&[(u, upper)]);
            }
        }
    }
    // The two views of a straight side give the same candidate twice; corners' two views give
    // the same link with mirrored labels. Ranking + "each part once" keeps one of each.
    cands.sort_by(|a, b| {
        b.link
            .parts
            .len()
            .cmp(&a.link.parts.len())
            .then(b.link.support.cmp(&a.link.support))
            .then(b.link.score.total_cmp(&a.link.score))
            .then_with(|| {
                let ka: Vec<usize> = a.link.parts.iter().map(|p| p.0).collect();
                let kb: Vec<usize> = b.link.parts.iter().map(|p| p.0).collect();
                ka.cmp(&kb)
            })
            .then(a.dir.total_cmp(&b.dir))
    });
    let dup = cfg.duplicate_fraction * link.outer_width_m;
    let mut used = vec![false; parts.len()];
    let mut accepted: Vec<(IdentifiedLink, usize)> = Vec::new(); // (link, estimates merged)
    for c in cands {
        if c.link.parts.iter().any(|p| used[p.0]) {
            continue;
        }
        for p in &c.link.parts {
            used[p.0] = true;
        }
        let near = accepted.iter_mut().find(|(a, _)| {
            (a.centre_m[0] - c.link.centre_m[0]).powi(2) + (a.centre_m[1] - c.link.centre_m[1]).powi(2)
                < dup * dup
        });
        match near {
            Some((a, merged)) => {
                // The other side of the same link: average the estimates by their part counts.
                let wa = a.parts.len() as f64;
                let wc = c.link.parts.len() as f64;
                for k in 0..2 {
                    a.centre_m[k] = (wa * a.centre_m[k] + wc * c.link.centre_m[k]) / (wa + wc);
                }
                let da = 2.0 * a.orientation_rad;
                let dc = 2.0 * c.link.orientation_rad;
                let ang = (wa * da.sin() + wc * dc.sin()).atan2(wa * da.cos() + wc * dc.cos());
                a.orientation_rad = wrap_axial(0.5 * ang);
                a.score = (wa * a.score + wc * c.link.score) / (wa + wc);
                a.support += c.link.support;
                a.parts.extend(c.link.parts.iter().copied());
                *merged += 1;
            }
            None => accepted.push((c.link, 1)),
        }
    }
    accepted.into_iter().map(|(l, _)| l).collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link() -> LinkDimensions {
        LinkDimensions::studless(0.135)
    }

    /// The grouped part `part` on `side` of a link at `centre`, orientation `phi` (full turn),
    /// as the grouping would report it (orientation wrapped, type relabelled).
    fn part_of(part: PartType, side: Side, centre: [f64; 2], phi: f64, noise: [f64; 2]) -> GroupedPart {
        let a = part.anchor_link_frame(&link(), side);
        let (s, c) = phi.sin_cos();
        let pos = [
            centre[0] + a[0] * c - a[1] * s + noise[0],
            centre[1] + a[0] * s + a[1] * c + noise[1],
        ];
        let w = wrap_axial(phi);
        let flipped = is_odd_half_turn(phi, w);
        GroupedPart {
            part: if flipped { part.rotated_half_turn() } else { part },
            orientation_rad: w,
            position_m: pos,
            score: 0.7,
            support: 5,
        }
    }

    #[test]
    fn tls_fits_lines_in_every_direction() {
        for deg in [-89.0f64, -45.0, 0.0, 30.0, 89.9] {
            let a = deg.to_radians();
            let pts: Vec<[f64; 2]> = (0..5)
                .map(|i| {
                    let t = i as f64 * 0.1;
                    // Small perpendicular zig-zag that ordinary regression of y on x would tilt.
                    let e = if i % 2 == 0 { 0.003 } else { -0.003 };
                    [1.0 + t * a.cos() - e * a.sin(), 0.2 + t * a.sin() + e * a.cos()]
                })
                .collect();
            let got = fit_orientation(&pts).unwrap();
            let d = (got - wrap_axial(a)).abs();
            assert!(d.min(PI - d) < 0.02, "{deg}: {}", got.to_degrees());
        }
        assert!(fit_orientation(&[[1.0, 1.0]]).is_none());
        assert!(fit_orientation(&[[1.0, 1.0], [1.0, 1.0]]).is_none());
    }

    #[test]
    fn centre_projection_inverts_the_anchors() {
        let l = link();
        let centre = [2.0, -0.3];
        let phi = 0.4;
        let parts: Vec<(PartType, Side, [f64; 2])> = [
            (PartType::CornerLowerLeft, Side::Left),
            (PartType::Straight, Side::Right),
            (PartType::CornerUpperRight, Side::Right),
        ]
        .iter()
        .map(|&(p, s)| (p, s, part_of(p, s, centre, phi, [0.0; 2]).position_m))
        .collect();
        let c = centre_from_parts(&parts, phi, &l).unwrap();
        assert!((c[0] - 2.0).abs() < 1e-12 && (c[1] + 0.3).abs() < 1e-12);
    }

    #[test]
    fn full_left_side_gives_centre_and_orientation() {
        for phi in [-1.2, -0.3, 0.0, 0.5, 1.3, 1.5, 1.6, 2.5, -2.0] {
            let centre = [2.0, 0.1];
            let noise = [[0.004, -0.003], [-0.002, 0.004], [0.003, 0.002]];
            let parts = vec![
                part_of(PartType::CornerLowerLeft, Side::Left, centre, phi, noise[0]),
                part_of(PartType::Straight, Side::Left, centre, phi, noise[1]),
                part_of(PartType::CornerUpperLeft, Side::Left, centre, phi, noise[2]),
            ];
            let links = identify(&parts, &link(), &IdentifyConfig::default());
            assert_eq!(links.len(), 1, "phi {phi}: {links:?}");
            let l = &links[0];
            assert_eq!(l.parts.len(), 3);
            let e = ((l.centre_m[0] - centre[0]).powi(2) + (l.centre_m[1] - centre[1]).powi(2)).sqrt();
            assert!(e < 0.01, "phi {phi}: centre error {e}");
            let d = (l.orientation_rad - wrap_axial(phi)).abs();
            assert!(d.min(PI - d) < 0.05, "phi {phi}: {}", l.orientation_rad);
            assert_eq!(l.support, 15);
        }
    }

    #[test]
    fn pairs_and_both_sides_merge_into_one_link() {
        let centre = [1.8, -0.2];
        let phi = 0.2;
        let parts = vec![
            part_of(PartType::CornerLowerRight, Side::Right, centre, phi, [0.003, 0.0]),
            part_of(PartType::CornerUpperRight, Side::Right, centre, phi, [0.0, 0.002]),
            part_of(PartType::Straight, Side::Left, centre, phi, [0.0, -0.003]),
            part_of(PartType::CornerUpperLeft, Side::Left, centre, phi, [0.002, 0.0]),
        ];
        let links = identify(&parts, &link(), &IdentifyConfig::default());
        assert_eq!(links.len(), 1, "{links:?}");
        assert_eq!(links[0].parts.len(), 4);
        let bits = links[0].part_bits();
        use catena_bus::msg::LinkPart as P;
        assert_eq!(
            bits,
            P::CornerLowerRight as u32
                | P::CornerUpperRight as u32
                | P::StraightLeft as u32
                | P::CornerUpperLeft as u32
        );
        let e = ((links[0].centre_m[0] - centre[0]).powi(2) + (links[0].centre_m[1] - centre[1]).powi(2)).sqrt();
        assert!(e < 0.01, "{e}");
    }

    #[test]
    fn two_links_of_a_chain_are_both_found() {
        // Two flat links 2 x pitch apart along the chain (their parts never mix).
        let phi = 0.1f64;
        let pitch = 4.0 * 0.135;
        let c1 = [1.5, 0.0];
        let c2 = [1.5 + 2.0 * pitch * phi.cos(), 2.0 * pitch * phi.sin()];
        let mut parts = Vec::new();
        for c in [c1, c2] {
            parts.push(part_of(PartType::CornerLowerLeft, Side::Left, c, phi, [0.0; 2]));
            parts.push(part_of(PartType::Straight, Side::Left, c, phi, [0.0; 2]));
            parts.push(part_of(PartType::CornerUpperLeft, Side::Left, c, phi, [0.0; 2]));
        }
        let mut links = identify(&parts, &link(), &IdentifyConfig::default());
        links.sort_by(|a, b| a.centre_m[0].total_cmp(&b.centre_m[0]));
        assert_eq!(links.len(), 2);
        assert!((links[0].centre_m[0] - c1[0]).abs() < 1e-6);
        assert!((links[1].centre_m[0] - c2[0]).abs() < 1e-6);
    }

    #[test]
    fn inconsistent_parts_are_not_a_link() {
        let centre = [2.0, 0.0];
        // Right distance but the corner's template orientation is 90 deg off.
        let mut a = part_of(PartType::CornerLowerLeft, Side::Left, centre, 0.0, [0.0; 2]);
        let b = part_of(PartType::CornerUpperLeft, Side::Left, centre, 0.0, [0.0; 2]);
        a.orientation_rad = 1.4;
        assert!(identify(&[a, b], &link(), &IdentifyConfig::default()).is_empty());
        // Right orientations but twice the distance.
        let a = part_of(PartType::CornerLowerLeft, Side::Left, centre, 0.0, [-0.2, 0.0]);
        assert!(identify(&[a, b], &link(), &IdentifyConfig::default()).is_empty());
        // Upper corner below the lower one.
        let a = part_of(PartType::CornerLowerLeft, Side::Left, centre, 0.0, [0.0; 2]);
        let mut b2 = part_of(PartType::CornerUpperLeft, Side::Left, centre, 0.0, [0.0; 2]);
        b2.position_m[0] = a.position_m[0] - 2.0 * link().half_straight_m();
        assert!(identify(&[a, b2], &link(), &IdentifyConfig::default()).is_empty());
        // A single part is a link only when allowed.
        let cfg = IdentifyConfig {
            allow_single_part: true,
            ..Default::default()
        };
        assert!(identify(&[a], &link(), &IdentifyConfig::default()).is_empty());
        let one = identify(&[a], &link(), &cfg);
        assert_eq!(one.len(), 1);
        let e = ((one[0].centre_m[0] - centre[0]).powi(2) + one[0].centre_m[1].powi(2)).sqrt();
        assert!(e < 1e-9);
    }
}
