//! Link identification, orientation estimation and centre estimation (paper, section 2.1).
//!
//! Input: the valid link parts of one detector cycle ([`GroupedPart`]s), with positions already
//! on the seabed in the sonar's horizontal frame (metres, x forward, y starboard), where the link
//! dimensions hold.
//!
//! - *Link identification*: because of the interlacing, the parts of one side of a link are the
//!   easiest to see together: the paper sweeps for [lower-left corner, straight side, upper-left
//!   corner] or [lower-right corner, straight side, upper-right corner] and their
//!   sub-combinations (and here, for the links on edge, [lower end, middle, upper end]). Every
//!   pair of parts whose distance matches the known link dimensions and whose template
//!   orientations agree with the direction they line up in makes a link hypothesis (the
//!   same-side pairs are the paper's sub-combinations; pairs across the link are allowed too);
//!   the hypothesis is then verified by every part that lies where the dimensions put a part of
//!   its type, and kept with at least `min_parts` parts, all on one side of the link unless
//!   there are `min_parts_any_side` of them. Hypotheses are ranked by their parts.
//! - *Orientation estimation*: orthogonal regression (total least squares) of the parts' anchor
//!   positions when they lie on one line (one side: parallel to the link's long axis; the axis
//!   of a link on edge); parts from both sides are fitted together by a rigid (Procrustes)
//!   fit of the known anchor layout.
//! - *Centre estimation*: from each part, the known offset of its anchor from the link centre is
//!   projected back along the estimated orientation (2-D projection); the centre is the mean.
//!
//! Orientation conventions as in [`crate::templates`]. A link's parts are given in either of
//! their two equivalent labellings (a lower-left corner at phi is an upper-right corner at
//! phi + pi), so links near the ±pi/2 seam are found too.

use crate::config::{IdentifyConfig, LinkDimensions};
use crate::grouping::GroupedPart;
use crate::templates::{is_odd_half_turn, wrap_axial, PartType};
use std::f64::consts::PI;

/// One identified link.
#[derive(Debug, Clone, PartialEq)]
pub struct IdentifiedLink {
    /// Centre, m (same frame as the input parts).
    pub centre_m: [f64; 2],
    /// Orientation of the long axis, rad, [-pi/2, pi/2).
    pub orientation_rad: f64,
    /// The parts that make the link: index into the input and its role.
    pub parts: Vec<(usize, PartType)>,
    /// Mean NCC score of the parts.
    pub score: f64,
    /// Sum of the parts' template detections.
    pub support: usize,
    /// Accepted through its chain neighbour (too few parts alone, see
    /// `IdentifyConfig::chain_context`).
    pub chain_supported: bool,
}

impl IdentifiedLink {
    /// Bus bit set ([`catena_bus::msg::LinkPart`]) of the parts.
    pub fn part_bits(&self) -> u32 {
        self.parts.iter().fold(0, |b, &(_, p)| b | p.bus_bit())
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

/// Centre estimate from parts `(type, anchor position)` and an orientation `phi` (the
/// full-turn direction of the link's +X axis): mean of `position - (X a + Y b)`.
pub fn centre_from_parts(
    parts: &[(PartType, [f64; 2])],
    phi: f64,
    link: &LinkDimensions,
) -> Option<[f64; 2]> {
    if parts.is_empty() {
        return None;
    }
    let (s, c) = phi.sin_cos();
    let (mut x, mut y) = (0.0, 0.0);
    for &(part, p) in parts {
        let a = part.anchor_link_frame(link);
        x += p[0] - (a[0] * c - a[1] * s);
        y += p[1] - (a[0] * s + a[1] * c);
    }
    let n = parts.len() as f64;
    Some([x / n, y / n])
}

/// Rotation (rad) that best maps the centred `model` points onto the centred `observed` ones
/// (2-D orthogonal Procrustes, least squares); `None` when degenerate.
pub fn fit_rotation(model: &[[f64; 2]], observed: &[[f64; 2]]) -> Option<f64> {
    if model.len() != observed.len() || model.len() < 2 {
        return None;
    }
    let n = model.len() as f64;
    let mean = |v: &[[f64; 2]]| {
        let (x, y) = v.iter().fold((0.0, 0.0), |a, p| (a.0 + p[0], a.1 + p[1]));
        [x / n, y / n]
    };
    let (mm, mo) = (mean(model), mean(observed));
    let (mut dot, mut cross) = (0.0, 0.0);
    for (a, p) in model.iter().zip(observed) {
        let (ax, ay) = (a[0] - mm[0], a[1] - mm[1]);
        let (px, py) = (p[0] - mo[0], p[1] - mo[1]);
        dot += ax * px + ay * py;
        cross += ax * py - ay * px;
    }
    (dot.abs() + cross.abs() > 1e-12).then(|| cross.atan2(dot))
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

fn rot(phi: f64, a: [f64; 2]) -> [f64; 2] {
    let (s, c) = phi.sin_cos();
    [a[0] * c - a[1] * s, a[0] * s + a[1] * c]
}

/// A link hypothesis: the full-turn direction of its +X axis and its centre.
#[derive(Debug, Clone, Copy)]
struct Hypothesis {
    dir: f64,
    centre: [f64; 2],
}

/// The hypothesis two views make when they are parts of one link (distance matching the link
/// dimensions, orientations agreeing with the direction they line up in).
fn pair_hypothesis(
    a: &View,
    b: &View,
    parts: &[GroupedPart],
    link: &LinkDimensions,
    cfg: &IdentifyConfig,
) -> Option<Hypothesis> {
    if a.index == b.index || a.part.pose() != b.part.pose() || a.part == b.part {
        return None;
    }
    let (ma, mb) = (
        a.part.anchor_link_frame(link),
        b.part.anchor_link_frame(link),
    );
    let (pa, pb) = (parts[a.index].position_m, parts[b.index].position_m);
    let model = [mb[0] - ma[0], mb[1] - ma[1]];
    let seen = [pb[0] - pa[0], pb[1] - pa[1]];
    let (lm, ls) = (model[0].hypot(model[1]), seen[0].hypot(seen[1]));
    if lm < 1e-9 || (lm - ls).abs() > cfg.distance_tolerance * link.outer_width_m {
        return None;
    }
    let dir = seen[1].atan2(seen[0]) - model[1].atan2(model[0]);
    if full_turn_diff(a.dir, dir) > cfg.angle_tolerance_rad
        || full_turn_diff(b.dir, dir) > cfg.angle_tolerance_rad
    {
        return None;
    }
    let (ra, rb) = (rot(dir, ma), rot(dir, mb));
    Some(Hypothesis {
        dir,
        centre: [
            0.5 * (pa[0] - ra[0] + pb[0] - rb[0]),
            0.5 * (pa[1] - ra[1] + pb[1] - rb[1]),
        ],
    })
}

/// The views (one per part index) that lie where `h` puts a part of their type, with a
/// template orientation agreeing with it.
fn consistent(
    h: &Hypothesis,
    vs: &[View],
    parts: &[GroupedPart],
    link: &LinkDimensions,
    cfg: &IdentifyConfig,
    pose: crate::templates::LinkPose,
) -> Vec<View> {
    let tol = cfg.distance_tolerance * link.outer_width_m;
    let mut out: Vec<(f64, View)> = Vec::new();
    for v in vs.iter().filter(|v| v.part.pose() == pose) {
        if full_turn_diff(v.dir, h.dir) > cfg.angle_tolerance_rad {
            continue;
        }
        let a = rot(h.dir, v.part.anchor_link_frame(link));
        let p = parts[v.index].position_m;
        let e = (p[0] - h.centre[0] - a[0]).hypot(p[1] - h.centre[1] - a[1]);
        if e <= tol {
            match out.iter_mut().find(|(_, w)| w.index == v.index) {
                Some(slot) if e < slot.0 => *slot = (e, *v),
                Some(_) => {}
                None => out.push((e, *v)),
            }
        }
    }
    let mut v: Vec<View> = out.into_iter().map(|(_, v)| v).collect();
    v.sort_by_key(|v| v.index);
    v
}

/// Orientation and centre from a set of views: the paper's orthogonal regression when the
/// parts lie on one line (one side of a flat link, or the axis of a link on edge), a rigid
/// (Procrustes) fit when they come from both sides; then the centre projected back from every
/// part. The direction stays in the half turn of `prior`.
fn refine(
    set: &[View],
    parts: &[GroupedPart],
    link: &LinkDimensions,
    prior: f64,
) -> Option<Hypothesis> {
    if set.is_empty() {
        return None;
    }
    let model: Vec<[f64; 2]> = set.iter().map(|v| v.part.anchor_link_frame(link)).collect();
    let seen: Vec<[f64; 2]> = set.iter().map(|v| parts[v.index].position_m).collect();
    let one_line = model.iter().all(|m| (m[1] - model[0][1]).abs() < 1e-9);
    let dir = if set.len() < 2 {
        prior
    } else if one_line {
        let axial = fit_orientation(&seen)?;
        if full_turn_diff(axial, prior) <= 0.5 * PI {
            axial
        } else {
            axial + PI
        }
    } else {
        fit_rotation(&model, &seen)?
    };
    let with_pos: Vec<(PartType, [f64; 2])> =
        set.iter().zip(&seen).map(|(v, p)| (v.part, *p)).collect();
    Some(Hypothesis {
        dir,
        centre: centre_from_parts(&with_pos, dir, link)?,
    })
}

/// Fewest parts of a link of `pose` on its own.
fn min_parts(pose: crate::templates::LinkPose, cfg: &IdentifyConfig) -> usize {
    use crate::templates::LinkPose;
    match pose {
        LinkPose::Flat => cfg.min_parts.clamp(1, 6),
        LinkPose::OnEdge => cfg.min_parts_on_edge.clamp(1, 3),
    }
}

/// Too few parts in `set` (all of `pose`) for a link on its own: fewer than `min_parts`, or,
/// below `min_parts_any_side`, a flat link's parts from both sides (the paper's heuristic is
/// one side's combination: cross-side sets that small are too often parts of neighbouring
/// links).
fn is_weak(set: &[View], pose: crate::templates::LinkPose, cfg: &IdentifyConfig) -> bool {
    use crate::templates::LinkPose;
    set.len() < min_parts(pose, cfg)
        || (pose == LinkPose::Flat
            && set.len() < cfg.min_parts_any_side
            && set.iter().any(|v| v.part.side() != set[0].part.side()))
}

/// A hypothesis' chain neighbour (see [`neighbour_on`]).
#[derive(Debug, Clone, Copy)]
struct Neighbour {
    /// Its parts found where the dimensions put them.
    parts: usize,
    /// The side it is on: +1 towards +X of the hypothesis, -1 towards -X.
    sign: f64,
    /// Those parts would make a link on their own.
    alone: bool,
}

/// The chain neighbour of hypothesis `h` (a link of `pose`) on side `sign` (+1: towards +X of
/// `h`, -1: towards -X): the link of the other pose one pitch (inner length) away along the
/// axis, with the same orientation, as the parts found where the dimensions put them; `None`
/// when no part is there.
fn neighbour_on(
    h: &Hypothesis,
    pose: crate::templates::LinkPose,
    sign: f64,
    vs: &[View],
    parts: &[GroupedPart],
    link: &LinkDimensions,
    cfg: &IdentifyConfig,
) -> Option<Neighbour> {
    use crate::templates::LinkPose;
    let other = match pose {
        LinkPose::Flat => LinkPose::OnEdge,
        LinkPose::OnEdge => LinkPose::Flat,
    };
    let pitch = link.outer_length_m - 2.0 * link.bar_diameter_m;
    let loose = IdentifyConfig {
        distance_tolerance: cfg.chain_pitch_tolerance.max(cfg.distance_tolerance),
        ..*cfg
    };
    let (s, c) = h.dir.sin_cos();
    let guess = Hypothesis {
        dir: h.dir,
        centre: [
            h.centre[0] + sign * pitch * c,
            h.centre[1] + sign * pitch * s,
        ],
    };
    let set = consistent(&guess, vs, parts, link, &loose, other);
    let refined = refine(&set, parts, link, h.dir)?;
    // The neighbour's own parts must agree with each other at the normal tolerance, and its
    // centre must still be about a pitch away.
    let refined = Hypothesis {
        dir: if set.len() < 2 { h.dir } else { refined.dir },
        centre: refined.centre,
    };
    let set = consistent(&refined, vs, parts, link, cfg, other);
    let gap = (refined.centre[0] - h.centre[0]).hypot(refined.centre[1] - h.centre[1]);
    if set.is_empty()
        || (gap - pitch).abs() > loose.distance_tolerance * link.outer_width_m
        || full_turn_diff(refined.dir, h.dir) > cfg.chain_angle_tolerance_rad
    {
        return None;
    }
    Some(Neighbour {
        parts: set.len(),
        sign,
        alone: !is_weak(&set, other, cfg),
    })
}

/// The two chain neighbours of `h`, see [`neighbour_on`]: the better one (more parts; +X on
/// a tie) and the one on the other side; `None` first when neither side shows a part.
fn chain_neighbours(
    h: &Hypothesis,
    pose: crate::templates::LinkPose,
    vs: &[View],
    parts: &[GroupedPart],
    link: &LinkDimensions,
    cfg: &IdentifyConfig,
) -> (Option<Neighbour>, Option<Neighbour>) {
    let plus = neighbour_on(h, pose, 1.0, vs, parts, link, cfg);
    let minus = neighbour_on(h, pose, -1.0, vs, parts, link, cfg);
    match (plus, minus) {
        (Some(p), Some(m)) if m.parts > p.parts => (Some(m), Some(p)),
        (None, m) => (m, None),
        (p, m) => (p, m),
    }
}

/// Identifies links among `parts` (see the module documentation). Deterministic: candidates
/// are ranked by number of parts, then support, then score, then input order; each part is
/// used by at most one link, and a candidate whose centre falls within
/// `duplicate_fraction * outer_width` of an accepted link is dropped.
pub fn identify(
    parts: &[GroupedPart],
    link: &LinkDimensions,
    cfg: &IdentifyConfig,
) -> Vec<IdentifiedLink> {
    use crate::templates::LinkPose;
    let vs = views(parts);
    let mut cands: Vec<(IdentifiedLink, f64)> = Vec::new();
    // Sets with too few parts for a link alone: (views, refined hypothesis).
    let mut weak_sets: Vec<(Vec<View>, Hypothesis)> = Vec::new();
    let mut seen_sets: std::collections::BTreeSet<Vec<(usize, PartType)>> = Default::default();
    let mut add = |set: Vec<View>,
                   h: Hypothesis,
                   chain_supported: bool,
                   cands: &mut Vec<(IdentifiedLink, f64)>| {
        let canonical = wrap_axial(h.dir);
        let flipped = is_odd_half_turn(h.dir, canonical);
        let labelled: Vec<(usize, PartType)> = set
            .iter()
            .map(|v| {
                (
                    v.index,
                    if flipped {
                        v.part.rotated_half_turn()
                    } else {
                        v.part
                    },
                )
            })
            .collect();
        if !seen_sets.insert(labelled.clone()) {
            return;
        }
        let score = set.iter().map(|v| parts[v.index].score).sum::<f64>() / set.len() as f64;
        let support = set.iter().map(|v| parts[v.index].support).sum();
        cands.push((
            IdentifiedLink {
                centre_m: h.centre,
                orientation_rad: canonical,
                parts: labelled,
                score,
                support,
                chain_supported,
            },
            h.dir,
        ));
    };
    // Hypotheses from pairs of parts (among them the paper's same-side sub-combinations),
    // each verified by every part the known dimensions put in place.
    for i in 0..vs.len() {
        for j in i + 1..vs.len() {
            let Some(h0) = pair_hypothesis(&vs[i], &vs[j], parts, link, cfg) else {
                continue;
            };
            let pose = vs[i].part.pose();
            let set = consistent(&h0, &vs, parts, link, cfg, pose);
            let Some(h1) = refine(&set, parts, link, h0.dir) else {
                continue;
            };
            let set = consistent(&h1, &vs, parts, link, cfg, pose);
            if set.len() < 2 {
                continue;
            }
            let weak = is_weak(&set, pose, cfg);
            if let Some(h2) = refine(&set, parts, link, h1.dir) {
                if weak {
                    weak_sets.push((set, h2));
                } else {
                    add(set, h2, false, &mut cands);
                }
            }
        }
    }
    // Chain context: the weak sets with a chain neighbour.
    if cfg.chain_context {
        for (set, h) in std::mem::take(&mut weak_sets) {
            if set.len() < cfg.chain_min_parts {
                continue;
            }
            let pose = set[0].part.pose();
            let (
                Some(Neighbour {
                    parts: n,
                    sign,
                    alone,
                }),
                beyond,
            ) = chain_neighbours(&h, pose, &vs, parts, link, cfg)
            else {
                continue;
            };
            if n < cfg.chain_min_neighbour_parts {
                continue;
            }
            // A link on edge interlaces its end with the neighbour's end on that side, where a
            // flat link's end arc looks like the end of a link on edge: that end is no evidence
            // of its own, so the set must be the middle (the top bar, its strongest echo) and
            // the end away from the neighbour. (Two ends alone: rocks and the rope.) With
            // `chain_near_end`, the middle and the near end do when the neighbour is a link
            // alone and the chain goes on beyond the far end (a part of the other neighbour):
            // one pitch past the end link of a chain, a stray middle echo is no link.
            if pose == LinkPose::OnEdge {
                let middle = set.iter().any(|v| v.part == PartType::EdgeMiddle);
                let far_end = set
                    .iter()
                    .any(|v| sign * v.part.anchor_link_frame(link)[0] < -1e-9);
                let between = cfg.chain_near_end && alone && beyond.is_some();
                if !(middle && (far_end || between)) {
                    continue;
                }
            }
            add(set, h, true, &mut cands);
        }
    }
    // Single parts, when allowed.
    for v in &vs {
        let on_edge = v.part.pose() == LinkPose::OnEdge;
        if min_parts(v.part.pose(), cfg) <= 1
            && (cfg.allow_single_part || (on_edge && cfg.allow_single_on_edge))
        {
            let a = rot(v.dir, v.part.anchor_link_frame(link));
            let p = parts[v.index].position_m;
            let h = Hypothesis {
                dir: v.dir,
                centre: [p[0] - a[0], p[1] - a[1]],
            };
            add(vec![*v], h, false, &mut cands);
        }
    }
    cands.sort_by(|(a, da), (b, db)| {
        b.parts
            .len()
            .cmp(&a.parts.len())
            .then(b.support.cmp(&a.support))
            .then(b.score.total_cmp(&a.score))
            .then_with(|| a.parts.cmp(&b.parts))
            .then(da.total_cmp(db))
    });
    let dup = cfg.duplicate_fraction * link.outer_width_m;
    let mut used = vec![false; parts.len()];
    let mut accepted: Vec<IdentifiedLink> = Vec::new();
    for (c, _) in cands {
        if c.parts.iter().any(|p| used[p.0]) {
            continue;
        }
        let near = accepted
            .iter()
            .any(|a| (a.centre_m[0] - c.centre_m[0]).hypot(a.centre_m[1] - c.centre_m[1]) < dup);
        if near {
            continue;
        }
        for p in &c.parts {
            used[p.0] = true;
        }
        accepted.push(c);
    }
    accepted
}

#[cfg(test)]
mod tests {
    use super::*;

    fn link() -> LinkDimensions {
        LinkDimensions::studless(0.135)
    }

    /// The grouped part `part` of a link at `centre`, orientation `phi` (full turn), as the
    /// grouping would report it (orientation wrapped, type relabelled).
    fn part_of(part: PartType, centre: [f64; 2], phi: f64, noise: [f64; 2]) -> GroupedPart {
        let a = part.anchor_link_frame(&link());
        let (s, c) = phi.sin_cos();
        let pos = [
            centre[0] + a[0] * c - a[1] * s + noise[0],
            centre[1] + a[0] * s + a[1] * c + noise[1],
        ];
        let w = wrap_axial(phi);
        let flipped = is_odd_half_turn(phi, w);
        GroupedPart {
            part: if flipped {
                part.rotated_half_turn()
            } else {
                part
            },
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
                    [
                        1.0 + t * a.cos() - e * a.sin(),
                        0.2 + t * a.sin() + e * a.cos(),
                    ]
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
        let parts: Vec<(PartType, [f64; 2])> = [
            PartType::CornerLowerLeft,
            PartType::StraightRight,
            PartType::CornerUpperRight,
        ]
        .iter()
        .map(|&p| (p, part_of(p, centre, phi, [0.0; 2]).position_m))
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
                part_of(PartType::CornerLowerLeft, centre, phi, noise[0]),
                part_of(PartType::StraightLeft, centre, phi, noise[1]),
                part_of(PartType::CornerUpperLeft, centre, phi, noise[2]),
            ];
            let links = identify(&parts, &link(), &IdentifyConfig::default());
            assert_eq!(links.len(), 1, "phi {phi}: {links:?}");
            let l = &links[0];
            assert_eq!(l.parts.len(), 3);
            let e =
                ((l.centre_m[0] - centre[0]).powi(2) + (l.centre_m[1] - centre[1]).powi(2)).sqrt();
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
            part_of(PartType::CornerLowerRight, centre, phi, [0.003, 0.0]),
            part_of(PartType::CornerUpperRight, centre, phi, [0.0, 0.002]),
            part_of(PartType::StraightLeft, centre, phi, [0.0, -0.003]),
            part_of(PartType::CornerUpperLeft, centre, phi, [0.002, 0.0]),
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
        let e = ((links[0].centre_m[0] - centre[0]).powi(2)
            + (links[0].centre_m[1] - centre[1]).powi(2))
        .sqrt();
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
            parts.push(part_of(PartType::CornerLowerLeft, c, phi, [0.0; 2]));
            parts.push(part_of(PartType::StraightLeft, c, phi, [0.0; 2]));
            parts.push(part_of(PartType::CornerUpperLeft, c, phi, [0.0; 2]));
        }
        let mut links = identify(&parts, &link(), &IdentifyConfig::default());
        links.sort_by(|a, b| a.centre_m[0].total_cmp(&b.centre_m[0]));
        assert_eq!(links.len(), 2);
        assert!((links[0].centre_m[0] - c1[0]).abs() < 1e-6);
        assert!((links[1].centre_m[0] - c2[0]).abs() < 1e-6);
    }

    #[test]
    fn parts_from_both_sides_and_the_ends_make_one_link() {
        // Lower corners, a straight side and an upper corner: no same-side triple, one link of
        // 4 parts; without the upper corner the 3 parts across the link are not enough.
        let centre = [2.2, 0.3];
        for phi in [0.05f64, -1.4, 2.9] {
            let mut parts = vec![
                part_of(PartType::CornerLowerLeft, centre, phi, [0.004, 0.0]),
                part_of(PartType::CornerLowerRight, centre, phi, [0.0, -0.003]),
                part_of(PartType::StraightRight, centre, phi, [-0.002, 0.002]),
            ];
            assert!(identify(&parts, &link(), &IdentifyConfig::default()).is_empty());
            parts.push(part_of(
                PartType::CornerUpperLeft,
                centre,
                phi,
                [0.0, 0.002],
            ));
            let links = identify(&parts, &link(), &IdentifyConfig::default());
            assert_eq!(links.len(), 1, "{phi}: {links:?}");
            assert_eq!(links[0].parts.len(), 4);
            let e = (links[0].centre_m[0] - centre[0]).hypot(links[0].centre_m[1] - centre[1]);
            assert!(e < 0.01, "{phi}: {e}");
            let d = (links[0].orientation_rad - wrap_axial(phi)).abs();
            assert!(d.min(PI - d) < 0.05);
        }
    }

    #[test]
    fn a_link_on_edge_from_its_ends_and_middle() {
        let centre = [1.7, -0.1];
        let phi = 0.1;
        let parts = vec![
            part_of(PartType::EdgeLowerEnd, centre, phi, [0.003, 0.0]),
            part_of(PartType::EdgeMiddle, centre, phi, [0.0, 0.003]),
            part_of(PartType::EdgeUpperEnd, centre, phi, [-0.003, 0.0]),
            // A flat-link part nearby never joins a link on edge.
            part_of(PartType::CornerLowerLeft, centre, phi, [0.0, 0.0]),
        ];
        let links = identify(&parts, &link(), &IdentifyConfig::default());
        assert_eq!(links.len(), 1, "{links:?}");
        assert_eq!(links[0].parts.len(), 3);
        assert!(links[0]
            .parts
            .iter()
            .all(|p| p.1.pose() == crate::templates::LinkPose::OnEdge));
        let e = (links[0].centre_m[0] - centre[0]).hypot(links[0].centre_m[1] - centre[1]);
        assert!(e < 0.01, "{e}");
    }

    #[test]
    fn procrustes_recovers_a_rotation() {
        let model = [[0.0, 0.0], [1.0, 0.0], [0.0, 0.5], [0.3, -0.2]];
        for a in [-2.5f64, -0.3, 0.0, 1.0, 3.0] {
            let seen: Vec<[f64; 2]> = model
                .iter()
                .map(|m| {
                    let r = rot(a, *m);
                    [r[0] + 4.0, r[1] - 1.0]
                })
                .collect();
            let got = fit_rotation(&model, &seen).unwrap();
            assert!(full_turn_diff(got, a) < 1e-9, "{a} {got}");
        }
        assert!(fit_rotation(&[[0.0, 0.0]], &[[1.0, 1.0]]).is_none());
    }

    #[test]
    fn inconsistent_parts_are_not_a_link() {
        let centre = [2.0, 0.0];
        // Right distance but the corner's template orientation is 90 deg off.
        let mut a = part_of(PartType::CornerLowerLeft, centre, 0.0, [0.0; 2]);
        let b = part_of(PartType::CornerUpperLeft, centre, 0.0, [0.0; 2]);
        a.orientation_rad = 1.4;
        assert!(identify(&[a, b], &link(), &IdentifyConfig::default()).is_empty());
        // Right orientations but twice the distance.
        let a = part_of(PartType::CornerLowerLeft, centre, 0.0, [-0.2, 0.0]);
        assert!(identify(&[a, b], &link(), &IdentifyConfig::default()).is_empty());
        // Upper corner below the lower one.
        let a = part_of(PartType::CornerLowerLeft, centre, 0.0, [0.0; 2]);
        let mut b2 = part_of(PartType::CornerUpperLeft, centre, 0.0, [0.0; 2]);
        b2.position_m[0] = a.position_m[0] - 2.0 * link().half_straight_m();
        assert!(identify(&[a, b2], &link(), &IdentifyConfig::default()).is_empty());
        // A single part is a link only when allowed.
        let cfg = IdentifyConfig {
            allow_single_part: true,
            min_parts: 1,
            ..Default::default()
        };
        assert!(identify(&[a], &link(), &IdentifyConfig::default()).is_empty());
        let one = identify(&[a], &link(), &cfg);
        assert_eq!(one.len(), 1);
        let e = ((one[0].centre_m[0] - centre[0]).powi(2) + one[0].centre_m[1].powi(2)).sqrt();
        assert!(e < 1e-9);
    }

    #[test]
    fn chain_context_accepts_two_part_links_next_to_each_other() {
        // A chain seen across: of the flat link only the two corners of the end that holds
        // the link on edge, of the link on edge its middle and its far end.
        let l = link();
        let pitch = l.outer_length_m - 2.0 * l.bar_diameter_m;
        let phi: f64 = 1.3;
        let flat = [2.5, -0.4];
        let edge = [flat[0] + pitch * phi.cos(), flat[1] + pitch * phi.sin()];
        let noise = [0.004, -0.003];
        let mut parts = vec![
            part_of(PartType::CornerUpperLeft, flat, phi, noise),
            part_of(PartType::CornerUpperRight, flat, phi, [0.0; 2]),
            part_of(PartType::EdgeMiddle, edge, phi, [-0.003, 0.0]),
            part_of(PartType::EdgeUpperEnd, edge, phi, noise),
        ];
        let on = identify(&parts, &l, &IdentifyConfig::default());
        assert_eq!(on.len(), 2, "{on:?}");
        for (got, want) in [(&on[0], flat), (&on[1], edge)] {
            let e = (got.centre_m[0] - want[0]).hypot(got.centre_m[1] - want[1]);
            assert!(got.chain_supported && e < 0.02, "{got:?} vs {want:?}");
            let d = wrap_axial(got.orientation_rad - wrap_axial(phi)).abs();
            assert!(d < 0.05, "orientation {}", got.orientation_rad);
        }
        let off = IdentifyConfig {
            chain_context: false,
            ..Default::default()
        };
        assert!(identify(&parts, &l, &off).is_empty());
        // The link on edge showing only the end inside its neighbour (and its middle) is no
        // link of its own: a flat link's end arc looks like that end.
        parts[3] = part_of(PartType::EdgeLowerEnd, edge, phi, noise);
        let one = identify(&parts, &l, &IdentifyConfig::default());
        assert!(one
            .iter()
            .all(|k| { (k.centre_m[0] - edge[0]).hypot(k.centre_m[1] - edge[1]) > 0.2 }));
        // A neighbour a link length away instead of a pitch is no chain.
        let far = [
            flat[0] + 1.5 * pitch * phi.cos(),
            flat[1] + 1.5 * pitch * phi.sin(),
        ];
        let parts = vec![
            part_of(PartType::CornerUpperLeft, flat, phi, noise),
            part_of(PartType::CornerUpperRight, flat, phi, [0.0; 2]),
            part_of(PartType::EdgeMiddle, far, phi, [0.0; 2]),
            part_of(PartType::EdgeUpperEnd, far, phi, noise),
        ];
        assert!(identify(&parts, &l, &IdentifyConfig::default()).is_empty());
    }

    #[test]
    fn a_link_on_edge_between_links_needs_only_its_middle_and_near_end() {
        // Seen obliquely: a flat link with one whole side, of the link on edge beyond it only
        // the middle and the end inside that flat link's end arc, and one corner of the next
        // flat link (the chain goes on).
        let l = link();
        let pitch = l.outer_length_m - 2.0 * l.bar_diameter_m;
        let phi: f64 = 0.7;
        let flat = [2.3, -0.2];
        let edge = [flat[0] + pitch * phi.cos(), flat[1] + pitch * phi.sin()];
        let next = [edge[0] + pitch * phi.cos(), edge[1] + pitch * phi.sin()];
        let mut parts = vec![
            part_of(PartType::CornerLowerLeft, flat, phi, [0.003, 0.0]),
            part_of(PartType::StraightLeft, flat, phi, [0.0, -0.002]),
            part_of(PartType::CornerUpperLeft, flat, phi, [-0.002, 0.003]),
            part_of(PartType::EdgeMiddle, edge, phi, [0.0, 0.003]),
            part_of(PartType::EdgeLowerEnd, edge, phi, [-0.003, 0.0]),
            part_of(PartType::CornerLowerRight, next, phi, [0.002, 0.0]),
        ];
        let near = |links: &[IdentifiedLink], c: [f64; 2]| {
            links
                .iter()
                .find(|k| (k.centre_m[0] - c[0]).hypot(k.centre_m[1] - c[1]) < 0.02)
                .cloned()
        };
        let cfg = IdentifyConfig {
            chain_near_end: true,
            ..Default::default()
        };
        let on = identify(&parts, &l, &cfg);
        assert_eq!(on.len(), 2, "{on:?}");
        assert!(
            near(&on, flat).is_some_and(|k| !k.chain_supported),
            "{on:?}"
        );
        assert!(near(&on, edge).is_some_and(|k| k.chain_supported), "{on:?}");
        // Off (the default), the link on edge needs its far end.
        let without = identify(&parts, &l, &IdentifyConfig::default());
        assert!(near(&without, flat).is_some() && near(&without, edge).is_none());
        // Past the end of the chain (nothing beyond the far end), the near end is not enough.
        let end = identify(&parts[..5], &l, &cfg);
        assert!(
            near(&end, flat).is_some() && near(&end, edge).is_none(),
            "{end:?}"
        );
        // Nor beside a neighbour that is no link alone (two parts).
        parts.remove(1);
        let weak = identify(&parts, &l, &cfg);
        assert!(near(&weak, edge).is_none(), "{weak:?}");
    }
}
