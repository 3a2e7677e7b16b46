//! The run report of `catena run`: `report.json` and `track.png` in the run folder.
//!
//! Evaluation code, outside the loop: it compares what the vehicle believed (detections and
//! waypoints, placed with its own drifting navigation) with the simulator's ground truth (the
//! world's links and the true vehicle track from `sim/truth`).

pub mod canvas;
pub mod metrics;

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Context;
use catena_bus::msg::{LinkDetections, NavState, SimTruth, Waypoints};
use catena_sim::truth::GroundTruth;
use catena_sim::world::World;
use serde::Serialize;

use canvas::Canvas;
use metrics::{Detection, Figures, TrackSample, TrueLink, Visit};

/// Two waypoints of consecutive `planner/waypoints` messages closer than this are one, m
/// (a recomputation or a landmark correction moves a waypoint by a few cm per message).
const SAME_WAYPOINT_M: f64 = 0.15;

/// Collects what the report needs while the mission runs.
pub struct Collector {
    world_name: String,
    seed: u64,
    truth: GroundTruth,
    track: Vec<TrackSample>,
    nav_track: Vec<[f64; 3]>,
    detections: Vec<Detection>,
    /// True vehicle position at each FLS frame (index -> NED m), to tell the navigation error
    /// behind each detection.
    frame_truth: BTreeMap<u64, [f64; 3]>,
    /// Bus time at which the planner first reported a waypoint visited: the vehicle is on the
    /// chain, and the cross-track figures start.
    on_chain_since_s: Option<f64>,
    last_waypoints: Option<Waypoints>,
    /// The latest valid navigation estimate: stamp (ns) and position (NED m).
    last_nav: Option<(u64, [f64; 3])>,
    /// Waypoints flagged visited whose navigation error awaits the truth of the nav stamp:
    /// (bus time s, waypoint, nav stamp ns, nav position).
    pending_visits: Vec<(f64, [f64; 3], u64, [f64; 3])>,
    visits: Vec<Visit>,
    failure_message: Option<String>,
    visit_tolerance_m: f64,
}

/// `report.json`.
#[derive(Debug, Serialize)]
pub struct Report {
    pub outcome: String,
    pub reason: String,
    pub message: String,
    pub mission: String,
    pub world: String,
    pub seed: u64,
    #[serde(flatten)]
    pub figures: Figures,
    /// Bus time of the first waypoint reached, s: cross-track figures are over the following
    /// phases from then on (the approach from the survey to the chain is not following it).
    pub cross_track_from_s: Option<f64>,
    pub sim_time_s: f64,
    pub wall_time_s: f64,
    pub speedup: f64,
}

impl Collector {
    /// Loads the world's static truth (links, chain line). `visit_tolerance_m` is the
    /// distance within which a link counts as visited (the arrival tolerance).
    pub fn new(world: &str, seed: u64, visit_tolerance_m: f64) -> anyhow::Result<Self> {
        let w = World::resolve(world).map_err(|e| anyhow::anyhow!("{e}"))?;
        Ok(Self {
            world_name: w.name.clone(),
            seed,
            truth: GroundTruth::of_world(&w, seed),
            track: Vec::new(),
            nav_track: Vec::new(),
            detections: Vec::new(),
            frame_truth: BTreeMap::new(),
            on_chain_since_s: None,
            last_waypoints: None,
            last_nav: None,
            pending_visits: Vec::new(),
            visits: Vec::new(),
            failure_message: None,
            visit_tolerance_m,
        })
    }

    /// `following`: the mission is in a chain-following phase; `turning`: that phase is a
    /// turn-around.
    pub fn on_truth(&mut self, t: &SimTruth, following: bool, turning: bool) {
        let (stamp_ns, p) = (t.header.stamp_ns, t.position_ned_m);
        let visits = &mut self.visits;
        self.pending_visits
            .retain(|&(time_s, waypoint_ned_m, nav_ns, nav)| {
                let ready = nav_ns <= stamp_ns;
                if ready {
                    visits.push(Visit {
                        time_s,
                        waypoint_ned_m,
                        nav_error_ned_m: [nav[0] - p[0], nav[1] - p[1], nav[2] - p[2]],
                    });
                }
                !ready
            });
        // The first truth message that reports a frame is the one of the step it was rendered in.
        self.frame_truth
            .entry(t.fls_frame_index)
            .or_insert(t.position_ned_m);
        // One sample per 0.1 s of simulated time is plenty for the figures and the plot.
        let time_s = t.header.stamp_s();
        let following = following && self.on_chain_since_s.is_some_and(|s| time_s >= s);
        if let Some(last) = self.track.last() {
            if time_s - last.time_s < 0.1 {
                return;
            }
        }
        self.track.push(TrackSample {
            time_s,
            position_ned_m: t.position_ned_m,
            following,
            turning: following && turning,
        });
    }

    pub fn on_detections(&mut self, d: &LinkDetections) {
        let truth = self.frame_truth.get(&d.frame_index);
        let nav_error_ned_m = truth.map(|t| {
            let n = d.nav_position_ned_m;
            [n[0] - t[0], n[1] - t[1], n[2] - t[2]]
        });
        for l in d.as_slice() {
            self.detections.push(Detection {
                position_ned_m: l.center_world_ned_m,
                nav_error_ned_m,
            });
        }
        if d.count > 0 || self.nav_track.is_empty() {
            self.nav_track.push(d.nav_position_ned_m);
        }
    }

    pub fn on_nav(&mut self, n: &NavState) {
        if n.valid == 1 {
            self.last_nav = Some((n.header.stamp_ns, n.position_ned_m));
        }
    }

    /// A visit is a waypoint flagged visited whose nearest waypoint of the previous message
    /// (within [`SAME_WAYPOINT_M`]) was not: a waypoint born visited where a visited one
    /// vanished in a recomputation is not a new visit.
    pub fn on_waypoints(&mut self, w: &Waypoints) {
        if self.on_chain_since_s.is_none() && w.as_slice().iter().any(|p| p.visited == 1) {
            self.on_chain_since_s = Some(w.header.stamp_s());
        }
        if let (Some(prev), Some((nav_ns, nav))) = (&self.last_waypoints, self.last_nav) {
            for p in w.as_slice().iter().filter(|p| p.visited == 1) {
                let before = prev
                    .as_slice()
                    .iter()
                    .map(|q| {
                        (
                            q,
                            metrics::horizontal_distance(q.position_ned_m, p.position_ned_m),
                        )
                    })
                    .filter(|(_, d)| *d <= SAME_WAYPOINT_M)
                    .min_by(|a, b| a.1.total_cmp(&b.1));
                if let Some((q, _)) = before {
                    if q.visited == 0 {
                        self.pending_visits.push((
                            w.header.stamp_s(),
                            p.position_ned_m,
                            nav_ns,
                            nav,
                        ));
                    }
                }
            }
        }
        self.last_waypoints = Some(*w);
    }

    pub fn set_failure_message(&mut self, m: String) {
        self.failure_message = Some(m);
    }

    fn true_links(&self) -> Vec<TrueLink> {
        self.truth
            .links
            .iter()
            .map(|l| TrueLink {
                id: l.id,
                center_ned_m: l.center_ned_m,
                length_m: l.outer_length_m,
            })
            .collect()
    }

    fn chain_line(&self) -> Vec<[f64; 3]> {
        match &self.truth.chain {
            Some(c) if c.centreline_ned_m.len() >= 2 => c.centreline_ned_m.clone(),
            _ => self.truth.links.iter().map(|l| l.center_ned_m).collect(),
        }
    }

    fn waypoints_ned(&self) -> Vec<[f64; 3]> {
        self.last_waypoints
            .map(|w| w.as_slice().iter().map(|p| p.position_ned_m).collect())
            .unwrap_or_default()
    }

    /// The report figures so far.
    pub fn figures(&self) -> Figures {
        metrics::compute(
            &self.true_links(),
            &self.chain_line(),
            &self.track,
            &self.detections,
            &self.waypoints_ned(),
            &self.visits,
            self.visit_tolerance_m,
        )
    }

    /// Writes `report.json` and `track.png` into `dir` (each through a temporary file).
    pub fn write(
        &self,
        dir: &Path,
        mission: &str,
        outcome: &crate::cli::run::Outcome,
        sim_time_s: f64,
        wall_time_s: f64,
    ) -> anyhow::Result<Report> {
        let (outcome_s, reason) = match outcome {
            crate::cli::run::Outcome::Success => ("success".to_string(), String::new()),
            crate::cli::run::Outcome::Failure(r) => ("failure".to_string(), r.clone()),
        };
        let report = Report {
            outcome: outcome_s,
            reason,
            message: self.failure_message.clone().unwrap_or_default(),
            mission: mission.to_string(),
            world: self.world_name.clone(),
            seed: self.seed,
            figures: self.figures(),
            cross_track_from_s: self.on_chain_since_s,
            sim_time_s,
            wall_time_s,
            speedup: if wall_time_s > 0.0 {
                sim_time_s / wall_time_s
            } else {
                0.0
            },
        };
        let json = serde_json::to_string_pretty(&report)?;
        write_atomic(&dir.join("report.json"), json.as_bytes())?;
        self.plot()
            .save_png(&dir.join("track.png"))
            .context("writing track.png")?;
        Ok(report)
    }

    /// The top-down map of Fig. 12-13: true links (grey), the true vehicle track (blue), link
    /// detections (green), the planner's waypoints (red, with their arrival tolerance).
    pub fn plot(&self) -> Canvas {
        let mut xs: Vec<f64> = Vec::new();
        let mut ys: Vec<f64> = Vec::new();
        let mut add = |p: [f64; 3]| {
            xs.push(p[0]);
            ys.push(p[1]);
        };
        self.truth.links.iter().for_each(|l| add(l.center_ned_m));
        self.track.iter().for_each(|s| add(s.position_ned_m));
        self.waypoints_ned().into_iter().for_each(&mut add);
        if let Some(a) = &self.truth.survey_area {
            add([a.min_ned_m[0], a.min_ned_m[1], 0.0]);
            add([a.max_ned_m[0], a.max_ned_m[1], 0.0]);
        }
        let min = |v: &[f64]| v.iter().copied().fold(f64::INFINITY, f64::min);
        let max = |v: &[f64]| v.iter().copied().fold(f64::NEG_INFINITY, f64::max);
        let (x0, x1, y0, y1) = if xs.is_empty() {
            (-1.0, 1.0, -1.0, 1.0)
        } else {
            (
                min(&xs) - 1.0,
                max(&xs) + 1.0,
                min(&ys) - 1.0,
                max(&ys) + 1.0,
            )
        };
        let mut c = Canvas::for_world(x0, x1, y0, y1, 1200);

        // 1 m grid.
        let mut gx = x0.ceil();
        while gx <= x1 {
            c.line((gx, y0), (gx, y1), canvas::LIGHT_GREY, 1.0);
            gx += 1.0;
        }
        let mut gy = y0.ceil();
        while gy <= y1 {
            c.line((x0, gy), (x1, gy), canvas::LIGHT_GREY, 1.0);
            gy += 1.0;
        }
        if let Some(a) = &self.truth.survey_area {
            let (p, q) = (a.min_ned_m, a.max_ned_m);
            c.polyline(
                &[
                    (p[0], p[1]),
                    (q[0], p[1]),
                    (q[0], q[1]),
                    (p[0], q[1]),
                    (p[0], p[1]),
                ],
                canvas::DARK,
                1.0,
            );
        }
        for l in &self.truth.links {
            let h = l.outer_length_m / 2.0 - l.outer_width_m / 4.0;
            let a = l.long_axis_ned;
            let p = l.center_ned_m;
            let width_px = (l.outer_width_m * c.scale_px_per_m()).max(2.0);
            c.line(
                (p[0] - a[0] * h, p[1] - a[1] * h),
                (p[0] + a[0] * h, p[1] + a[1] * h),
                canvas::GREY,
                if l.flat { width_px } else { width_px * 0.35 },
            );
        }
        let track: Vec<(f64, f64)> = self
            .track
            .iter()
            .map(|s| (s.position_ned_m[0], s.position_ned_m[1]))
            .collect();
        c.polyline(&track, canvas::BLUE, 2.0);
        for d in &self.detections {
            let p = d.position_ned_m;
            c.disc(p[0], p[1], 2.0, canvas::GREEN);
        }
        for w in self.waypoints_ned() {
            c.disc(w[0], w[1], 4.0, canvas::RED);
            c.circle(w[0], w[1], self.visit_tolerance_m, canvas::RED);
        }
        let f = self.figures();
        let legend = format!(
            "{}  seed {}  links {}/{} detected  {} visited  detections {}  waypoints {} ({} false)",
            self.world_name,
            self.seed,
            f.links_detected,
            f.links_total,
            f.links_visited,
            f.detections,
            f.waypoints.len(),
            f.false_waypoints
        );
        let h = c.height as i64;
        c.text(8, h - 24, &legend, canvas::BLACK, 1);
        c.text(
            8,
            h - 12,
            "grey links  blue track  green detections  red waypoints  1 m grid",
            canvas::DARK,
            1,
        );
        c
    }
}

/// Writes a file through a temporary file and a rename, so it is whole or absent.
pub fn write_atomic(path: &Path, bytes: &[u8]) -> anyhow::Result<()> {
    let tmp = path.with_extension("tmp");
    std::fs::write(&tmp, bytes).with_context(|| format!("writing {}", tmp.display()))?;
    std::fs::rename(&tmp, path)
        .with_context(|| format!("moving {} to {}", tmp.display(), path.display()))?;
    Ok(())
}
