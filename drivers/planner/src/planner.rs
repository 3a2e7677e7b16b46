//! The chain-follow trajectory planner of the paper (section 2.2): *clustering* of link
//! detections into link waypoints and *sorting* of the waypoints for the vehicle.
//!
//! - **Clustering.** Every link detection (world NED, placed by the detector with the
//!   navigation estimate at ping time) is kept. On every new detection message all of them are
//!   clustered again with mean shift ([`crate::meanshift`]) on their horizontal position (x, y);
//!   a cluster's waypoint is its centroid, with z the mean depth of its detections. Clusters
//!   with fewer than `min_support` detections are outliers and give no waypoint.
//! - **Bandwidth.** Consecutive link centres of a studless chain are one *pitch* apart (the
//!   inner length, ~4 d for bar diameter d; the paper's mock-up: 13 links over ~7 m, ~0.40 m
//!   wide, so d ~ 0.12 m and pitch ~ 0.48 m). The flat-kernel radius is half the pitch: a
//!   window centred on one link reaches halfway to its neighbours, so detections are
//!   attributed to the nearest link centre and two links never share a window, while
//!   detection scatter (a few cm of detector error plus navigation drift) stays well inside
//!   it. `bandwidth_m` overrides the derivation.
//! - **Identity across recomputations.** Recomputed centroids are matched one-to-one to the
//!   previous waypoints (closest pairs first, within `match_radius_m`, by default the
//!   bandwidth); a matched waypoint keeps its id and visited flag. A visited waypoint that
//!   disappears (its detections merged elsewhere) is remembered, and a new centroid that
//!   appears where it was is born visited, so the vehicle is not sent back to a link it has
//!   already passed.
//! - **Sorting.** Visited waypoints come first, in the order they were visited; then the
//!   unvisited ones by horizontal distance from the vehicle (nearest first). The current
//!   waypoint is the first unvisited one (`current == count` when all are visited). It is
//!   marked visited when the vehicle's horizontal distance to it is within
//!   `arrival_tolerance_m` (horizontal, because the vehicle flies at altitude above the links).
//! - **Farthest perceivable link** (the target of the paper's yaw controller, which keeps it
//!   in the middle of the sonar's view): the waypoint farthest from the vehicle among those
//!   with a detection in the last `recent_detection_s` — the links the sonar sees now, the
//!   farthest of which best shows where the chain goes; when no waypoint was seen recently,
//!   the farthest unvisited waypoint; none when everything is visited and nothing is in view.

use std::collections::{BTreeMap, VecDeque};

use catena_bus::msg::{
    InvalidMessage, LandmarkMap, LinkDetections, NavState, PlannerCommand, Validate, Waypoint,
    Waypoints, MAX_WAYPOINTS,
};
use serde::{Deserialize, Serialize};

use crate::meanshift::MeanShift;

/// Planner parameters. Defaults documented on [`Default`].
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct PlannerConfig {
    /// Distance between consecutive link centres (inner link length, ~4 bar diameters), m.
    pub link_pitch_m: f64,
    /// Mean-shift kernel radius, m; `None` = `link_pitch_m / 2`.
    pub bandwidth_m: Option<f64>,
    /// Horizontal distance at which a waypoint counts as reached, m.
    pub arrival_tolerance_m: f64,
    /// Clusters with fewer detections are outliers and give no waypoint.
    pub min_support: u32,
    /// A waypoint is "perceived now" when one of its detections is at most this old, s.
    pub recent_detection_s: f64,
    /// Recomputed centroids inherit a previous waypoint within this distance, m;
    /// `None` = the bandwidth.
    pub match_radius_m: Option<f64>,
    /// Detections kept; beyond this the oldest are forgotten.
    pub max_detections: usize,
    /// Mean-shift iterations per seed.
    pub max_iterations: u32,
    /// Largest gap between neighbouring waypoints of one chain, m; `None` = 4 pitches, `0` =
    /// no chain-continuity check. See [`Planner::recompute`].
    pub max_chain_gap_m: Option<f64>,
    /// A lone cluster beyond the gap still gives a waypoint with this many detections (a far
    /// link seen long enough, e.g. after a bend, where the links in between were missed).
    pub lone_min_support: u32,
    /// ... seen from at least this many distinct viewpoints (see [`VIEW_SEPARATION_M`]).
    pub lone_min_views: u32,
    /// A detached cluster (no waypoint yet, farther than [`NEXT_LINK_PITCHES`] from every
    /// waypoint, while there are waypoints) becomes one only with this many detections ...
    pub detached_min_support: u32,
    /// ... from this many distinct viewpoints: from one viewpoint the sonar shows the same echo
    /// in every frame, so a link-like rock looked at during a turn-around dwell is detected
    /// again and again, while a link keeps looking like one as the vehicle moves or turns.
    pub detached_min_views: u32,
    /// ... and a mean detector score (normalised cross-correlation, 0..1) of at least this.
    /// Links score 0.59 on average in the harbour runs (a quarter below 0.54); the link-like
    /// rocks that got past the other checks, 0.41-0.50.
    pub detached_min_score: f64,
    /// A waypoint takes the position of the navigation filter's landmark (`nav/landmarks`)
    /// within this distance of its cluster centre, m (0 = never). Detections are placed in the
    /// world with the navigation estimate of their own time, so a cluster mixes the estimates
    /// of before and after a landmark correction; the landmark moves with every correction,
    /// together with the vehicle estimate the controller steers with.
    pub landmark_snap_m: f64,
    /// ... a landmark that has updated the filter at least this many times.
    pub landmark_snap_min_updates: u32,
    /// A detection within this distance of an established navigation landmark (at least
    /// `landmark_snap_min_updates` updates) is anchored to it, m (0 = never): from then on it
    /// moves as the landmark moves. The filter moves its
    /// landmarks with every correction of the vehicle estimate (a learnt DVL bias moves the
    /// whole map, decimetres at once), while a detection keeps the estimate of its own time;
    /// without anchors, a pass over the chain before a large correction and one after it
    /// make two chains of waypoints side by side. 0.2 m by default, as the snap (see the crate
    /// README for what it changed on the simulated runs).
    pub landmark_anchor_m: f64,
    /// A detection anchored to no landmark moves with the whole landmark map: by the median
    /// move, between two maps, of the landmarks in both, when there are at least this many of
    /// them (0 = never). When the filter learns the DVL bias from the links, it also corrects
    /// the drift that bias put into the survey before the chain was found, and every landmark
    /// moves by the same decimetres (main world, seed 5: the map moved 0.5 m in 25 s); the
    /// detections of that first pass, too young for an established landmark to anchor them,
    /// stayed behind as a second chain of waypoints. The median ignores a landmark that moves
    /// alone (its own first updates). Off (0) by default: with 3 it did better on the straight
    /// chain and worse on the bent one, and two end-to-end tests failed with it (see the crate
    /// README, with the move of only the landmarks nearby, which did worse).
    pub map_shift_min_landmarks: u32,
}

/// A cluster within this many pitches of a published waypoint continues the chain: it needs
/// only `min_support` (see [`PlannerConfig::detached_min_support`]).
pub const NEXT_LINK_PITCHES: f64 = 1.25;

/// Two detections come from distinct viewpoints when the vehicle was this far apart
/// (horizontally) between them, m, ...
pub const VIEW_SEPARATION_M: f64 = 0.2;
/// ... or its heading differed by this much, rad (10 deg, a third of the ARIS window).
pub const VIEW_SEPARATION_RAD: f64 = 0.175;

impl Default for PlannerConfig {
    /// The paper's chain mock-up (pitch 0.48 m, bandwidth 0.24 m), its 0.3 m arrival
    /// tolerance (section 4.3.1), and outliers = clusters of fewer than 3 detections.
    fn default() -> Self {
        Self {
            link_pitch_m: 0.48,
            bandwidth_m: None,
            arrival_tolerance_m: 0.3,
            min_support: 3,
            recent_detection_s: 2.0,
            match_radius_m: None,
            max_detections: 20_000,
            max_iterations: 300,
            max_chain_gap_m: None,
            lone_min_support: 12,
            lone_min_views: 3,
            detached_min_support: 6,
            detached_min_views: 2,
            detached_min_score: 0.5,
            // Less than half a pitch: a landmark is only ever its own link's.
            landmark_snap_m: 0.2,
            landmark_snap_min_updates: 5,
            // As the snap: under half a pitch, a detection is only ever anchored to its own
            // link's landmark.
            landmark_anchor_m: 0.2,
            map_shift_min_landmarks: 0,
        }
    }
}

/// A problem in a [`PlannerConfig`].
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    #[error("planner config `{field}`: {problem}")]
    Invalid {
        field: &'static str,
        problem: String,
    },
}

fn positive(field: &'static str, v: f64) -> Result<(), ConfigError> {
    if v.is_finite() && v > 0.0 {
        Ok(())
    } else {
        Err(ConfigError::Invalid {
            field,
            problem: format!("expected a finite value > 0, got {v}"),
        })
    }
}

impl PlannerConfig {
    /// The mean-shift kernel radius actually used, m.
    pub fn bandwidth(&self) -> f64 {
        self.bandwidth_m.unwrap_or(self.link_pitch_m * 0.5)
    }

    /// The chain-continuity gap actually used, m (0 = no check).
    pub fn max_chain_gap(&self) -> f64 {
        self.max_chain_gap_m.unwrap_or(self.link_pitch_m * 4.0)
    }

    /// The matching radius actually used, m.
    pub fn match_radius(&self) -> f64 {
        self.match_radius_m.unwrap_or_else(|| self.bandwidth())
    }

    pub fn validate(&self) -> Result<(), ConfigError> {
        positive("link_pitch_m", self.link_pitch_m)?;
        if !(0.0..=1.0).contains(&self.detached_min_score) {
            return Err(ConfigError::Invalid {
                field: "detached_min_score",
                problem: format!("expected 0..1, got {}", self.detached_min_score),
            });
        }
        if let Some(b) = self.bandwidth_m {
            positive("bandwidth_m", b)?;
        }
        if let Some(r) = self.match_radius_m {
            positive("match_radius_m", r)?;
        }
        if let Some(g) = self.max_chain_gap_m {
            if !(g.is_finite() && g >= 0.0) {
                return Err(ConfigError::Invalid {
                    field: "max_chain_gap_m",
                    problem: format!("expected a finite value >= 0, got {g}"),
                });
            }
        }
        // A landmark radius of half a pitch or more would reach the neighbouring link.
        for (field, v) in [
            ("landmark_snap_m", self.landmark_snap_m),
            ("landmark_anchor_m", self.landmark_anchor_m),
        ] {
            if !(v.is_finite() && (0.0..0.5 * self.link_pitch_m).contains(&v)) {
                return Err(ConfigError::Invalid {
                    field,
                    problem: format!(
                        "expected 0 <= value < half the link pitch ({} m), got {v}",
                        0.5 * self.link_pitch_m,
                    ),
                });
            }
        }
        positive("arrival_tolerance_m", self.arrival_tolerance_m)?;
        positive("recent_detection_s", self.recent_detection_s)?;
        if self.min_support == 0 {
            return Err(ConfigError::Invalid {
                field: "min_support",
                problem: "expected at least 1".into(),
            });
        }
        if self.max_detections == 0 {
            return Err(ConfigError::Invalid {
                field: "max_detections",
                problem: "expected at least 1".into(),
            });
        }
        if self.max_iterations == 0 {
            return Err(ConfigError::Invalid {
                field: "max_iterations",
                problem: "expected at least 1".into(),
            });
        }
        Ok(())
    }
}

/// One stored link detection.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct StoredDetection {
    /// Link centre, world NED m.
    pub position_ned_m: [f64; 3],
    /// Stamp of the detection message, ns.
    pub stamp_ns: u64,
    /// Where the vehicle was when it saw the link: navigation position (NED m) and yaw (rad)
    /// of the detection message; `None` = unknown (each such detection counts as a viewpoint
    /// of its own).
    pub viewpoint: Option<([f64; 3], f64)>,
    /// The detector's score of the link (0..1); `None` = unknown.
    pub score: Option<f64>,
    /// The navigation landmark ([`catena_bus::msg::Landmark::id`]) it moves with
    /// ([`PlannerConfig::landmark_anchor_m`]); `position_ned_m` is then where it lies now.
    pub anchor: Option<u32>,
}

/// Distinct viewpoints among `detections`, counted up to `enough`: a viewpoint is new when it
/// is at least [`VIEW_SEPARATION_M`] or [`VIEW_SEPARATION_RAD`] from every one counted before
/// it. Counted greedily twice, in the order given (the order of the track: a vehicle moving
/// along) and by heading (a vehicle turning on the spot, where starting from the middle
/// heading would hide both sides), and the larger count is kept.
fn distinct_viewpoints<'a>(
    detections: impl Iterator<Item = &'a StoredDetection>,
    enough: u32,
) -> u32 {
    let mut unknown = 0u32;
    let mut views: Vec<([f64; 3], f64)> = Vec::new();
    for d in detections {
        match d.viewpoint {
            Some(v) => views.push(v),
            None => unknown = unknown.saturating_add(1),
        }
    }
    let greedy = |order: &[([f64; 3], f64)]| -> u32 {
        let mut seen: Vec<([f64; 3], f64)> = Vec::new();
        for v in order {
            if unknown.saturating_add(u32::try_from(seen.len()).unwrap_or(u32::MAX)) >= enough {
                break;
            }
            let new = seen.iter().all(|s| {
                let dyaw = (v.1 - s.1).sin().atan2((v.1 - s.1).cos()).abs();
                horizontal_distance(s.0, v.0) >= VIEW_SEPARATION_M || dyaw >= VIEW_SEPARATION_RAD
            });
            if new {
                seen.push(*v);
            }
        }
        u32::try_from(seen.len()).unwrap_or(u32::MAX)
    };
    let along = greedy(&views);
    if unknown.saturating_add(along) >= enough {
        return unknown.saturating_add(along);
    }
    views.sort_by(|a, b| a.1.total_cmp(&b.1));
    unknown.saturating_add(along.max(greedy(&views)))
}

/// A cluster of detections before it becomes a waypoint.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Cluster {
    /// Centroid (x, y) and mean depth (z), world NED m.
    position_ned_m: [f64; 3],
    support: u32,
    /// Stamp of the newest detection, ns.
    newest_ns: u64,
    /// Distinct viewpoints of its detections.
    views: u32,
    /// Mean detector score of the detections that have one (1 when none has).
    mean_score: f64,
}

/// A link waypoint with its identity across recomputations.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LinkWaypoint {
    /// Stable id (unique since the planner was created).
    pub id: u64,
    /// Cluster centroid (x, y) and mean depth (z), world NED m.
    pub position_ned_m: [f64; 3],
    /// Detections in the cluster.
    pub support: u32,
    /// Stamp of the newest detection in the cluster, ns.
    pub last_detection_ns: u64,
    /// Order of the visit (0 for the first waypoint visited), `None` while unvisited.
    pub visit: Option<u64>,
}

impl LinkWaypoint {
    pub fn visited(&self) -> bool {
        self.visit.is_some()
    }
}

/// What a [`PlannerCommand`] asked for.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Command {
    None,
    /// Forget every detection and waypoint.
    Reset,
    /// Mark the current waypoint visited.
    Advance,
}

/// The clusters of the chain, in connected groups
/// (neighbours within `max_gap_m`, horizontally): the group with the most detections (ties go
/// to the group listed first), every group of two or more clusters, a lone cluster of at least
/// `lone_min_support` detections seen from `lone_min_views` viewpoints, and every group with a
/// cluster within `match_radius_m` of a waypoint already published (a waypoint is never
/// withdrawn by this check). Only lone clusters away from the chain are held back. All of them
/// when `max_gap_m` is 0.
fn keep_the_chain(
    clusters: Vec<Cluster>,
    max_gap_m: f64,
    published: &[[f64; 3]],
    match_radius_m: f64,
    (lone_min_support, lone_min_views): (u32, u32),
) -> Vec<Cluster> {
    let n = clusters.len();
    if max_gap_m <= 0.0 || n < 2 {
        return clusters;
    }
    // Union-find over the pairs closer than the gap.
    let mut parent: Vec<usize> = (0..n).collect();
    fn root(parent: &mut [usize], mut i: usize) -> usize {
        while parent[i] != i {
            parent[i] = parent[parent[i]];
            i = parent[i];
        }
        i
    }
    for i in 0..n {
        for j in i + 1..n {
            if horizontal_distance(clusters[i].position_ned_m, clusters[j].position_ned_m)
                <= max_gap_m
            {
                let (a, b) = (root(&mut parent, i), root(&mut parent, j));
                if a != b {
                    parent[a.max(b)] = a.min(b);
                }
            }
        }
    }
    let mut support = vec![0u64; n];
    for (i, c) in clusters.iter().enumerate() {
        let r = root(&mut parent, i);
        support[r] += u64::from(c.support);
    }
    let mut best = 0;
    for r in 0..n {
        if support[r] > support[best] {
            best = r;
        }
    }
    // A chain fragment (two or more links within the gap of each other) is kept too: the far
    // part of a chain seen across a gap of undetected links. A lone cluster is what a rock
    // that looked like a link for a while gives.
    let mut size = vec![0usize; n];
    for i in 0..n {
        size[root(&mut parent, i)] += 1;
    }
    // A lone cluster is its group's root.
    let mut keep: Vec<bool> = (0..n)
        .map(|r| {
            size[r] >= 2
                || (size[r] == 1
                    && support[r] >= u64::from(lone_min_support)
                    && clusters[r].views >= lone_min_views)
        })
        .collect();
    keep[best] = true;
    for (i, c) in clusters.iter().enumerate() {
        if published
            .iter()
            .any(|p| horizontal_distance(*p, c.position_ned_m) <= match_radius_m)
        {
            let r = root(&mut parent, i);
            keep[r] = true;
        }
    }
    let kept: Vec<bool> = (0..n).map(|i| keep[root(&mut parent, i)]).collect();
    let dropped = kept.iter().filter(|k| !**k).count();
    if dropped > 0 {
        tracing::debug!(dropped, "planner: clusters away from the chain held back");
    }
    clusters
        .into_iter()
        .zip(kept)
        .filter(|(_, k)| *k)
        .map(|(c, _)| c)
        .collect()
}

fn horizontal_distance(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2)).sqrt()
}

/// The trajectory planner.
#[derive(Debug, Clone)]
pub struct Planner {
    cfg: PlannerConfig,
    shift: MeanShift,
    detections: VecDeque<StoredDetection>,
    /// Ordered: visited (by visit), then unvisited (nearest first).
    waypoints: Vec<LinkWaypoint>,
    /// Last positions of visited waypoints that vanished in a recomputation, with their visit.
    retired_visited: Vec<([f64; 3], u64)>,
    next_id: u64,
    visits: u64,
    vehicle_ned_m: Option<[f64; 3]>,
    last_detection_ns: u64,
    now_ns: u64,
    recomputations: u64,
    /// The navigation filter's landmarks usable for snapping (`landmark_snap_min_updates`),
    /// `(north, east)` m.
    landmarks: Vec<[f64; 2]>,
    /// The established landmarks of the latest map by identity, `(north, east)` m: the
    /// anchors.
    anchors: BTreeMap<u32, [f64; 2]>,
    /// Every landmark of the latest map by identity, `(north, east)` m (the common shift,
    /// [`PlannerConfig::map_shift_min_landmarks`]).
    map: BTreeMap<u32, [f64; 2]>,
}

/// The median of `v` (not empty; sorts it).
fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The common move of the landmark map from `old` to `new`: the component-wise median of the
/// moves of the landmarks in both, `(north, east)` m; `None` with fewer than `min` of them (or
/// `min` = 0).
fn common_move(
    old: &BTreeMap<u32, [f64; 2]>,
    new: &BTreeMap<u32, [f64; 2]>,
    min: u32,
) -> Option<[f64; 2]> {
    if min == 0 {
        return None;
    }
    let (mut dn, mut de): (Vec<f64>, Vec<f64>) = new
        .iter()
        .filter_map(|(id, n)| old.get(id).map(|o| (n[0] - o[0], n[1] - o[1])))
        .filter(|(a, b)| a.is_finite() && b.is_finite())
        .unzip();
    if dn.len() < min as usize {
        return None;
    }
    Some([median(&mut dn), median(&mut de)])
}

/// The anchor of a detection at `p` (NED m): the landmark of `anchors` nearest it within
/// `radius_m` (none when the radius is 0), the lower id on a tie.
fn nearest_anchor(anchors: &BTreeMap<u32, [f64; 2]>, radius_m: f64, p: [f64; 3]) -> Option<u32> {
    if radius_m <= 0.0 {
        return None;
    }
    anchors
        .iter()
        .map(|(&id, l)| (id, (p[0] - l[0]).hypot(p[1] - l[1])))
        .filter(|&(_, d)| d <= radius_m)
        .min_by(|a, b| a.1.total_cmp(&b.1).then(a.0.cmp(&b.0)))
        .map(|(id, _)| id)
}

impl Planner {
    pub fn new(cfg: PlannerConfig) -> Result<Self, ConfigError> {
        cfg.validate()?;
        let mut shift = MeanShift::new(cfg.bandwidth());
        shift.max_iterations = cfg.max_iterations;
        Ok(Self {
            cfg,
            shift,
            detections: VecDeque::new(),
            waypoints: Vec::new(),
            retired_visited: Vec::new(),
            next_id: 0,
            visits: 0,
            vehicle_ned_m: None,
            last_detection_ns: 0,
            now_ns: 0,
            recomputations: 0,
            landmarks: Vec::new(),
            anchors: BTreeMap::new(),
            map: BTreeMap::new(),
        })
    }

    pub fn config(&self) -> &PlannerConfig {
        &self.cfg
    }

    /// Waypoints in order: visited first (in visit order), then unvisited, nearest first.
    pub fn waypoints(&self) -> &[LinkWaypoint] {
        &self.waypoints
    }

    /// The waypoint to go to now.
    pub fn current(&self) -> Option<&LinkWaypoint> {
        self.waypoints.iter().find(|w| !w.visited())
    }

    /// Index of [`Self::current`] in [`Self::waypoints`] (== len when all are visited).
    pub fn current_index(&self) -> usize {
        self.waypoints
            .iter()
            .position(|w| !w.visited())
            .unwrap_or(self.waypoints.len())
    }

    pub fn detections(&self) -> impl ExactSizeIterator<Item = &StoredDetection> {
        self.detections.iter()
    }

    /// Stamp of the newest message that held at least one detection, ns (0 = none).
    pub fn last_detection_ns(&self) -> u64 {
        self.last_detection_ns
    }

    /// Number of recomputations so far.
    pub fn recomputations(&self) -> u64 {
        self.recomputations
    }

    /// Latest planner time, ns (the newest of the clock and of the input stamps).
    pub fn now_ns(&self) -> u64 {
        self.now_ns
    }

    /// Advances the planner clock (never backwards).
    pub fn set_time(&mut self, now_ns: u64) {
        self.now_ns = self.now_ns.max(now_ns);
    }

    /// Stores a detection without recomputing (see [`Self::recompute`]); its viewpoint
    /// unknown.
    pub fn insert(&mut self, position_ned_m: [f64; 3], stamp_ns: u64) {
        self.insert_seen_from(position_ned_m, stamp_ns, None, None);
    }

    /// As [`Self::insert`], with the vehicle's navigation position (NED m) and yaw (rad) when
    /// it saw the link, and the detector's score of it.
    pub fn insert_seen_from(
        &mut self,
        position_ned_m: [f64; 3],
        stamp_ns: u64,
        viewpoint: Option<([f64; 3], f64)>,
        score: Option<f64>,
    ) {
        let viewpoint =
            viewpoint.filter(|(p, yaw)| p.iter().all(|v| v.is_finite()) && yaw.is_finite());
        let score = score.filter(|s| s.is_finite());
        if !position_ned_m.iter().all(|v| v.is_finite()) {
            return;
        }
        if self.detections.len() >= self.cfg.max_detections {
            self.detections.pop_front();
            tracing::warn!(
                max = self.cfg.max_detections,
                "planner: detection store full, forgetting the oldest"
            );
        }
        let anchor = nearest_anchor(&self.anchors, self.cfg.landmark_anchor_m, position_ned_m);
        self.detections.push_back(StoredDetection {
            position_ned_m,
            stamp_ns,
            viewpoint,
            score,
            anchor,
        });
        self.last_detection_ns = self.last_detection_ns.max(stamp_ns);
        self.set_time(stamp_ns);
    }

    /// Handles a detection message: stores its links and recomputes the waypoints.
    /// Returns whether a recomputation happened (false for an empty message).
    pub fn on_detections(&mut self, m: &LinkDetections) -> Result<bool, InvalidMessage> {
        m.validate()?;
        self.set_time(m.header.stamp_ns);
        if m.count == 0 {
            return Ok(false);
        }
        let viewpoint = Some((m.nav_position_ned_m, m.nav_orientation_rad[2]));
        for d in m.as_slice() {
            self.insert_seen_from(
                d.center_world_ned_m,
                m.header.stamp_ns,
                viewpoint,
                Some(d.score),
            );
        }
        self.recompute();
        Ok(true)
    }

    /// Handles the navigation filter's landmark map: the waypoints are recomputed when the
    /// usable landmarks moved (by more than 1 mm), or carried detections (anchored ones, or
    /// free ones with the whole map), and there are detections. Returns whether a
    /// recomputation happened.
    pub fn on_landmarks(&mut self, m: &LandmarkMap) -> Result<bool, InvalidMessage> {
        m.validate()?;
        let map: BTreeMap<u32, [f64; 2]> = m
            .as_slice()
            .iter()
            .map(|l| (l.id, l.position_ne_m))
            .collect();
        let shifted = match common_move(&self.map, &map, self.cfg.map_shift_min_landmarks) {
            Some(d) => self.shift_free(d),
            None => false,
        };
        self.map = map;
        // Established landmarks: the ones waypoints snap to and detections anchor to.
        let established: Vec<(u32, [f64; 2])> = m
            .as_slice()
            .iter()
            .filter(|l| l.updates >= self.cfg.landmark_snap_min_updates)
            .map(|l| (l.id, l.position_ne_m))
            .collect();
        let carried = self.move_anchored(&established) || shifted;
        let mut moved = false;
        if self.cfg.landmark_snap_m > 0.0 {
            moved = established.len() != self.landmarks.len()
                || established
                    .iter()
                    .zip(&self.landmarks)
                    .any(|((_, a), b)| (a[0] - b[0]).abs() > 1e-3 || (a[1] - b[1]).abs() > 1e-3);
            self.landmarks = established.iter().map(|&(_, p)| p).collect();
        }
        if (moved || carried) && !self.detections.is_empty() {
            self.recompute();
            return Ok(true);
        }
        Ok(false)
    }

    /// Moves the detections anchored to no landmark, and the visited waypoints remembered, by
    /// the common move `d` (`(north, east)` m) of the landmark map
    /// ([`PlannerConfig::map_shift_min_landmarks`]), however small (a slow move adds up).
    /// Returns whether it is more than 1 mm.
    fn shift_free(&mut self, d: [f64; 2]) -> bool {
        for det in self
            .detections
            .iter_mut()
            .filter(|det| det.anchor.is_none())
        {
            det.position_ned_m[0] += d[0];
            det.position_ned_m[1] += d[1];
        }
        for (p, _) in self.retired_visited.iter_mut() {
            p[0] += d[0];
            p[1] += d[1];
        }
        d[0].abs() > 1e-3 || d[1].abs() > 1e-3
    }

    /// Carries the anchored detections with their landmarks' moves since the previous map,
    /// then anchors the free ones that one of the `established` landmarks (`(id, (north,
    /// east))`) lies near. A detection whose landmark left the map stays where it is, free.
    /// Returns whether a detection moved by more than 1 mm.
    fn move_anchored(&mut self, established: &[(u32, [f64; 2])]) -> bool {
        let r = self.cfg.landmark_anchor_m;
        if r <= 0.0 {
            return false;
        }
        let next: BTreeMap<u32, [f64; 2]> = established.iter().copied().collect();
        let mut moved = false;
        for d in self.detections.iter_mut() {
            if let Some(id) = d.anchor {
                match (self.anchors.get(&id), next.get(&id)) {
                    (Some(old), Some(new)) => {
                        let (dn, de) = (new[0] - old[0], new[1] - old[1]);
                        if dn.is_finite() && de.is_finite() {
                            d.position_ned_m[0] += dn;
                            d.position_ned_m[1] += de;
                            moved |= dn.abs() > 1e-3 || de.abs() > 1e-3;
                        }
                    }
                    _ => d.anchor = None,
                }
            }
            if d.anchor.is_none() {
                d.anchor = nearest_anchor(&next, r, d.position_ned_m);
            }
        }
        self.anchors = next;
        moved
    }

    /// Moves every cluster centre to the usable landmark within `landmark_snap_m` of it,
    /// one landmark per cluster, nearest pairs first.
    fn snap_to_landmarks(&self, clusters: &mut [Cluster]) {
        let r = self.cfg.landmark_snap_m;
        if r <= 0.0 || self.landmarks.is_empty() {
            return;
        }
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, c) in clusters.iter().enumerate() {
            for (j, l) in self.landmarks.iter().enumerate() {
                let d = (c.position_ned_m[0] - l[0]).hypot(c.position_ned_m[1] - l[1]);
                if d <= r {
                    pairs.push((d, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut cluster_done = vec![false; clusters.len()];
        let mut landmark_done = vec![false; self.landmarks.len()];
        for (_, i, j) in pairs {
            if !cluster_done[i] && !landmark_done[j] {
                cluster_done[i] = true;
                landmark_done[j] = true;
                clusters[i].position_ned_m[0] = self.landmarks[j][0];
                clusters[i].position_ned_m[1] = self.landmarks[j][1];
            }
        }
    }

    /// Handles a navigation estimate: sorting and arrival. Invalid estimates are ignored.
    /// Returns whether the waypoint order or a visited flag changed.
    pub fn on_nav(&mut self, m: &NavState) -> Result<bool, InvalidMessage> {
        m.validate()?;
        self.set_time(m.header.stamp_ns);
        if m.valid != 1 {
            return Ok(false);
        }
        self.vehicle_ned_m = Some(m.position_ned_m);
        let before: Vec<(u64, bool)> = self.waypoints.iter().map(|w| (w.id, w.visited())).collect();
        self.sort_and_arrive();
        let after: Vec<(u64, bool)> = self.waypoints.iter().map(|w| (w.id, w.visited())).collect();
        Ok(before != after)
    }

    /// Handles a command. Returns what it was.
    pub fn on_command(&mut self, m: &PlannerCommand) -> Result<Command, InvalidMessage> {
        m.validate()?;
        Ok(match m.command {
            1 => {
                self.reset();
                Command::Reset
            }
            2 => {
                self.advance();
                Command::Advance
            }
            _ => Command::None,
        })
    }

    /// Forgets every detection and waypoint (the vehicle position and the clock stay).
    pub fn reset(&mut self) {
        self.detections.clear();
        self.waypoints.clear();
        self.retired_visited.clear();
        self.last_detection_ns = 0;
        tracing::info!("planner: reset");
    }

    /// Marks the current waypoint visited (a skip requested by the executive).
    pub fn advance(&mut self) {
        let visit = self.visits;
        if let Some(w) = self.waypoints.iter_mut().find(|w| !w.visited()) {
            w.visit = Some(visit);
            self.visits += 1;
            tracing::info!(id = w.id, "planner: waypoint skipped by command");
        }
        self.sort_and_arrive();
    }

    /// Clusters all stored detections again and updates the waypoints.
    ///
    /// **Chain continuity** (beyond the paper): the links of one chain lie a pitch apart, so the
    /// waypoints of the chain form groups in which each is within `max_chain_gap_m` of
    /// another (a few undetected links fit in the gap). A lone cluster farther than that from
    /// every other (a rock that looked like a link for a while) gives no waypoint until the
    /// chain reaches it or it has `lone_min_support` detections from `lone_min_views`
    /// viewpoints, unless it is all there is; and a detached cluster (not the next link of a
    /// waypoint) needs `detached_min_support` detections from `detached_min_views` viewpoints;
    /// see `keep_the_chain`. Its detections are kept and clustered again each time.
    pub fn recompute(&mut self) {
        self.recomputations += 1;
        let pts: Vec<[f64; 2]> = self
            .detections
            .iter()
            .map(|d| [d.position_ned_m[0], d.position_ned_m[1]])
            .collect();
        let clustering = self.shift.cluster(&pts);
        let mut fresh: Vec<Cluster> = clustering
            .clusters
            .iter()
            .filter(|c| c.members.len() >= self.cfg.min_support as usize)
            .map(|c| {
                let mut z = 0.0;
                let mut last = 0u64;
                let (mut score_sum, mut scored) = (0.0, 0usize);
                for &i in &c.members {
                    let d = &self.detections[i];
                    z += d.position_ned_m[2];
                    last = last.max(d.stamp_ns);
                    if let Some(s) = d.score {
                        score_sum += s;
                        scored += 1;
                    }
                }
                z /= c.members.len() as f64;
                Cluster {
                    position_ned_m: [c.centroid[0], c.centroid[1], z],
                    support: u32::try_from(c.members.len()).unwrap_or(u32::MAX),
                    newest_ns: last,
                    views: distinct_viewpoints(
                        c.members.iter().map(|&i| &self.detections[i]),
                        self.cfg.lone_min_views.max(self.cfg.detached_min_views),
                    ),
                    mean_score: if scored > 0 {
                        score_sum / scored as f64
                    } else {
                        1.0
                    },
                }
            })
            .collect();
        self.snap_to_landmarks(&mut fresh);
        let published: Vec<[f64; 3]> = self.waypoints.iter().map(|w| w.position_ned_m).collect();
        // The next link of the chain (a pitch from a waypoint) needs no more: the vehicle that
        // holds at the last waypoint must still see the chain go on. Nor does the first part
        // of the chain found.
        let adjacent = NEXT_LINK_PITCHES * self.cfg.link_pitch_m;
        let fresh: Vec<Cluster> = fresh
            .into_iter()
            .filter(|c| {
                published.is_empty()
                    || self.cfg.max_chain_gap() <= 0.0
                    || (c.support >= self.cfg.detached_min_support
                        && c.views >= self.cfg.detached_min_views
                        && c.mean_score >= self.cfg.detached_min_score)
                    || published
                        .iter()
                        .any(|p| horizontal_distance(*p, c.position_ned_m) <= adjacent)
            })
            .collect();
        let fresh = keep_the_chain(
            fresh,
            self.cfg.max_chain_gap(),
            &published,
            self.cfg.match_radius(),
            (self.cfg.lone_min_support, self.cfg.lone_min_views),
        );
        self.match_and_replace(fresh);
        self.sort_and_arrive();
    }

    /// One-to-one matching of new centroids to the previous waypoints, closest pairs first.
    fn match_and_replace(&mut self, fresh: Vec<Cluster>) {
        let radius = self.cfg.match_radius();
        let mut pairs: Vec<(f64, usize, usize)> = Vec::new();
        for (i, f) in fresh.iter().enumerate() {
            for (j, w) in self.waypoints.iter().enumerate() {
                let d = horizontal_distance(f.position_ned_m, w.position_ned_m);
                if d <= radius {
                    pairs.push((d, i, j));
                }
            }
        }
        pairs.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)).then(a.2.cmp(&b.2)));
        let mut new_of_old: Vec<Option<usize>> = vec![None; self.waypoints.len()];
        let mut old_of_new: Vec<Option<usize>> = vec![None; fresh.len()];
        for (_, i, j) in pairs {
            if old_of_new[i].is_none() && new_of_old[j].is_none() {
                old_of_new[i] = Some(j);
                new_of_old[j] = Some(i);
            }
        }
        // Visited waypoints that vanish are remembered where they were last.
        for (j, w) in self.waypoints.iter().enumerate() {
            if let (None, Some(v)) = (new_of_old[j], w.visit) {
                self.retired_visited.push((w.position_ned_m, v));
            }
        }
        let mut next = Vec::with_capacity(fresh.len());
        for (i, c) in fresh.into_iter().enumerate() {
            let (pos, support, last) = (c.position_ned_m, c.support, c.newest_ns);
            let (id, visit) = match old_of_new[i] {
                Some(j) => (self.waypoints[j].id, self.waypoints[j].visit),
                None => {
                    let id = self.next_id;
                    self.next_id += 1;
                    // Born where a visited waypoint vanished: it was visited.
                    let revived = self
                        .retired_visited
                        .iter()
                        .enumerate()
                        .filter(|(_, (p, _))| horizontal_distance(*p, pos) <= radius)
                        .min_by(|a, b| {
                            horizontal_distance(a.1 .0, pos)
                                .total_cmp(&horizontal_distance(b.1 .0, pos))
                        })
                        .map(|(k, &(_, v))| (k, v));
                    let visit = revived.map(|(k, v)| {
                        self.retired_visited.swap_remove(k);
                        v
                    });
                    (id, visit)
                }
            };
            next.push(LinkWaypoint {
                id,
                position_ned_m: pos,
                support,
                last_detection_ns: last,
                visit,
            });
        }
        self.waypoints = next;
    }

    /// Sorts (visited by visit, unvisited by distance from the vehicle, ties by id) and marks
    /// the current waypoint visited while the vehicle is within the arrival tolerance.
    fn sort_and_arrive(&mut self) {
        loop {
            let vehicle = self.vehicle_ned_m;
            self.waypoints.sort_by(|a, b| match (a.visit, b.visit) {
                (Some(x), Some(y)) => x.cmp(&y).then(a.id.cmp(&b.id)),
                (Some(_), None) => std::cmp::Ordering::Less,
                (None, Some(_)) => std::cmp::Ordering::Greater,
                (None, None) => match vehicle {
                    Some(v) => horizontal_distance(a.position_ned_m, v)
                        .total_cmp(&horizontal_distance(b.position_ned_m, v))
                        .then(a.id.cmp(&b.id)),
                    None => a.id.cmp(&b.id),
                },
            });
            let Some(v) = vehicle else { return };
            let tol = self.cfg.arrival_tolerance_m;
            let visit = self.visits;
            match self.waypoints.iter_mut().find(|w| !w.visited()) {
                Some(w) if horizontal_distance(w.position_ned_m, v) <= tol => {
                    w.visit = Some(visit);
                    self.visits += 1;
                    tracing::info!(id = w.id, "planner: waypoint reached");
                }
                _ => return,
            }
        }
    }

    /// The farthest perceivable link (see the module documentation), world NED m.
    pub fn farthest(&self) -> Option<[f64; 3]> {
        let v = self.vehicle_ned_m?;
        let window_ns = (self.cfg.recent_detection_s * 1e9) as u64;
        let since = self.now_ns.saturating_sub(window_ns);
        let farthest_of = |it: &mut dyn Iterator<Item = &LinkWaypoint>| {
            it.max_by(|a, b| {
                horizontal_distance(a.position_ned_m, v)
                    .total_cmp(&horizontal_distance(b.position_ned_m, v))
                    .then(b.id.cmp(&a.id))
            })
            .map(|w| w.position_ned_m)
        };
        let mut recent = self
            .waypoints
            .iter()
            .filter(|w| w.last_detection_ns >= since);
        let mut unvisited = self.waypoints.iter().filter(|w| !w.visited());
        farthest_of(&mut recent).or_else(|| farthest_of(&mut unvisited))
    }

    /// The bus message (header left default: the publisher fills it).
    ///
    /// More than [`MAX_WAYPOINTS`] waypoints: the oldest visited ones are left out first,
    /// then the farthest unvisited ones.
    pub fn message(&self) -> Waypoints {
        let mut out = Waypoints::default();
        let visited = self.current_index();
        let skip = self
            .waypoints
            .len()
            .saturating_sub(MAX_WAYPOINTS)
            .min(visited);
        let shown = self.waypoints.iter().skip(skip).take(MAX_WAYPOINTS);
        let mut n = 0usize;
        for (slot, w) in out.waypoints.iter_mut().zip(shown) {
            *slot = Waypoint {
                position_ned_m: w.position_ned_m,
                support: w.support,
                visited: u8::from(w.visited()),
            };
            n += 1;
        }
        out.count = n as u32;
        out.current = (visited - skip).min(n) as u32;
        if let Some(f) = self.farthest() {
            out.farthest_ned_m = f;
            out.has_farthest = 1;
        }
        out.detections_total = u32::try_from(self.detections.len()).unwrap_or(u32::MAX);
        out.last_detection_ns = self.last_detection_ns;
        out
    }
}
