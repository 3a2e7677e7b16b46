//! Chain links as navigation landmarks: EKF-SLAM over the link centres on the seabed.
//!
//! Dead reckoning on the DVL drifts like the integral of its noise and bias (a few decimetres
//! over a chain-following run), and every link detection is placed in the world with that
//! drifting estimate. The links themselves do not move, so once a link is in the state its
//! later detections measure where the vehicle is relative to it, and the drift stops growing
//! while links are in view (it grows again, slowly, as the vehicle hands over from old links to
//! new ones, and shrinks when it comes back to links it has seen: a loop closure).
//!
//! - **State**: each landmark adds its horizontal centre `(north, east)` (world NED, m) to the
//!   joint state after the 6 vehicle states; the covariance is the full joint one, so a
//!   correction through one link moves the others with it.
//! - **Measurement**: a detection of the FLS detector gives the link centre relative to the
//!   vehicle at the ping, in the world frame: `center_world - nav_position` of the message
//!   (the detector placed it with the navigation of that ping, AHRS heading included). The
//!   vehicle has moved since the ping (the detector's latency, ~0.2-1 s); that displacement
//!   comes from the filter's own dead-reckoned history, so the measurement is
//!   `z = L_j - p_now + noise`, `H = [-I2 on (x, y), I2 on L_j]`, noise `landmark_std_m`.
//! - **Association**: nearest landmark within `landmark_associate_max_m` of the detection
//!   placed with the current estimate, the second nearest at least twice as far, and the
//!   innovation within the chi-square gate. Farther than `landmark_new_min_m` from every
//!   landmark, the detection feeds a candidate (`landmark_candidate_radius_m`); a candidate
//!   seen `landmark_promote_count` times becomes a landmark, initialised as
//!   `L = p + z` (`P_LL = P_pp + R / n`, `P_Lx = P_p,x`). In between it is ambiguous and
//!   ignored. A lone false detection therefore never enters the state; a rock that the
//!   detector keeps seeing is a static landmark like any link.
//! - **Bounds**: at most `max_landmarks`; the landmark seen longest ago is marginalised (its
//!   rows and columns dropped) to make room.
//!
//! Invariant: `meta.len() == (x.len() - NV) / 2` and landmark `j` is at `x[NV + 2j..NV + 2j + 2]`.

use std::collections::VecDeque;

use catena_bus::msg::{
    Landmark, LandmarkMap as LandmarkMapMsg, LinkDetections, Validate, MAX_LANDMARKS,
};
use nalgebra::{DMatrix, DVector};

use crate::filter::{Innovation, Navigator, NV};

/// One landmark of the state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct LandmarkMeta {
    /// Filter time of the last detection associated with it, ns.
    last_seen_ns: u64,
    /// Detections that updated the state through it.
    updates: u64,
    /// Filter time of its last update, ns (`None` before the first).
    last_update_ns: Option<u64>,
    /// Published identity ([`catena_bus::msg::Landmark::id`]).
    id: u32,
}

/// Detections that may be a new landmark.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Candidate {
    /// Sum of the detections placed in the world with the estimate of their time, m.
    sum_ne_m: [f64; 2],
    count: u32,
    last_seen_ns: u64,
}

impl Candidate {
    fn mean(&self) -> [f64; 2] {
        let n = f64::from(self.count.max(1));
        [self.sum_ne_m[0] / n, self.sum_ne_m[1] / n]
    }
}

/// The landmarks' bookkeeping beside the joint state, and the dead-reckoned position history
/// that brings a delayed detection to the filter time.
#[derive(Debug, Clone, Default)]
pub(crate) struct LandmarkMap {
    meta: Vec<LandmarkMeta>,
    /// Identity of the next landmark.
    next_id: u32,
    candidates: Vec<Candidate>,
    /// `(filter time ns, horizontal position minus the landmark corrections so far, |yaw
    /// rate| rad/s)`, oldest first: differences of the position are the dead-reckoned
    /// displacement.
    history: VecDeque<(u64, [f64; 2], f64)>,
    /// Sum of the horizontal position corrections made by landmark updates, m.
    correction_ne_m: [f64; 2],
    /// The part of those corrections not yet in the published estimate, m: it is released
    /// at `landmark_max_correction_rate_m_s`, so that the published position never jumps
    /// (the detector registers consecutive frames with it, the controller closes its loops
    /// on it).
    pending_ne_m: [f64; 2],
}

impl LandmarkMap {
    /// Records the position after a prediction to `t_ns`; keeps `keep_ns` of history.
    pub(crate) fn record(
        &mut self,
        t_ns: u64,
        position_ne_m: [f64; 2],
        yaw_rate_rad_s: f64,
        keep_ns: u64,
    ) {
        let dr = [
            position_ne_m[0] - self.correction_ne_m[0],
            position_ne_m[1] - self.correction_ne_m[1],
        ];
        let rate = yaw_rate_rad_s.abs();
        match self.history.back_mut() {
            Some(last) if last.0 == t_ns => {
                last.1 = dr;
                last.2 = rate;
            }
            Some(last) if last.0 > t_ns => {}
            _ => self.history.push_back((t_ns, dr, rate)),
        }
        while let Some(&(t0, _, _)) = self.history.front() {
            if t0.saturating_add(keep_ns) < t_ns && self.history.len() > 1 {
                self.history.pop_front();
            } else {
                break;
            }
        }
    }

    /// Dead-reckoned position at `t_ns`, linearly interpolated; `None` outside the history.
    fn dead_reckoned_at(&self, t_ns: u64) -> Option<[f64; 2]> {
        let (&(t_first, _, _), &(t_last, p_last, _)) =
            (self.history.front()?, self.history.back()?);
        if t_ns < t_first || t_ns > t_last {
            return None;
        }
        if t_ns == t_last {
            return Some(p_last);
        }
        let i = self.history.partition_point(|&(t, _, _)| t <= t_ns);
        let (ta, pa, _) = self.history[i.checked_sub(1)?];
        let (tb, pb, _) = *self.history.get(i)?;
        let w = if tb > ta {
            (t_ns - ta) as f64 / (tb - ta) as f64
        } else {
            0.0
        };
        Some([pa[0] + w * (pb[0] - pa[0]), pa[1] + w * (pb[1] - pa[1])])
    }

    /// Releases up to `max_m` of the pending correction.
    pub(crate) fn release(&mut self, max_m: f64) {
        let n = self.pending_ne_m[0].hypot(self.pending_ne_m[1]);
        if n <= max_m || n == 0.0 {
            self.pending_ne_m = [0.0; 2];
        } else {
            let k = (n - max_m) / n;
            self.pending_ne_m = [self.pending_ne_m[0] * k, self.pending_ne_m[1] * k];
        }
    }

    /// Correction not yet published: the published horizontal position is the filter's
    /// minus this, m.
    pub(crate) fn pending_ne_m(&self) -> [f64; 2] {
        self.pending_ne_m
    }

    /// Largest |yaw rate| recorded in `[from_ns, to_ns]`, rad/s (0 without records there).
    fn max_yaw_rate(&self, from_ns: u64, to_ns: u64) -> f64 {
        self.history
            .iter()
            .filter(|&&(t, _, _)| t >= from_ns && t <= to_ns)
            .map(|&(_, _, r)| r)
            .fold(0.0, f64::max)
    }

    fn current_dead_reckoned(&self, position_ne_m: [f64; 2]) -> [f64; 2] {
        [
            position_ne_m[0] - self.correction_ne_m[0],
            position_ne_m[1] - self.correction_ne_m[1],
        ]
    }
}

/// What one [`LinkDetections`] message did.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LandmarkReport {
    /// Detections that updated the state through a landmark.
    pub updates: u32,
    /// Detections that fed a candidate.
    pub candidates: u32,
    /// Landmarks created.
    pub added: u32,
    /// Detections refused (invalid, stale, ambiguous, outside the gate, numerical).
    pub rejected: u32,
}

/// Where a detection goes.
enum Association {
    Landmark(usize),
    Candidate,
    Ambiguous,
}

impl Navigator {
    /// Number of landmarks in the state.
    pub fn landmark_count(&self) -> usize {
        self.landmarks.meta.len()
    }

    /// Landmark centres `(north, east)` in the world, m, in state order.
    pub fn landmark_positions(&self) -> Vec<[f64; 2]> {
        let Some(f) = self.filter.as_ref() else {
            return Vec::new();
        };
        (0..self.landmarks.meta.len())
            .map(|j| [f.x[NV + 2 * j], f.x[NV + 2 * j + 1]])
            .collect()
    }

    /// The landmarks as published on `nav/landmarks`: centres in the frame of the published
    /// estimate (the filter's minus the correction not yet released, so that a landmark minus
    /// the published position is the filter's vehicle-to-link offset), their standard
    /// deviations and update counts; at most [`MAX_LANDMARKS`] (the newest ones).
    pub fn landmark_map(&self) -> LandmarkMapMsg {
        let mut msg = LandmarkMapMsg::default();
        let Some(f) = self.filter.as_ref() else {
            return msg;
        };
        let pending = self.landmarks.pending_ne_m();
        let n = self.landmarks.meta.len();
        let first = n.saturating_sub(MAX_LANDMARKS);
        for (k, j) in (first..n).enumerate() {
            let (i0, i1) = (NV + 2 * j, NV + 2 * j + 1);
            msg.landmarks[k] = Landmark {
                position_ne_m: [f.x[i0] - pending[0], f.x[i1] - pending[1]],
                std_m: [f.p[(i0, i0)].max(0.0).sqrt(), f.p[(i1, i1)].max(0.0).sqrt()],
                updates: u32::try_from(self.landmarks.meta[j].updates).unwrap_or(u32::MAX),
                id: self.landmarks.meta[j].id,
            };
        }
        msg.count = u32::try_from(n - first).unwrap_or(0);
        if let Some(stamp) = self.time_ns() {
            msg.header.stamp_ns = stamp;
        }
        msg
    }

    /// Link detections of the FLS detector: landmark updates and new landmarks (see the
    /// module documentation). Call after predicting to the current time; a message before
    /// initialisation, with landmarks disabled, or older than `landmark_max_lag_s` changes
    /// nothing.
    pub fn on_links(&mut self, m: &LinkDetections) -> LandmarkReport {
        let mut report = LandmarkReport::default();
        let n_det = m.as_slice().len() as u32;
        if !self.cfg.landmarks || n_det == 0 {
            return report;
        }
        let refuse = |nav: &mut Navigator, mut report: LandmarkReport| {
            report.rejected += n_det;
            nav.counters.landmark_rejected += u64::from(n_det);
            report
        };
        let Some(f) = self.filter.as_ref() else {
            return refuse(self, report);
        };
        if m.validate().is_err() {
            return refuse(self, report);
        }
        let t_now = f.t_ns;
        let stamp = m.header.stamp_ns.min(t_now);
        if t_now - stamp > (self.cfg.landmark_max_lag_s * 1e9) as u64 {
            return refuse(self, report);
        }
        let Some(then) = self.landmarks.dead_reckoned_at(stamp) else {
            return refuse(self, report);
        };
        // Frames averaged while the vehicle turns misplace the links (the detector registers
        // them, but a turn blurs the average): no landmark work on them.
        let window_ns = (self.cfg.landmark_window_s * 1e9) as u64;
        if self
            .landmarks
            .max_yaw_rate(stamp.saturating_sub(window_ns), stamp)
            > self.cfg.landmark_max_yaw_rate_rad_s
        {
            return refuse(self, report);
        }
        let now = self.landmarks.current_dead_reckoned([f.x[0], f.x[1]]);
        // Moved since the ping (dead reckoning over the detector's latency).
        let moved = [now[0] - then[0], now[1] - then[1]];
        let timeout_ns = (self.cfg.landmark_candidate_timeout_s * 1e9) as u64;
        self.landmarks
            .candidates
            .retain(|c| c.last_seen_ns.saturating_add(timeout_ns) >= t_now);
        for d in m.as_slice() {
            let rel = [
                d.center_world_ned_m[0] - m.nav_position_ned_m[0] - moved[0],
                d.center_world_ned_m[1] - m.nav_position_ned_m[1] - moved[1],
            ];
            self.link_detection(rel, t_now, &mut report);
        }
        report
    }

    /// One detection: `rel` is the link centre minus the vehicle position now, world NED m.
    fn link_detection(&mut self, rel: [f64; 2], t_ns: u64, report: &mut LandmarkReport) {
        let Some(f) = self.filter.as_ref() else {
            return;
        };
        let p = [f.x[0], f.x[1]];
        let world = [p[0] + rel[0], p[1] + rel[1]];
        let association = self.associate(world);
        match association {
            Association::Landmark(j) if self.too_soon(j, t_ns) => {
                // Seen, but not a new measurement yet (`landmark_min_interval_s`).
                if let Some(meta) = self.landmarks.meta.get_mut(j) {
                    meta.last_seen_ns = t_ns;
                }
            }
            Association::Landmark(j) => {
                if self.landmark_update(j, rel, t_ns) {
                    report.updates += 1;
                    self.counters.landmark_updates += 1;
                } else {
                    report.rejected += 1;
                    self.counters.landmark_rejected += 1;
                }
            }
            Association::Candidate => {
                report.candidates += 1;
                if self.feed_candidate(world, t_ns) {
                    report.added += 1;
                }
            }
            Association::Ambiguous => {
                report.rejected += 1;
                self.counters.landmark_rejected += 1;
            }
        }
    }

    /// Whether landmark `j` updated the filter less than `landmark_min_interval_s` before `t_ns`.
    fn too_soon(&self, j: usize, t_ns: u64) -> bool {
        let min_ns = (self.cfg.landmark_min_interval_s * 1e9) as u64;
        min_ns > 0
            && self
                .landmarks
                .meta
                .get(j)
                .and_then(|m| m.last_update_ns)
                .is_some_and(|last| t_ns.saturating_sub(last) < min_ns)
    }

    fn associate(&self, world: [f64; 2]) -> Association {
        let positions = self.landmark_positions();
        let mut best = (usize::MAX, f64::INFINITY);
        let mut second = f64::INFINITY;
        for (j, l) in positions.iter().enumerate() {
            let d = (l[0] - world[0]).hypot(l[1] - world[1]);
            if d < best.1 {
                second = best.1;
                best = (j, d);
            } else if d < second {
                second = d;
            }
        }
        if best.1 <= self.cfg.landmark_associate_max_m {
            if second >= 2.0 * best.1 {
                Association::Landmark(best.0)
            } else {
                Association::Ambiguous
            }
        } else if best.1 > self.cfg.landmark_new_min_m {
            Association::Candidate
        } else {
            Association::Ambiguous
        }
    }

    /// Gated update through landmark `j`; `false` when refused.
    fn landmark_update(&mut self, j: usize, rel: [f64; 2], t_ns: u64) -> bool {
        let Some(f) = self.filter.as_ref() else {
            return false;
        };
        let n = f.x.len();
        let col = NV + 2 * j;
        let mut h = DMatrix::zeros(2, n);
        h[(0, 0)] = -1.0;
        h[(1, 1)] = -1.0;
        h[(0, col)] = 1.0;
        h[(1, col + 1)] = 1.0;
        let y = DVector::from_column_slice(&[
            rel[0] - (f.x[col] - f.x[0]),
            rel[1] - (f.x[col + 1] - f.x[1]),
        ]);
        let var = self.cfg.landmark_std_m * self.cfg.landmark_std_m;
        let r = DMatrix::from_diagonal_element(2, 2, var);
        let Some(innovation) = Innovation::new(&f.p, &h, &r, y) else {
            return false;
        };
        tracing::trace!(
            landmark = j,
            innovation_m = ?[innovation.y[0], innovation.y[1]],
            d2 = innovation.d2,
            gated = innovation.d2 > self.cfg.landmark_gate_chi2,
            "navigator: landmark update"
        );
        if innovation.d2 > self.cfg.landmark_gate_chi2 {
            return false;
        }
        let Some(dx) = self.apply_update(&innovation) else {
            return false;
        };
        self.landmarks.correction_ne_m[0] += dx[0];
        self.landmarks.correction_ne_m[1] += dx[1];
        self.landmarks.pending_ne_m[0] += dx[0];
        self.landmarks.pending_ne_m[1] += dx[1];
        if let Some(meta) = self.landmarks.meta.get_mut(j) {
            meta.last_seen_ns = t_ns;
            meta.updates += 1;
            meta.last_update_ns = Some(t_ns);
        }
        true
    }

    /// Adds a detection to the nearest candidate (or starts one); promotes a candidate that
    /// has been seen often enough. `true` when a landmark was added.
    fn feed_candidate(&mut self, world: [f64; 2], t_ns: u64) -> bool {
        let radius = self.cfg.landmark_candidate_radius_m;
        let nearest = self
            .landmarks
            .candidates
            .iter()
            .enumerate()
            .map(|(i, c)| {
                let m = c.mean();
                (i, (m[0] - world[0]).hypot(m[1] - world[1]))
            })
            .filter(|&(_, d)| d <= radius)
            .min_by(|a, b| a.1.total_cmp(&b.1))
            .map(|(i, _)| i);
        let i = match nearest {
            Some(i) => {
                let c = &mut self.landmarks.candidates[i];
                c.sum_ne_m[0] += world[0];
                c.sum_ne_m[1] += world[1];
                c.count += 1;
                c.last_seen_ns = t_ns;
                i
            }
            None => {
                self.landmarks.candidates.push(Candidate {
                    sum_ne_m: world,
                    count: 1,
                    last_seen_ns: t_ns,
                });
                self.landmarks.candidates.len() - 1
            }
        };
        let c = self.landmarks.candidates[i];
        if c.count < self.cfg.landmark_promote_count {
            return false;
        }
        self.landmarks.candidates.swap_remove(i);
        let mean = c.mean();
        // The landmarks may have moved since the candidate started.
        if !matches!(self.associate(mean), Association::Candidate) {
            return false;
        }
        if !self.add_landmark(mean, c.count, t_ns) {
            return false;
        }
        // Candidates that now overlap the new landmark would only duplicate it.
        let new_min = self.cfg.landmark_new_min_m;
        self.landmarks.candidates.retain(|o| {
            let m = o.mean();
            (m[0] - mean[0]).hypot(m[1] - mean[1]) > new_min
        });
        self.counters.landmarks_added += 1;
        true
    }

    /// Augments the state with a landmark at `world` measured `count` times.
    fn add_landmark(&mut self, world: [f64; 2], count: u32, t_ns: u64) -> bool {
        if self.landmarks.meta.len() >= self.cfg.max_landmarks as usize {
            let oldest = self
                .landmarks
                .meta
                .iter()
                .enumerate()
                .min_by_key(|(_, m)| m.last_seen_ns)
                .map(|(j, _)| j);
            if let Some(j) = oldest {
                self.marginalise(j);
            }
        }
        let var = self.cfg.landmark_std_m * self.cfg.landmark_std_m / f64::from(count.max(1));
        let Some(f) = self.filter.as_mut() else {
            return false;
        };
        let n = f.x.len();
        // L = p + z: its covariance with everything is that of the position (rows 0..2),
        // plus the measurement noise of the mean of `count` detections on the diagonal.
        let rows = f.p.rows(0, 2).into_owned();
        let mut p = f.p.clone().resize(n + 2, n + 2, 0.0);
        p.view_mut((n, 0), (2, n)).copy_from(&rows);
        p.view_mut((0, n), (n, 2)).copy_from(&rows.transpose());
        p.view_mut((n, n), (2, 2))
            .copy_from(&(rows.columns(0, 2) + DMatrix::from_diagonal_element(2, 2, var)));
        let mut x = f.x.clone().resize_vertically(n + 2, 0.0);
        x[n] = world[0];
        x[n + 1] = world[1];
        if !(x.iter().all(|v| v.is_finite()) && p.iter().all(|v| v.is_finite())) {
            return false;
        }
        f.x = x;
        f.p = p;
        let id = self.landmarks.next_id;
        self.landmarks.next_id = id.wrapping_add(1);
        self.landmarks.meta.push(LandmarkMeta {
            last_seen_ns: t_ns,
            updates: 0,
            last_update_ns: None,
            id,
        });
        tracing::debug!(
            north_m = world[0],
            east_m = world[1],
            detections = count,
            landmarks = self.landmarks.meta.len(),
            "navigator: new chain landmark"
        );
        true
    }

    /// Drops landmark `j` from the state (marginalisation of a Gaussian).
    fn marginalise(&mut self, j: usize) {
        let Some(f) = self.filter.as_mut() else {
            return;
        };
        let col = NV + 2 * j;
        if col + 2 > f.x.len() {
            return;
        }
        f.x = f.x.clone().remove_rows(col, 2);
        f.p = f.p.clone().remove_rows(col, 2).remove_columns(col, 2);
        self.landmarks.meta.remove(j);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn history_interpolates_and_forgets() {
        let mut m = LandmarkMap::default();
        for k in 0..=10u64 {
            m.record(
                k * 100,
                [k as f64, -(k as f64)],
                if k == 8 { -0.3 } else { 0.01 },
                500,
            );
        }
        assert_eq!(m.max_yaw_rate(800, 1000), 0.3);
        assert_eq!(m.max_yaw_rate(900, 1000), 0.01);
        assert_eq!(m.dead_reckoned_at(1000), Some([10.0, -10.0]));
        let p = m.dead_reckoned_at(750).expect("inside");
        assert!((p[0] - 7.5).abs() < 1e-12 && (p[1] + 7.5).abs() < 1e-12);
        // Kept 500 ns: 400 is gone, 500 is there.
        assert_eq!(m.dead_reckoned_at(400), None);
        assert_eq!(m.dead_reckoned_at(500), Some([5.0, -5.0]));
        assert_eq!(m.dead_reckoned_at(1001), None);
        // A correction does not change the dead-reckoned displacement.
        m.correction_ne_m = [0.5, 0.0];
        assert_eq!(m.current_dead_reckoned([10.5, -10.0]), [10.0, -10.0]);
        // A pending correction is released at the given rate, along its direction.
        m.pending_ne_m = [0.3, -0.4];
        m.release(0.25);
        assert!((m.pending_ne_m()[0] - 0.15).abs() < 1e-12);
        assert!((m.pending_ne_m()[1] + 0.2).abs() < 1e-12);
        m.release(1.0);
        assert_eq!(m.pending_ne_m(), [0.0, 0.0]);
    }
}
