//! Mean-shift clustering of 2-D points (Comaniciu and Meer, 2002) with a flat kernel.
//!
//! This is the *clustering* step of the paper's trajectory planner (section 2.2): the modes
//! of the detection density are the link centres.
//!
//! - Kernel: flat, radius `bandwidth` (a window moves to the mean of the points inside it).
//! - Neighbour queries: a uniform grid of cell size `bandwidth` (points sorted by cell), so a
//!   window visits only the 3 x 3 cells around its centre.
//! - Seeds: one per non-empty grid cell, at the mean of that cell's points ("binned" seeds
//!   taken from the data), so the work grows with the area the detections cover rather than
//!   with their number.
//! - A seed stops when it moves less than `tolerance` or after `max_iterations`.
//! - Converged modes are merged: sorted by window population (most supported first), a mode
//!   within `bandwidth / 2` of a stronger one is dropped.
//! - Each point is labelled with the nearest surviving mode within `bandwidth`; points farther
//!   than `bandwidth` from every mode are noise. A cluster's centroid is the mean of its
//!   points.
//!
//! Everything is deterministic: orders come from sorted keys, ties are broken by index.

use std::cmp::Ordering;

/// Mean-shift parameters, metres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MeanShift {
    /// Kernel radius, m (> 0).
    pub bandwidth: f64,
    /// A seed has converged when one iteration moves it less than this, m.
    pub tolerance: f64,
    /// Upper bound on the iterations of one seed.
    pub max_iterations: u32,
}

impl MeanShift {
    /// The usual settings for a bandwidth: tolerance `bandwidth / 1000`, 300 iterations
    /// (those of scikit-learn's `MeanShift`).
    pub fn new(bandwidth: f64) -> Self {
        Self {
            bandwidth,
            tolerance: bandwidth * 1e-3,
            max_iterations: 300,
        }
    }
}

/// One cluster found by [`MeanShift::cluster`].
#[derive(Debug, Clone, PartialEq)]
pub struct Cluster {
    /// Mean of the member points (x, y), m.
    pub centroid: [f64; 2],
    /// The mode the seeds converged to (x, y), m.
    pub mode: [f64; 2],
    /// Indices of the member points in the input, ascending.
    pub members: Vec<usize>,
}

/// Result of [`MeanShift::cluster`].
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Clustering {
    /// Clusters, most supported first (ties: by mode x, then y).
    pub clusters: Vec<Cluster>,
    /// For each input point, the index of its cluster, or `None` for noise.
    pub labels: Vec<Option<usize>>,
}

/// Points sorted by grid cell, for fixed-radius neighbour queries.
#[derive(Debug, Clone)]
pub struct Grid {
    cell: f64,
    /// Cell key of each sorted point.
    keys: Vec<(i64, i64)>,
    /// Sorted points.
    points: Vec<[f64; 2]>,
    /// Index in the caller's slice of each sorted point.
    index: Vec<usize>,
}

fn cell_of(p: [f64; 2], cell: f64) -> (i64, i64) {
    // `as` saturates for huge values; positions are finite (validated messages).
    ((p[0] / cell).floor() as i64, (p[1] / cell).floor() as i64)
}

fn dist2(a: [f64; 2], b: [f64; 2]) -> f64 {
    let dx = a[0] - b[0];
    let dy = a[1] - b[1];
    dx * dx + dy * dy
}

impl Grid {
    /// Builds the grid; non-finite points are left out of it.
    pub fn new(points: &[[f64; 2]], cell: f64) -> Self {
        let mut order: Vec<(usize, (i64, i64))> = points
            .iter()
            .enumerate()
            .filter(|(_, p)| p[0].is_finite() && p[1].is_finite())
            .map(|(i, &p)| (i, cell_of(p, cell)))
            .collect();
        order.sort_by_key(|&(i, k)| (k, i));
        Self {
            cell,
            keys: order.iter().map(|&(_, k)| k).collect(),
            points: order.iter().map(|&(i, _)| points[i]).collect(),
            index: order.iter().map(|&(i, _)| i).collect(),
        }
    }

    /// Calls `f(input_index, point)` for every point within `radius` (<= cell size) of `c`.
    #[inline]
    pub fn for_each_within(&self, c: [f64; 2], radius: f64, mut f: impl FnMut(usize, [f64; 2])) {
        let r2 = radius * radius;
        let (cx, cy) = cell_of(c, self.cell);
        for x in [cx.saturating_sub(1), cx, cx.saturating_add(1)] {
            let lo_key = (x, cy.saturating_sub(1));
            let hi_key = (x, cy.saturating_add(1));
            let lo = self.keys.partition_point(|k| *k < lo_key);
            let hi = lo + self.keys[lo..].partition_point(|k| *k <= hi_key);
            for j in lo..hi {
                let p = self.points[j];
                if dist2(p, c) <= r2 {
                    f(self.index[j], p);
                }
            }
        }
    }

    /// One seed per non-empty cell, at the mean of its points, in cell order.
    pub fn cell_means(&self) -> Vec<[f64; 2]> {
        let mut seeds = Vec::new();
        let mut i = 0;
        while i < self.keys.len() {
            let k = self.keys[i];
            let (mut sx, mut sy, mut n) = (0.0, 0.0, 0.0);
            while i < self.keys.len() && self.keys[i] == k {
                sx += self.points[i][0];
                sy += self.points[i][1];
                n += 1.0;
                i += 1;
            }
            seeds.push([sx / n, sy / n]);
        }
        seeds
    }
}

impl MeanShift {
    /// Shifts one seed to its mode; returns the mode and its window population
    /// (None when the window is empty).
    fn climb(&self, grid: &Grid, seed: [f64; 2]) -> Option<([f64; 2], usize)> {
        let h = self.bandwidth;
        let tol2 = self.tolerance * self.tolerance;
        let mut c = seed;
        let mut n = 0usize;
        for _ in 0..self.max_iterations.max(1) {
            let (mut sx, mut sy) = (0.0, 0.0);
            n = 0;
            grid.for_each_within(c, h, |_, p| {
                sx += p[0];
                sy += p[1];
                n += 1;
            });
            if n == 0 {
                return None;
            }
            let next = [sx / n as f64, sy / n as f64];
            let moved2 = dist2(next, c);
            c = next;
            if moved2 < tol2 {
                break;
            }
        }
        Some((c, n))
    }

    /// Clusters `points` (x, y in metres). Non-finite points are labelled noise.
    pub fn cluster(&self, points: &[[f64; 2]]) -> Clustering {
        let h = self.bandwidth;
        let mut labels = vec![None; points.len()];
        if !(h.is_finite() && h > 0.0) || points.is_empty() {
            return Clustering {
                clusters: Vec::new(),
                labels,
            };
        }
        let grid = Grid::new(points, h);

        // 1. Climb from every seed.
        let mut modes: Vec<([f64; 2], usize)> = grid
            .cell_means()
            .into_iter()
            .filter_map(|s| self.climb(&grid, s))
            .collect();

        // 2. Merge: strongest first, drop modes within h/2 of a kept one.
        modes.sort_by(|a, b| {
            b.1.cmp(&a.1)
                .then_with(|| a.0[0].total_cmp(&b.0[0]))
                .then_with(|| a.0[1].total_cmp(&b.0[1]))
        });
        let merge2 = (h * 0.5) * (h * 0.5);
        let mut kept: Vec<[f64; 2]> = Vec::new();
        for (m, _) in modes {
            if !kept.iter().any(|&k| dist2(k, m) <= merge2) {
                kept.push(m);
            }
        }

        // 3. Label each point with its nearest mode within h.
        let mut best = vec![f64::INFINITY; points.len()];
        for (ci, &m) in kept.iter().enumerate() {
            grid.for_each_within(m, h, |i, p| {
                let d = dist2(p, m);
                if d < best[i] {
                    best[i] = d;
                    labels[i] = Some(ci);
                }
            });
        }
        let mut members: Vec<Vec<usize>> = vec![Vec::new(); kept.len()];
        for (i, l) in labels.iter().enumerate() {
            if let Some(c) = l {
                members[*c].push(i);
            }
        }

        // 4. Clusters by support; labels renumbered to the final order.
        let mut clusters: Vec<Cluster> = kept
            .iter()
            .zip(members)
            .filter(|(_, m)| !m.is_empty())
            .map(|(&mode, members)| {
                let n = members.len() as f64;
                let (sx, sy) = members.iter().fold((0.0, 0.0), |(sx, sy), &i| {
                    (sx + points[i][0], sy + points[i][1])
                });
                Cluster {
                    centroid: [sx / n, sy / n],
                    mode,
                    members,
                }
            })
            .collect();
        clusters.sort_by(cluster_order);
        for l in labels.iter_mut() {
            *l = None;
        }
        for (ci, c) in clusters.iter().enumerate() {
            for &i in &c.members {
                labels[i] = Some(ci);
            }
        }
        Clustering { clusters, labels }
    }
}

/// Orders two clusters by support then position (the order of [`Clustering::clusters`]).
fn cluster_order(a: &Cluster, b: &Cluster) -> Ordering {
    b.members
        .len()
        .cmp(&a.members.len())
        .then_with(|| a.mode[0].total_cmp(&b.mode[0]))
        .then_with(|| a.mode[1].total_cmp(&b.mode[1]))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn grid_query_finds_exactly_the_points_within_the_radius() {
        let mut pts = Vec::new();
        // A deterministic scatter with negative coordinates and cell boundaries.
        for i in 0..400 {
            let a = i as f64 * 0.7;
            pts.push([
                a.sin() * 3.0 - 0.5,
                (a * 1.3).cos() * 2.0 + (i % 7) as f64 * 0.25,
            ]);
        }
        let h = 0.4;
        let g = Grid::new(&pts, h);
        for c in [[0.0, 0.0], [-0.4, 0.8], [2.2, -1.0], [0.4, 0.4]] {
            let mut got = Vec::new();
            g.for_each_within(c, h, |i, _| got.push(i));
            got.sort_unstable();
            let want: Vec<usize> = (0..pts.len())
                .filter(|&i| dist2(pts[i], c) <= h * h)
                .collect();
            assert_eq!(got, want, "query at {c:?}");
        }
    }

    #[test]
    fn nan_points_are_noise() {
        let pts = [[0.0, 0.0], [f64::NAN, 0.0], [0.01, 0.0], [0.0, 0.01]];
        let c = MeanShift::new(0.2).cluster(&pts);
        assert_eq!(c.clusters.len(), 1);
        assert_eq!(c.labels[1], None);
        assert_eq!(c.clusters[0].members, vec![0, 2, 3]);
    }

    #[test]
    fn empty_input_and_bad_bandwidth_give_no_clusters() {
        assert!(MeanShift::new(0.2).cluster(&[]).clusters.is_empty());
        let c = MeanShift::new(f64::NAN).cluster(&[[0.0, 0.0]]);
        assert!(c.clusters.is_empty());
        assert_eq!(c.labels, vec![None]);
    }
}
