//! The run report's figures, computed from outside the loop: what the vehicle believed
//! (detections and waypoints in its navigation frame) against the simulator's ground truth.
//!
//! All distances are horizontal (north-east plane), in metres: link detections and waypoints lie
//! on the seabed, and what matters for following is where over the chain the vehicle goes.

use serde::Serialize;

/// One true chain link, as the report needs it.
#[derive(Debug, Clone)]
pub struct TrueLink {
    pub id: usize,
    /// Centre, NED m.
    pub center_ned_m: [f64; 3],
    /// Outer length of the link, m ("half a link" is half of this).
    pub length_m: f64,
}

/// One sample of the true vehicle track.
#[derive(Debug, Clone, Copy)]
pub struct TrackSample {
    pub time_s: f64,
    pub position_ned_m: [f64; 3],
    /// The mission was in its chain-following phase at this time.
    pub following: bool,
    /// ... and, of that phase, turning around (stopped, backing off, sweeping).
    pub turning: bool,
}

/// One link detection as the vehicle placed it, with the navigation error of that moment.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Detection {
    /// Where the detector put the link: NED m, through the navigation estimate at ping time.
    pub position_ned_m: [f64; 3],
    /// Navigation estimate minus true vehicle position at that ping, NED m (`None` when the
    /// truth of that frame was not seen).
    pub nav_error_ned_m: Option<[f64; 3]>,
}

impl Detection {
    /// The detection with the navigation error taken out: the detector's and the planner's own
    /// error, as if the vehicle had known where it was.
    fn nav_corrected(&self) -> Option<[f64; 3]> {
        self.nav_error_ned_m.map(|e| {
            [
                self.position_ned_m[0] - e[0],
                self.position_ned_m[1] - e[1],
                self.position_ned_m[2] - e[2],
            ]
        })
    }
}

/// The moment the planner marked a waypoint reached, as the evaluation saw it.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Visit {
    /// Bus time of the `planner/waypoints` message that first flagged it visited, s.
    pub time_s: f64,
    /// The waypoint then, NED m (in the navigation frame of that moment: the planner keeps
    /// waypoints that snapped to a landmark moving with the filter's corrections).
    pub waypoint_ned_m: [f64; 3],
    /// Navigation estimate minus true vehicle position at that moment, NED m.
    pub nav_error_ned_m: [f64; 3],
}

/// A waypoint reached, with its error.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct VisitFigures {
    pub time_s: f64,
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// Horizontal distance to the nearest true link centre, m.
    pub error_m: f64,
    /// Horizontal navigation error at the visit, m.
    pub nav_error_m: f64,
    /// Horizontal distance to the nearest true link centre shifted by the navigation error of
    /// the visit, m: how far the waypoint the vehicle steered to was from the link as its own
    /// navigation placed the link at that moment. The detector's and the planner's error,
    /// without the drift that every position of the run shares.
    pub error_nav_frame_m: f64,
}

/// Per-link detection figures.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct LinkFigures {
    pub id: usize,
    pub detections: usize,
    /// Mean horizontal distance of the detections assigned to this link from its true centre,
    /// m; `None` when it was never detected.
    pub mean_error_m: Option<f64>,
    /// With each detection's navigation error taken out (the detector's own error; each
    /// detection then assigned to the link nearest its corrected position): how many, and
    /// their mean distance from this link's centre, m.
    pub detections_nav_corrected: usize,
    pub mean_error_nav_corrected_m: Option<f64>,
}

/// A planner waypoint with its error.
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct WaypointFigures {
    pub x: f64,
    pub y: f64,
    pub z: f64,
    /// Horizontal distance to the nearest true link centre, m.
    pub error_m: f64,
    /// The same after taking out the mean navigation error of the detections within half a
    /// link of the waypoint; `None` without such detections. Only indicative when the
    /// waypoint took a navigator landmark's position, which moved with later corrections: see
    /// [`VisitFigures::error_nav_frame_m`] for the well-defined figure.
    pub error_nav_corrected_m: Option<f64>,
}

/// Everything in `report.json` that is computed (the run's identity and outcome are added by
/// the caller).
#[derive(Debug, Clone, Serialize, PartialEq)]
pub struct Figures {
    pub links_total: usize,
    pub links_detected: usize,
    /// Links with at least one detection once the navigation error is taken out.
    pub links_detected_nav_corrected: usize,
    pub links_visited: usize,
    pub detections: usize,
    /// Detections farther than half a link from every true link.
    pub false_detections: usize,
    pub per_link: Vec<LinkFigures>,
    pub waypoints: Vec<WaypointFigures>,
    /// Waypoints farther than half a link from every true link.
    pub false_waypoints: usize,
    /// The same once the navigation error of each waypoint's detections is taken out
    /// ([`WaypointFigures::error_nav_corrected_m`]; `error_m` when it has none): waypoints
    /// that are no link at all (a rock, seabed texture), where `false_waypoints` also counts
    /// true links placed more than half a link off by the navigation's drift.
    pub false_waypoints_nav_corrected: usize,
    pub mean_waypoint_error_m: Option<f64>,
    pub mean_waypoint_error_nav_corrected_m: Option<f64>,
    /// Every waypoint reached, at the moment it was reached, in visit order.
    pub visits: Vec<VisitFigures>,
    /// Mean of [`VisitFigures::error_nav_frame_m`] over the visits, m.
    pub mean_visit_error_nav_frame_m: Option<f64>,
    /// Horizontal navigation error (estimate minus truth) at the pings of the detections, m:
    /// the part of the waypoint errors that the detector and planner cannot see.
    pub nav_error_at_detections_mean_m: Option<f64>,
    pub nav_error_at_detections_max_m: Option<f64>,
    /// Distance of the true vehicle track from the true chain centre-line while following
    /// (from [`TrackSample::following`]: the first waypoint reached to the end), m.
    pub cross_track_rms_m: Option<f64>,
    pub cross_track_max_m: Option<f64>,
    /// The same RMS without the turn-arounds (only while going from waypoint to waypoint),
    /// and the turn-arounds alone, m: where the cross-track error comes from.
    pub cross_track_rms_between_turns_m: Option<f64>,
    pub cross_track_rms_turning_m: Option<f64>,
}

/// Horizontal distance between two NED points, m.
pub fn horizontal_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// Index and distance of the nearest true link.
fn nearest(links: &[TrueLink], p: [f64; 3]) -> Option<(usize, f64)> {
    links
        .iter()
        .enumerate()
        .map(|(i, l)| (i, horizontal_distance(l.center_ned_m, p)))
        .min_by(|a, b| a.1.total_cmp(&b.1))
}

/// Horizontal distance from `p` to the polyline `line` (NED points).
pub fn distance_to_polyline(line: &[[f64; 3]], p: [f64; 3]) -> Option<f64> {
    if line.len() == 1 {
        return Some(horizontal_distance(line[0], p));
    }
    line.windows(2)
        .map(|w| {
            let (a, b) = (w[0], w[1]);
            let (abx, aby) = (b[0] - a[0], b[1] - a[1]);
            let len2 = abx * abx + aby * aby;
            let t = if len2 > 0.0 {
                (((p[0] - a[0]) * abx + (p[1] - a[1]) * aby) / len2).clamp(0.0, 1.0)
            } else {
                0.0
            };
            let q = [a[0] + t * abx, a[1] + t * aby, 0.0];
            ((p[0] - q[0]).powi(2) + (p[1] - q[1]).powi(2)).sqrt()
        })
        .min_by(f64::total_cmp)
}

/// Computes the report figures.
///
/// - A detection belongs to the nearest true link when within half that link's length;
///   otherwise it is false.
/// - A link is visited when the true track passed within `visit_tolerance_m` of its centre.
/// - Cross-track figures use the track samples flagged `following`, against `chain_line`.
pub fn compute(
    links: &[TrueLink],
    chain_line: &[[f64; 3]],
    track: &[TrackSample],
    detections: &[Detection],
    waypoints_ned_m: &[[f64; 3]],
    visits: &[Visit],
    visit_tolerance_m: f64,
) -> Figures {
    // Per link: (detections, sum of errors, corrected detections, sum of corrected errors).
    let mut per_link: Vec<(usize, f64, usize, f64)> = vec![(0, 0.0, 0, 0.0); links.len()];
    let mut false_detections = 0;
    for d in detections {
        match nearest(links, d.position_ned_m) {
            Some((i, e)) if e <= links[i].length_m / 2.0 => {
                per_link[i].0 += 1;
                per_link[i].1 += e;
            }
            _ => false_detections += 1,
        }
        // Corrected, a detection may belong to another link: drift along the chain moves
        // detections towards the neighbouring link.
        if let Some((i, e)) = d.nav_corrected().and_then(|c| nearest(links, c)) {
            if e <= links[i].length_m / 2.0 {
                per_link[i].2 += 1;
                per_link[i].3 += e;
            }
        }
    }
    let per_link_figures: Vec<LinkFigures> = links
        .iter()
        .zip(&per_link)
        .map(|(l, &(n, sum, nc, sum_c))| LinkFigures {
            id: l.id,
            detections: n,
            mean_error_m: (n > 0).then(|| sum / n as f64),
            detections_nav_corrected: nc,
            mean_error_nav_corrected_m: (nc > 0).then(|| sum_c / nc as f64),
        })
        .collect();
    let nav_errors: Vec<f64> = detections
        .iter()
        .filter_map(|d| d.nav_error_ned_m.map(|e| e[0].hypot(e[1])))
        .collect();
    let links_detected = per_link.iter().filter(|l| l.0 > 0).count();

    let links_visited = links
        .iter()
        .filter(|l| {
            track
                .iter()
                .any(|s| horizontal_distance(s.position_ned_m, l.center_ned_m) <= visit_tolerance_m)
        })
        .count();

    let mut false_waypoints = 0;
    let half_link_m = links.first().map_or(0.0, |l| l.length_m / 2.0);
    let waypoints: Vec<WaypointFigures> = waypoints_ned_m
        .iter()
        .map(|&w| {
            let (i, e) = nearest(links, w).unwrap_or((usize::MAX, f64::INFINITY));
            if i == usize::MAX || e > links[i].length_m / 2.0 {
                false_waypoints += 1;
            }
            // The navigation error of the detections that make up this waypoint.
            let (mut n, mut sum) = (0usize, [0.0; 3]);
            for d in detections {
                if let Some(ne) = d.nav_error_ned_m {
                    if horizontal_distance(d.position_ned_m, w) <= half_link_m {
                        n += 1;
                        (0..3).for_each(|k| sum[k] += ne[k]);
                    }
                }
            }
            let error_nav_corrected_m = (n > 0)
                .then(|| {
                    let c = [
                        w[0] - sum[0] / n as f64,
                        w[1] - sum[1] / n as f64,
                        w[2] - sum[2] / n as f64,
                    ];
                    nearest(links, c).map(|(_, e)| e)
                })
                .flatten();
            WaypointFigures {
                x: w[0],
                y: w[1],
                z: w[2],
                error_m: e,
                error_nav_corrected_m,
            }
        })
        .collect();
    let true_wp: Vec<f64> = waypoints
        .iter()
        .filter(|w| w.error_m.is_finite())
        .map(|w| w.error_m)
        .collect();
    let mean = |v: &[f64]| (!v.is_empty()).then(|| v.iter().sum::<f64>() / v.len() as f64);
    let mean_waypoint_error_m = mean(&true_wp);
    let corrected_wp: Vec<f64> = waypoints
        .iter()
        .filter_map(|w| w.error_nav_corrected_m)
        .collect();

    let visits: Vec<VisitFigures> = visits
        .iter()
        .map(|v| {
            let w = v.waypoint_ned_m;
            let e = v.nav_error_ned_m;
            let in_nav_frame = [w[0] - e[0], w[1] - e[1], w[2] - e[2]];
            VisitFigures {
                time_s: v.time_s,
                x: w[0],
                y: w[1],
                z: w[2],
                error_m: nearest(links, w).map_or(f64::INFINITY, |(_, d)| d),
                nav_error_m: e[0].hypot(e[1]),
                error_nav_frame_m: nearest(links, in_nav_frame).map_or(f64::INFINITY, |(_, d)| d),
            }
        })
        .collect();
    let visit_errors: Vec<f64> = visits
        .iter()
        .map(|v| v.error_nav_frame_m)
        .filter(|e| e.is_finite())
        .collect();

    let cross_of = |keep: &dyn Fn(&TrackSample) -> bool| -> Vec<f64> {
        track
            .iter()
            .filter(|s| s.following && keep(s))
            .filter_map(|s| distance_to_polyline(chain_line, s.position_ned_m))
            .collect()
    };
    let rms = |v: &[f64]| {
        (!v.is_empty()).then(|| (v.iter().map(|c| c * c).sum::<f64>() / v.len() as f64).sqrt())
    };
    let cross = cross_of(&|_| true);
    let cross_track_rms_m = rms(&cross);
    let cross_track_max_m = cross.iter().copied().max_by(f64::total_cmp);
    let cross_track_rms_between_turns_m = rms(&cross_of(&|s| !s.turning));
    let cross_track_rms_turning_m = rms(&cross_of(&|s| s.turning));

    Figures {
        links_total: links.len(),
        links_detected,
        links_detected_nav_corrected: per_link.iter().filter(|l| l.2 > 0).count(),
        links_visited,
        detections: detections.len(),
        false_detections,
        per_link: per_link_figures,
        false_waypoints_nav_corrected: waypoints
            .iter()
            .filter(|w| {
                let e = w.error_nav_corrected_m.unwrap_or(w.error_m);
                e.is_nan() || e > half_link_m
            })
            .count(),
        waypoints,
        false_waypoints,
        mean_waypoint_error_m,
        mean_waypoint_error_nav_corrected_m: mean(&corrected_wp),
        mean_visit_error_nav_frame_m: mean(&visit_errors),
        visits,
        nav_error_at_detections_mean_m: mean(&nav_errors),
        nav_error_at_detections_max_m: nav_errors.iter().copied().max_by(f64::total_cmp),
        cross_track_rms_m,
        cross_track_max_m,
        cross_track_rms_between_turns_m,
        cross_track_rms_turning_m,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn chain(n: usize) -> Vec<TrueLink> {
        (0..n)
            .map(|i| TrueLink {
                id: i,
                center_ned_m: [i as f64 * 0.5, 0.0, 15.0],
                length_m: 0.8,
            })
            .collect()
    }

    #[test]
    fn detections_are_assigned_within_half_a_link_and_others_are_false() {
        let links = chain(3);
        let nav_error = Some([0.03, 0.0, 0.0]);
        let dets: Vec<Detection> = [
            [0.03, 0.0, 15.0],
            [0.0, 0.05, 15.0],
            [1.0, 0.02, 15.0],
            [5.0, 5.0, 15.0],
        ]
        .into_iter()
        .map(|p| Detection {
            position_ned_m: p,
            nav_error_ned_m: nav_error,
        })
        .collect();
        let f = compute(&links, &[], &[], &dets, &[], &[], 0.3);
        assert_eq!(f.detections, 4);
        assert_eq!(f.false_detections, 1);
        assert_eq!(f.links_detected, 2);
        assert_eq!(f.per_link[0].detections, 2);
        assert!((f.per_link[0].mean_error_m.unwrap() - 0.04).abs() < 1e-12);
        assert_eq!(f.per_link[1].mean_error_m, None);
        // Corrected: (0, 0) and (-0.03, 0.05) from link 0.
        let c = (0.0 + 0.03f64.hypot(0.05)) / 2.0;
        assert!((f.per_link[0].mean_error_nav_corrected_m.unwrap() - c).abs() < 1e-12);
        assert!((f.nav_error_at_detections_mean_m.unwrap() - 0.03).abs() < 1e-12);
    }

    #[test]
    fn a_link_placed_off_by_the_drift_is_false_only_before_the_drift_is_taken_out() {
        let links = chain(3);
        let line = [[0.0, 0.0, 15.0], [1.0, 0.0, 15.0]];
        // Link 0 seen 0.5 m east of where it is (more than half its 0.8 m), because the
        // navigation was 0.5 m east; and a rock 2 m off the chain, seen with no drift.
        let dets = [
            ([0.0, 0.5, 15.0], [0.0, 0.5, 0.0]),
            ([0.02, 0.5, 15.0], [0.0, 0.5, 0.0]),
            ([0.5, 2.0, 15.0], [0.0, 0.0, 0.0]),
        ]
        .map(|(p, e)| Detection {
            position_ned_m: p,
            nav_error_ned_m: Some(e),
        });
        let wps = [[0.01, 0.5, 15.0], [0.5, 2.0, 15.0]];
        let f = compute(&links, &line, &[], &dets, &wps, &[], 0.3);
        assert_eq!(f.false_waypoints, 2);
        assert_eq!(f.false_waypoints_nav_corrected, 1);
    }

    #[test]
    fn visits_waypoints_and_cross_track() {
        let links = chain(3);
        let line = [[0.0, 0.0, 15.0], [1.0, 0.0, 15.0]];
        let track: Vec<TrackSample> = (0..=10)
            .map(|i| TrackSample {
                time_s: i as f64,
                position_ned_m: [i as f64 * 0.06, if i > 6 { 0.3 } else { 0.1 }, 14.0],
                following: i > 0,
                turning: i > 6,
            })
            .collect();
        let wps = [[0.0, 0.02, 15.0], [0.5, -0.04, 15.0], [3.0, 0.0, 15.0]];
        // Two detections behind the first waypoint, placed 0.1 m east by the navigation.
        let dets = [[0.0, 0.1, 15.0], [0.0, 0.14, 15.0]].map(|p| Detection {
            position_ned_m: p,
            nav_error_ned_m: Some([0.0, 0.1, 0.0]),
        });
        // Reached at 0.02 m from link 0 while the navigation was 0.1 m east: in the vehicle's
        // frame the link was at (0, 0.1), 0.08 m from the waypoint.
        let visits = [Visit {
            time_s: 2.0,
            waypoint_ned_m: [0.0, 0.02, 15.0],
            nav_error_ned_m: [0.0, 0.1, 0.0],
        }];
        let f = compute(&links, &line, &track, &dets, &wps, &visits, 0.3);
        assert_eq!(f.visits.len(), 1);
        assert!((f.visits[0].error_m - 0.02).abs() < 1e-12);
        assert!((f.visits[0].nav_error_m - 0.1).abs() < 1e-12);
        assert!((f.visits[0].error_nav_frame_m - 0.08).abs() < 1e-12);
        assert_eq!(
            f.mean_visit_error_nav_frame_m,
            Some(f.visits[0].error_nav_frame_m)
        );
        assert_eq!(f.links_visited, 2); // the track ends at 0.6 m: link 2 at 1.0 m is not reached
        assert_eq!(f.false_waypoints, 1);
        // The third waypoint has no detections: its own error decides.
        assert_eq!(f.false_waypoints_nav_corrected, 1);
        assert!((f.waypoints[0].error_m - 0.02).abs() < 1e-12);
        assert!((f.waypoints[0].error_nav_corrected_m.unwrap() - 0.08).abs() < 1e-12);
        assert_eq!(f.waypoints[2].error_nav_corrected_m, None);
        // 6 samples 0.1 m off between turns, 4 turning 0.3 m off.
        let all = ((6.0 * 0.01 + 4.0 * 0.09) / 10.0f64).sqrt();
        assert!((f.cross_track_rms_m.unwrap() - all).abs() < 1e-12);
        assert!((f.cross_track_max_m.unwrap() - 0.3).abs() < 1e-12);
        assert!((f.cross_track_rms_between_turns_m.unwrap() - 0.1).abs() < 1e-12);
        assert!((f.cross_track_rms_turning_m.unwrap() - 0.3).abs() < 1e-12);
    }

    #[test]
    fn polyline_distance_clamps_to_segments() {
        let line = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [1.0, 1.0, 0.0]];
        assert!((distance_to_polyline(&line, [2.0, 0.5, 0.0]).unwrap() - 1.0).abs() < 1e-12);
        assert!((distance_to_polyline(&line, [-1.0, 0.0, 0.0]).unwrap() - 1.0).abs() < 1e-12);
        assert_eq!(distance_to_polyline(&[], [0.0; 3]), None);
    }
}
