//! Normalised cross-correlation of many templates with one image (the paper's "pattern
//! matching"), computed with FFTs.
//!
//! The score is the zero-mean NCC of OpenCV's `TM_CCOEFF_NORMED`: for the template window whose
//! top-left pixel is at `(u, v)`,
//!
//! ```text
//! ncc(u, v) = sum T'(i, j) I(u + i, v + j) / ( |T'| * sqrt(sum I^2 - (sum I)^2 / N) )
//! ```
//!
//! with `T' = T - mean(T)` and the image sums taken over the window (N pixels). The numerator is
//! one circular cross-correlation per template: the image is transformed once per call, the
//! templates' spectra are transformed once when the [`Matcher`] is built, and two templates share
//! each inverse transform (their correlations are real, so one goes into the real part and the
//! other into the imaginary part). The window sums come from integral images. Windows that are
//! not (enough) inside the valid fan area, or whose intensity is flat, get no score.

use crate::templates::Template;
use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// One location of a template in the image.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Peak {
    /// Top-left corner of the template window in image pixels (sub-pixel refined).
    pub row: f64,
    pub col: f64,
    /// NCC score, -1..1.
    pub score: f64,
}

/// Options of [`Matcher::match_all`].
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MatchOptions {
    /// Peaks kept per template (strongest first).
    pub peaks: usize,
    /// Minimum distance between the peaks of one template, px.
    pub separation_px: f64,
    /// Minimum score of a kept peak.
    pub min_score: f64,
    /// Fraction of the window that must be inside the valid mask.
    pub min_coverage: f64,
    /// Minimum intensity standard deviation over the window.
    pub min_std: f64,
}

impl Default for MatchOptions {
    fn default() -> Self {
        Self {
            peaks: 1,
            separation_px: 10.0,
            min_score: -1.0,
            min_coverage: 1.0,
            min_std: 1e-3,
        }
    }
}

/// Smallest n' >= n of the form 2^a 3^b 5^c (fast FFT sizes).
pub fn fast_size(n: usize) -> usize {
    let mut m = n.max(1);
    loop {
        let mut k = m;
        for p in [2, 3, 5] {
            while k.is_multiple_of(p) {
                k /= p;
            }
        }
        if k == 1 {
            return m;
        }
        m += 1;
    }
}

/// 2-D complex FFT on a padded `prows x pcols` grid. The spectrum is kept transposed
/// (`[kc * prows + kr]`): products of spectra do not care, and it saves a transpose each way.
struct Fft2d {
    prows: usize,
    pcols: usize,
    row_fwd: Arc<dyn Fft<f32>>,
    col_fwd: Arc<dyn Fft<f32>>,
    row_inv: Arc<dyn Fft<f32>>,
    col_inv: Arc<dyn Fft<f32>>,
    scratch: Vec<Complex32>,
    tmp: Vec<Complex32>,
}

impl Fft2d {
    fn new(prows: usize, pcols: usize) -> Self {
        let mut planner = FftPlanner::<f32>::new();
        let row_fwd = planner.plan_fft_forward(pcols);
        let col_fwd = planner.plan_fft_forward(prows);
        let row_inv = planner.plan_fft_inverse(pcols);
        let col_inv = planner.plan_fft_inverse(prows);
        let scratch_len = [&row_fwd, &col_fwd, &row_inv, &col_inv]
            .iter()
            .map(|f| f.get_inplace_scratch_len())
            .max()
            .unwrap_or(0);
        Self {
            prows,
            pcols,
            row_fwd,
            col_fwd,
            row_inv,
            col_inv,
            scratch: vec![Complex32::new(0.0, 0.0); scratch_len],
            tmp: vec![Complex32::new(0.0, 0.0); prows * pcols],
        }
    }

    /// Forward transform of a real `rows x cols` array zero-padded to the grid, minus `offset`
    /// inside the array. Returns the transposed spectrum.
    fn forward_real(
        &mut self,
        data: &[f32],
        rows: usize,
        cols: usize,
        offset: f32,
    ) -> Vec<Complex32> {
        let (pr, pc) = (self.prows, self.pcols);
        self.tmp
            .iter_mut()
            .for_each(|v| *v = Complex32::new(0.0, 0.0));
        for r in 0..rows {
            for c in 0..cols {
                self.tmp[r * pc + c] = Complex32::new(data[r * cols + c] - offset, 0.0);
            }
        }
        // Rows (only the non-zero ones).
        self.row_fwd
            .process_with_scratch(&mut self.tmp[..rows * pc], &mut self.scratch);
        let mut out = vec![Complex32::new(0.0, 0.0); pr * pc];
        transpose(&self.tmp, &mut out, pr, pc);
        self.col_fwd
            .process_with_scratch(&mut out, &mut self.scratch);
        out
    }

    /// Inverse transform of a transposed spectrum; writes the first `rows_needed` rows of the
    /// (unnormalised) result into `out` (`rows_needed x pcols`). `spec` is overwritten; the
    /// buffers of `w` are the caller's, so threads can share one `Fft2d`.
    fn inverse(&self, spec: &mut [Complex32], rows_needed: usize, w: &mut InverseBuffers) {
        let (pr, pc) = (self.prows, self.pcols);
        w.scratch
            .resize(self.scratch.len(), Complex32::new(0.0, 0.0));
        w.tmp.resize(pr * pc, Complex32::new(0.0, 0.0));
        self.col_inv.process_with_scratch(spec, &mut w.scratch);
        transpose(spec, &mut w.tmp, pc, pr);
        let n = rows_needed.min(pr) * pc;
        self.row_inv
            .process_with_scratch(&mut w.tmp[..n], &mut w.scratch);
        w.out.clear();
        w.out.extend_from_slice(&w.tmp[..n]);
    }
}

/// Buffers of one thread's inverse transforms and score maps in [`Matcher::match_all`].
#[derive(Default)]
struct InverseBuffers {
    scratch: Vec<Complex32>,
    tmp: Vec<Complex32>,
    /// Spectrum product of one template pair.
    work: Vec<Complex32>,
    /// Its inverse transform, the rows that hold valid windows.
    out: Vec<Complex32>,
    /// Score map of one template.
    score: Vec<f32>,
}

/// `dst[c * rows + r] = src[r * cols + c]`, blocked for the cache.
fn transpose(src: &[Complex32], dst: &mut [Complex32], rows: usize, cols: usize) {
    const B: usize = 32;
    for r0 in (0..rows).step_by(B) {
        for c0 in (0..cols).step_by(B) {
            for r in r0..(r0 + B).min(rows) {
                for c in c0..(c0 + B).min(cols) {
                    dst[c * rows + r] = src[r * cols + c];
                }
            }
        }
    }
}

/// Integral image with a zero first row and column: `s[(r) * (cols+1) + c]` = sum of
/// `v[0..r, 0..c]`.
fn integral(v: impl Fn(usize) -> f64, rows: usize, cols: usize) -> Vec<f64> {
    let w = cols + 1;
    let mut s = vec![0.0; (rows + 1) * w];
    for r in 0..rows {
        let mut acc = 0.0;
        for c in 0..cols {
            acc += v(r * cols + c);
            s[(r + 1) * w + c + 1] = s[r * w + c + 1] + acc;
        }
    }
    s
}

fn window_sum(s: &[f64], cols: usize, r: usize, c: usize, h: usize, w: usize) -> f64 {
    let st = cols + 1;
    s[(r + h) * st + c + w] - s[r * st + c + w] - s[(r + h) * st + c] + s[r * st + c]
}

/// A template prepared for FFT matching.
struct Prepared {
    rows: usize,
    cols: usize,
    /// |T - mean T|.
    norm: f64,
}

/// `image` (row-major) minus its mean over `mask` (1 valid, 0 not; same size) inside the mask,
/// and 0 (that mean level) outside it: what the matcher correlates the templates with.
pub fn centred_in_mask(image: &[f32], mask: &[f32]) -> Vec<f32> {
    let n_valid: f64 = mask.iter().map(|&m| m as f64).sum();
    let mean = if n_valid > 0.0 {
        image
            .iter()
            .zip(mask)
            .map(|(&v, &m)| v as f64 * m as f64)
            .sum::<f64>()
            / n_valid
    } else {
        0.0
    };
    image
        .iter()
        .zip(mask)
        .map(|(&v, &m)| {
            if m > 0.0 {
                (v as f64 - mean) as f32
            } else {
                0.0
            }
        })
        .collect()
}

/// Matches a fixed set of templates against images of one size.
pub struct Matcher {
    rows: usize,
    cols: usize,
    fft: Fft2d,
    templates: Vec<Prepared>,
    /// Pair spectra: conj(F T_a) + i conj(F T_b), transposed layout.
    pairs: Vec<Vec<Complex32>>,
    /// One set of buffers per thread.
    buffers: Vec<InverseBuffers>,
}

impl Matcher {
    /// Prepares `templates` for images of `rows x cols`. Templates larger than the image never
    /// match (they get no peaks).
    pub fn new(rows: usize, cols: usize, templates: &[Template]) -> Self {
        let prows = fast_size(rows.max(1));
        let pcols = fast_size(cols.max(1));
        let mut fft = Fft2d::new(prows, pcols);
        let mut prepared = Vec::with_capacity(templates.len());
        let mut spectra = Vec::with_capacity(templates.len());
        for t in templates {
            let n = (t.rows * t.cols).max(1) as f64;
            let mean = t.data.iter().map(|&v| v as f64).sum::<f64>() / n;
            let zm: Vec<f32> = t.data.iter().map(|&v| (v as f64 - mean) as f32).collect();
            let norm = zm.iter().map(|&v| (v as f64).powi(2)).sum::<f64>().sqrt();
            let fits = t.rows <= rows && t.cols <= cols && t.rows > 0 && t.cols > 0;
            let spec = if fits {
                fft.forward_real(&zm, t.rows, t.cols, 0.0)
            } else {
                vec![Complex32::new(0.0, 0.0); prows * pcols]
            };
            prepared.push(Prepared {
                rows: t.rows,
                cols: t.cols,
                norm: if fits { norm } else { 0.0 },
            });
            spectra.push(spec);
        }
        let mut pairs = Vec::new();
        for chunk in spectra.chunks(2) {
            let a = &chunk[0];
            let spec: Vec<Complex32> = match chunk.get(1) {
                Some(b) => a
                    .iter()
                    .zip(b)
                    .map(|(x, y)| x.conj() + Complex32::new(0.0, 1.0) * y.conj())
                    .collect(),
                None => a.iter().map(|x| x.conj()).collect(),
            };
            pairs.push(spec);
        }
        Self {
            rows,
            cols,
            fft,
            templates: prepared,
            pairs,
            buffers: (0..default_threads())
                .map(|_| InverseBuffers::default())
                .collect(),
        }
    }

    /// Matches on `threads` threads (at least 1; default: the available parallelism, at
    /// most 4). The peaks do not depend on it.
    pub fn with_threads(mut self, threads: usize) -> Self {
        self.set_threads(threads);
        self
    }

    /// See [`Matcher::with_threads`].
    pub fn set_threads(&mut self, threads: usize) {
        self.buffers = (0..threads.max(1))
            .map(|_| InverseBuffers::default())
            .collect();
    }

    /// Threads [`Matcher::match_all`] runs on.
    pub fn threads(&self) -> usize {
        self.buffers.len().max(1)
    }

    pub fn rows(&self) -> usize {
        self.rows
    }

    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Peaks of every template (in the order given to [`Matcher::new`]) in `image`
    /// (`rows x cols`, row-major) restricted to windows inside `mask` (1 valid, 0 not; same
    /// size). Wrong sizes give no peaks.
    pub fn match_all(&mut self, image: &[f32], mask: &[f32], opt: &MatchOptions) -> Vec<Vec<Peak>> {
        let (rows, cols) = (self.rows, self.cols);
        let mut result = vec![Vec::new(); self.templates.len()];
        if image.len() != rows * cols || mask.len() != rows * cols {
            return result;
        }
        // Centred image (reduces the dynamic range the f32 transforms carry).
        let centred = centred_in_mask(image, mask);
        let s1 = integral(|i| centred[i] as f64, rows, cols);
        let s2 = integral(|i| (centred[i] as f64).powi(2), rows, cols);
        let sm = integral(|i| mask[i] as f64, rows, cols);
        let spec = self.fft.forward_real(&centred, rows, cols, 0.0);
        let pcols = self.fft.pcols;
        let scale = 1.0 / (self.fft.prows * self.fft.pcols) as f64;
        let max_rows = self
            .templates
            .iter()
            .filter(|t| t.norm > 0.0)
            .map(|t| rows + 1 - t.rows)
            .max()
            .unwrap_or(0);
        // 1 / (|window - mean| sqrt) per window position, once per distinct template size;
        // 0 where the window is not valid (outside the mask or flat).
        let mut inv_den: Vec<((usize, usize), Vec<f32>)> = Vec::new();
        for t in self.templates.iter().filter(|t| t.norm > 0.0) {
            if inv_den.iter().any(|(k, _)| *k == (t.rows, t.cols)) {
                continue;
            }
            let vr = rows + 1 - t.rows;
            let vc = cols + 1 - t.cols;
            let n = (t.rows * t.cols) as f64;
            let need_cov = opt.min_coverage * n - 1e-6;
            let min_var = opt.min_std * opt.min_std * n;
            let mut map = vec![0f32; vr * vc];
            for u in 0..vr {
                for v in 0..vc {
                    if window_sum(&sm, cols, u, v, t.rows, t.cols) < need_cov {
                        continue;
                    }
                    let a = window_sum(&s1, cols, u, v, t.rows, t.cols);
                    let b = window_sum(&s2, cols, u, v, t.rows, t.cols);
                    let var = b - a * a / n;
                    if var > min_var && var > 0.0 {
                        map[u * vc + v] = (1.0 / var.sqrt()) as f32;
                    }
                }
            }
            inv_den.push(((t.rows, t.cols), map));
        }
        // Template pairs, on the threads: each thread takes the next pair when it is free and
        // writes the peaks of that pair's templates alone, so the result is the same for any
        // thread count.
        let pair_peaks = |pi: usize, w: &mut InverseBuffers| -> [Option<Vec<Peak>>; 2] {
            let mut found = [None, None];
            let ia = 2 * pi;
            let ib = 2 * pi + 1;
            let need_a = self.templates[ia].norm > 0.0;
            let need_b = self.templates.get(ib).is_some_and(|t| t.norm > 0.0);
            if !need_a && !need_b {
                return found;
            }
            let mut work = std::mem::take(&mut w.work);
            work.clear();
            work.extend(spec.iter().zip(&self.pairs[pi]).map(|(x, y)| x * y));
            self.fft.inverse(&mut work, max_rows, w);
            w.work = work;
            for (slot, (ti, imag)) in found.iter_mut().zip([(ia, false), (ib, true)]) {
                let Some(t) = self.templates.get(ti) else {
                    continue;
                };
                if t.norm <= 0.0 {
                    continue;
                }
                let Some((_, den)) = inv_den.iter().find(|(k, _)| *k == (t.rows, t.cols)) else {
                    continue;
                };
                let vr = rows + 1 - t.rows;
                let vc = cols + 1 - t.cols;
                let k = (scale / t.norm) as f32;
                let score = &mut w.score;
                score.clear();
                score.resize(vr * vc, f32::NEG_INFINITY);
                for u in 0..vr {
                    let row = &w.out[u * pcols..u * pcols + vc];
                    let drow = &den[u * vc..(u + 1) * vc];
                    let srow = &mut score[u * vc..(u + 1) * vc];
                    for ((sc, z), &dv) in srow.iter_mut().zip(row).zip(drow) {
                        if dv > 0.0 {
                            let num = if imag { z.im } else { z.re };
                            *sc = (num * k * dv).clamp(-1.0, 1.0);
                        }
                    }
                }
                *slot = Some(peaks(score, vr, vc, opt));
            }
            found
        };
        let next_pair = std::sync::atomic::AtomicUsize::new(0);
        let n_pairs = self.pairs.len();
        let run = |w: &mut InverseBuffers| {
            let mut mine = Vec::new();
            loop {
                let pi = next_pair.fetch_add(1, std::sync::atomic::Ordering::Relaxed);
                if pi >= n_pairs {
                    break mine;
                }
                mine.push((pi, pair_peaks(pi, w)));
            }
        };
        let mut buffers = std::mem::take(&mut self.buffers);
        let mut done: Vec<(usize, [Option<Vec<Peak>>; 2])> = Vec::with_capacity(n_pairs);
        match buffers.split_first_mut() {
            Some((own, others)) if !others.is_empty() => std::thread::scope(|s| {
                let handles: Vec<_> = others
                    .iter_mut()
                    .filter_map(|w| {
                        std::thread::Builder::new()
                            .name("ncc-pairs".into())
                            .spawn_scoped(s, || run(w))
                            .ok()
                    })
                    .collect();
                done.extend(run(own));
                for h in handles {
                    match h.join() {
                        Ok(found) => done.extend(found),
                        Err(panic) => std::panic::resume_unwind(panic),
                    }
                }
            }),
            Some((own, _)) => done.extend(run(own)),
            None => done.extend(run(&mut InverseBuffers::default())),
        }
        self.buffers = buffers;
        for (pi, found) in done {
            for (k, peaks) in found.into_iter().enumerate() {
                if let Some(p) = peaks {
                    result[2 * pi + k] = p;
                }
            }
        }
        result
    }
}

/// The default thread count of a matcher: the machine's parallelism, at most 4.
fn default_threads() -> usize {
    std::thread::available_parallelism().map_or(1, |n| n.get().min(4))
}

/// Strongest locations of a score map (NEG_INFINITY = no score), separated by
/// `opt.separation_px`, each refined to sub-pixel by a parabola through its neighbours.
pub fn peaks(score: &[f32], rows: usize, cols: usize, opt: &MatchOptions) -> Vec<Peak> {
    let mut out: Vec<Peak> = Vec::new();
    if opt.peaks == 1 {
        let mut best = (f32::NEG_INFINITY, 0usize);
        for (i, &s) in score.iter().enumerate() {
            if s > best.0 {
                best = (s, i);
            }
        }
        if best.0.is_finite() && best.0 as f64 >= opt.min_score {
            out.push(refine(score, rows, cols, best.1 / cols, best.1 % cols));
        }
        return out;
    }
    // Local maxima (no 8-neighbour strictly higher), strongest first, with greedy separation.
    let mut cand: Vec<(f32, usize)> = Vec::new();
    let higher = |row: &[f32], c: usize, s: f32| -> bool {
        row[c.saturating_sub(1)..(c + 2).min(cols)]
            .iter()
            .any(|&v| v > s)
    };
    for r in 0..rows {
        let cur = &score[r * cols..(r + 1) * cols];
        let above = (r > 0).then(|| &score[(r - 1) * cols..r * cols]);
        let below = (r + 1 < rows).then(|| &score[(r + 1) * cols..(r + 2) * cols]);
        // Most of a score map is below the threshold: skip it a chunk at a time (a max that
        // vectorises, NaN-blind, then the exact test on the survivors).
        const CHUNK: usize = 16;
        for (k, chunk) in cur.chunks(CHUNK).enumerate() {
            let m = chunk_max(chunk);
            if (m as f64) < opt.min_score {
                continue;
            }
            for (j, &s) in chunk.iter().enumerate() {
                let c = k * CHUNK + j;
                // Also skips NaN and NEG_INFINITY (no score).
                if !s.is_finite() || (s as f64) < opt.min_score {
                    continue;
                }
                // The centre itself is never strictly higher than `s`.
                if higher(cur, c, s)
                    || above.is_some_and(|a| higher(a, c, s))
                    || below.is_some_and(|b| higher(b, c, s))
                {
                    continue;
                }
                cand.push((s, r * cols + c));
            }
        }
    }
    cand.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.1.cmp(&b.1)));
    let sep2 = opt.separation_px * opt.separation_px;
    for (_, i) in cand {
        let p = refine(score, rows, cols, i / cols, i % cols);
        if out
            .iter()
            .all(|q| (q.row - p.row).powi(2) + (q.col - p.col).powi(2) >= sep2)
        {
            out.push(p);
            if out.len() >= opt.peaks {
                break;
            }
        }
    }
    out
}

/// Largest value of `v` (NaN ignored, `NEG_INFINITY` when empty); lane-wise so it vectorises.
fn chunk_max(v: &[f32]) -> f32 {
    const L: usize = 8;
    let mut lanes = [f32::NEG_INFINITY; L];
    let mut it = v.chunks_exact(L);
    for c in &mut it {
        for (m, &x) in lanes.iter_mut().zip(c) {
            *m = if x > *m { x } else { *m };
        }
    }
    let mut m = it
        .remainder()
        .iter()
        .fold(f32::NEG_INFINITY, |a, &b| if b > a { b } else { a });
    for x in lanes {
        m = if x > m { x } else { m };
    }
    m
}

fn refine(score: &[f32], rows: usize, cols: usize, r: usize, c: usize) -> Peak {
    let s0 = score[r * cols + c] as f64;
    let offset = |m: Option<f32>, p: Option<f32>| -> f64 {
        match (m, p) {
            (Some(m), Some(p)) if m.is_finite() && p.is_finite() => {
                let (m, p) = (m as f64, p as f64);
                let den = m - 2.0 * s0 + p;
                if den < 0.0 {
                    (0.5 * (m - p) / den).clamp(-0.5, 0.5)
                } else {
                    0.0
                }
            }
            _ => 0.0,
        }
    };
    let up = (r > 0).then(|| score[(r - 1) * cols + c]);
    let down = (r + 1 < rows).then(|| score[(r + 1) * cols + c]);
    let left = (c > 0).then(|| score[r * cols + c - 1]);
    let right = (c + 1 < cols).then(|| score[r * cols + c + 1]);
    Peak {
        row: r as f64 + offset(up, down),
        col: c as f64 + offset(left, right),
        score: s0,
    }
}

/// Zero-mean NCC of template `t` (`th x tw`) with the window of `image` (`rows x cols`) whose
/// top-left pixel is `(r0, c0)`; `None` when the window leaves the image or the mask (`mask`
/// below 1 somewhere in it) or is flat (standard deviation below `min_std`).
#[allow(clippy::too_many_arguments)]
pub fn ncc_at(
    image: &[f32],
    mask: &[f32],
    rows: usize,
    cols: usize,
    t: &[f32],
    th: usize,
    tw: usize,
    r0: i64,
    c0: i64,
    min_std: f64,
) -> Option<f64> {
    if r0 < 0 || c0 < 0 || r0 as usize + th > rows || c0 as usize + tw > cols {
        return None;
    }
    if image.len() != rows * cols || mask.len() != rows * cols || t.len() != th * tw {
        return None;
    }
    let (r0, c0) = (r0 as usize, c0 as usize);
    let n = (th * tw) as f64;
    let (mut si, mut si2, mut st, mut st2, mut sit) = (0.0, 0.0, 0.0, 0.0, 0.0);
    for i in 0..th {
        for j in 0..tw {
            let k = (r0 + i) * cols + c0 + j;
            if mask[k] < 0.999 {
                return None;
            }
            let a = image[k] as f64;
            let b = t[i * tw + j] as f64;
            si += a;
            si2 += a * a;
            st += b;
            st2 += b * b;
            sit += a * b;
        }
    }
    let vi = si2 - si * si / n;
    let vt = st2 - st * st / n;
    if vi <= min_std * min_std * n || vt <= 0.0 {
        return None;
    }
    Some(((sit - si * st / n) / (vi * vt).sqrt()).clamp(-1.0, 1.0))
}

/// Direct (brute-force) zero-mean NCC over every valid window position (no mask), for tests and
/// as the reference definition. Returns `(rows - th + 1) x (cols - tw + 1)` scores; flat
/// windows score 0.
pub fn ncc_direct(
    image: &[f32],
    rows: usize,
    cols: usize,
    t: &[f32],
    th: usize,
    tw: usize,
) -> Vec<f64> {
    if th > rows || tw > cols || image.len() != rows * cols || t.len() != th * tw {
        return Vec::new();
    }
    let n = (th * tw) as f64;
    let tm = t.iter().map(|&v| v as f64).sum::<f64>() / n;
    let tn = t
        .iter()
        .map(|&v| (v as f64 - tm).powi(2))
        .sum::<f64>()
        .sqrt();
    let (vr, vc) = (rows - th + 1, cols - tw + 1);
    let mut out = vec![0.0; vr * vc];
    for u in 0..vr {
        for v in 0..vc {
            let mut im = 0.0;
            for i in 0..th {
                for j in 0..tw {
                    im += image[(u + i) * cols + v + j] as f64;
                }
            }
            im /= n;
            let (mut num, mut den) = (0.0, 0.0);
            for i in 0..th {
                for j in 0..tw {
                    let a = image[(u + i) * cols + v + j] as f64 - im;
                    num += a * (t[i * tw + j] as f64 - tm);
                    den += a * a;
                }
            }
            out[u * vc + v] = if den > 0.0 && tn > 0.0 {
                num / (den.sqrt() * tn)
            } else {
                0.0
            };
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::templates::PartType;

    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    /// The local maxima of `peaks` against a plain 8-neighbour scan, on maps with gaps (NaN,
    /// NEG_INFINITY), plateaus and odd widths (chunk remainders).
    #[test]
    fn peaks_finds_the_same_maxima_as_a_plain_scan() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        for (rows, cols) in [(1, 1), (3, 17), (20, 33), (41, 64), (9, 5)] {
            let score: Vec<f32> = (0..rows * cols)
                .map(|_| match rng.gen_range(0..20) {
                    0 => f32::NAN,
                    1 => f32::NEG_INFINITY,
                    2 => 0.5, // plateaus
                    _ => rng.gen_range(-1.0f32..1.0),
                })
                .collect();
            let opt = MatchOptions {
                peaks: usize::MAX,
                separation_px: 0.0,
                min_score: 0.2,
                ..Default::default()
            };
            let mut want = Vec::new();
            for r in 0..rows {
                for c in 0..cols {
                    let s = score[r * cols + c];
                    if !s.is_finite() || (s as f64) < opt.min_score {
                        continue;
                    }
                    let higher = (-1i64..=1).any(|dr| {
                        (-1i64..=1).any(|dc| {
                            let (rr, cc) = (r as i64 + dr, c as i64 + dc);
                            rr >= 0
                                && cc >= 0
                                && (rr as usize) < rows
                                && (cc as usize) < cols
                                && score[rr as usize * cols + cc as usize] > s
                        })
                    });
                    if !higher {
                        want.push((r, c));
                    }
                }
            }
            // Both sides through the same sub-pixel refinement.
            let key = |p: &Peak| (p.row.to_bits(), p.col.to_bits());
            let mut got: Vec<(u64, u64)> =
                peaks(&score, rows, cols, &opt).iter().map(key).collect();
            let mut want: Vec<(u64, u64)> = want
                .into_iter()
                .map(|(r, c)| key(&refine(&score, rows, cols, r, c)))
                .collect();
            got.sort();
            want.sort();
            assert_eq!(got, want, "{rows} x {cols}");
        }
    }

    fn template(rows: usize, cols: usize, data: Vec<f32>) -> Template {
        Template {
            part: PartType::StraightLeft,
            orientation_rad: 0.0,
            rows,
            cols,
            data,
            anchor_row: 0.0,
            anchor_col: 0.0,
        }
    }

    fn random(rng: &mut ChaCha8Rng, n: usize, scale: f32) -> Vec<f32> {
        (0..n).map(|_| rng.gen::<f32>() * scale).collect()
    }

    #[test]
    fn ncc_at_matches_the_direct_map() {
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let (rows, cols) = (20, 25);
        let image = random(&mut rng, rows * cols, 100.0);
        let t = random(&mut rng, 12, 1.0);
        let direct = ncc_direct(&image, rows, cols, &t, 3, 4);
        let mask = vec![1.0; rows * cols];
        for (r, c) in [(0i64, 0i64), (5, 7), (17, 21)] {
            let v = ncc_at(&image, &mask, rows, cols, &t, 3, 4, r, c, 0.0).unwrap();
            assert!((v - direct[r as usize * 22 + c as usize]).abs() < 1e-9);
        }
        assert!(ncc_at(&image, &mask, rows, cols, &t, 3, 4, 18, 0, 0.0).is_none());
        assert!(ncc_at(&image, &mask, rows, cols, &t, 3, 4, -1, 0, 0.0).is_none());
        let mut m2 = mask.clone();
        m2[6 * cols + 8] = 0.0;
        assert!(ncc_at(&image, &m2, rows, cols, &t, 3, 4, 5, 7, 0.0).is_none());
    }

    #[test]
    fn fast_sizes() {
        assert_eq!(fast_size(1), 1);
        assert_eq!(fast_size(7), 8);
        assert_eq!(fast_size(181), 192);
        assert_eq!(fast_size(250), 250);
        assert_eq!(fast_size(251), 256);
    }

    #[test]
    fn fft_ncc_equals_direct_ncc_on_small_images() {
        let mut rng = ChaCha8Rng::seed_from_u64(7);
        // Odd sizes (padding), three templates (one pair and a single).
        let (rows, cols) = (37, 29);
        let image = random(&mut rng, rows * cols, 255.0);
        let mask = vec![1.0; rows * cols];
        let ts = vec![
            template(5, 7, random(&mut rng, 35, 1.0)),
            template(9, 4, random(&mut rng, 36, 1.0)),
            template(6, 6, random(&mut rng, 36, 1.0)),
        ];
        let mut m = Matcher::new(rows, cols, &ts);
        let opt = MatchOptions {
            peaks: 1,
            ..Default::default()
        };
        // Compare the full score maps through the peaks and by recomputing the maps directly.
        let peaks = m.match_all(&image, &mask, &opt);
        for (t, p) in ts.iter().zip(&peaks) {
            let direct = ncc_direct(&image, rows, cols, &t.data, t.rows, t.cols);
            let vc = cols - t.cols + 1;
            let (imax, smax) =
                direct
                    .iter()
                    .enumerate()
                    .fold((0, f64::MIN), |b, (i, &s)| if s > b.1 { (i, s) } else { b });
            assert_eq!(p.len(), 1);
            assert!((p[0].score - smax).abs() < 1e-4, "{} vs {smax}", p[0].score);
            assert!(
                (p[0].row.round() as usize, p[0].col.round() as usize) == (imax / vc, imax % vc)
            );
        }
    }

    #[test]
    fn any_thread_count_gives_the_same_peaks() {
        let mut rng = ChaCha8Rng::seed_from_u64(13);
        let (rows, cols) = (41, 53);
        let image = random(&mut rng, rows * cols, 255.0);
        let mut mask = vec![1.0; rows * cols];
        mask[..3 * cols].iter_mut().for_each(|m| *m = 0.0);
        // Seven templates of two sizes: three pairs and a single; one larger than the image.
        let mut ts: Vec<Template> = (0..6)
            .map(|i| {
                let (r, c) = if i % 2 == 0 { (5, 7) } else { (7, 5) };
                template(r, c, random(&mut rng, r * c, 1.0))
            })
            .collect();
        ts.push(template(60, 3, random(&mut rng, 180, 1.0)));
        let opt = MatchOptions {
            peaks: 3,
            ..Default::default()
        };
        let want = Matcher::new(rows, cols, &ts)
            .with_threads(1)
            .match_all(&image, &mask, &opt);
        assert!(want[..6].iter().all(|p| !p.is_empty()));
        assert!(want[6].is_empty());
        for threads in [2, 3, 8] {
            let mut m = Matcher::new(rows, cols, &ts).with_threads(threads);
            assert_eq!(m.match_all(&image, &mask, &opt), want, "{threads} threads");
            // The buffers are reused from call to call.
            assert_eq!(
                m.match_all(&image, &mask, &opt),
                want,
                "{threads} threads, again"
            );
        }
    }

    #[test]
    fn every_score_matches_the_direct_ncc() {
        let mut rng = ChaCha8Rng::seed_from_u64(11);
        let (rows, cols) = (24, 31);
        let image = random(&mut rng, rows * cols, 200.0);
        let t = template(6, 5, random(&mut rng, 30, 1.0));
        let direct = ncc_direct(&image, rows, cols, &t.data, t.rows, t.cols);
        let vc = cols - t.cols + 1;
        // Ask for every peak (no separation) and compare each with the direct map.
        let mut m = Matcher::new(rows, cols, std::slice::from_ref(&t));
        let opt = MatchOptions {
            peaks: 10_000,
            separation_px: 0.0,
            ..Default::default()
        };
        let peaks = m.match_all(&image, &vec![1.0; rows * cols], &opt);
        assert!(peaks[0].len() > 10);
        for p in &peaks[0] {
            // Local maxima are refined; the score is that of the integer pixel.
            let r = p.row.round() as usize;
            let c = p.col.round() as usize;
            assert!((p.score - direct[r * vc + c]).abs() < 1e-4);
        }
    }

    #[test]
    fn finds_an_embedded_template_with_score_one_and_respects_the_mask() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (rows, cols) = (60, 80);
        let mut image = random(&mut rng, rows * cols, 50.0);
        let t = template(8, 10, random(&mut rng, 80, 1.0));
        for i in 0..8 {
            for j in 0..10 {
                image[(30 + i) * cols + 45 + j] = 20.0 + 100.0 * t.data[i * 10 + j];
            }
        }
        let mut m = Matcher::new(rows, cols, std::slice::from_ref(&t));
        let mut mask = vec![1.0; rows * cols];
        let p = m.match_all(&image, &mask, &MatchOptions::default());
        assert!((p[0][0].score - 1.0).abs() < 1e-4);
        assert!((p[0][0].row - 30.0).abs() < 0.1 && (p[0][0].col - 45.0).abs() < 0.1);
        // Masking out one pixel of that window removes the location.
        mask[33 * cols + 50] = 0.0;
        let p = m.match_all(&image, &mask, &MatchOptions::default());
        assert!(p[0][0].score < 0.9);
    }

    #[test]
    fn several_peaks_are_separated_and_sub_pixel() {
        // A smooth blob twice in the image; the second copy is shifted by half a pixel.
        let (rows, cols) = (50, 90);
        let blob =
            |r: f64, c: f64, r0: f64, c0: f64| (-((r - r0).powi(2) + (c - c0).powi(2)) / 8.0).exp();
        let image: Vec<f32> = (0..rows * cols)
            .map(|i| {
                let (r, c) = ((i / cols) as f64, (i % cols) as f64);
                (100.0 * (blob(r, c, 20.0, 20.0) + blob(r, c, 25.5, 60.0)) + 5.0) as f32
            })
            .collect();
        let t: Vec<f32> = (0..121)
            .map(|i| blob((i / 11) as f64, (i % 11) as f64, 5.0, 5.0) as f32)
            .collect();
        let t = template(11, 11, t);
        let mut m = Matcher::new(rows, cols, std::slice::from_ref(&t));
        let opt = MatchOptions {
            peaks: 2,
            separation_px: 10.0,
            ..Default::default()
        };
        let p = m.match_all(&image, &vec![1.0; rows * cols], &opt);
        assert_eq!(p[0].len(), 2);
        let mut found: Vec<(f64, f64)> = p[0].iter().map(|q| (q.row + 5.0, q.col + 5.0)).collect();
        found.sort_by(|a, b| a.1.total_cmp(&b.1));
        assert!(
            (found[0].0 - 20.0).abs() < 0.1 && (found[0].1 - 20.0).abs() < 0.1,
            "{found:?}"
        );
        assert!(
            (found[1].0 - 25.5).abs() < 0.15 && (found[1].1 - 60.0).abs() < 0.1,
            "{found:?}"
        );
    }

    #[test]
    fn wrong_sizes_and_flat_images_give_no_peaks() {
        let t = template(3, 3, vec![0.0, 1.0, 0.0, 1.0, 1.0, 1.0, 0.0, 1.0, 0.0]);
        let mut m = Matcher::new(10, 10, std::slice::from_ref(&t));
        assert!(m.match_all(&[0.0; 5], &[1.0; 5], &MatchOptions::default())[0].is_empty());
        assert!(m.match_all(&[7.0; 100], &[1.0; 100], &MatchOptions::default())[0].is_empty());
        // A template bigger than the image never matches.
        let big = template(20, 3, vec![1.0; 60]);
        let mut m = Matcher::new(10, 10, std::slice::from_ref(&big));
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let img = random(&mut rng, 100, 9.0);
        assert!(m.match_all(&img, &[1.0; 100], &MatchOptions::default())[0].is_empty());
    }
}
