//! Image statistics used to compare simulated and real FLS frames (issue 4, item 8).
//!
//! Everything works on polar u8 frames in the bus layout (`samples[sample * num_beams +
//! beam]`), real (`.aris`) or simulated. "Residual" is a pixel minus the local mean of its
//! beam over +-[`DETREND_HALF_WINDOW`] samples: what is left is speckle and noise, free of the
//! scene's slow range trend and of per-beam gain differences.

/// Half-width, in samples, of the moving mean removed before residual statistics.
pub const DETREND_HALF_WINDOW: usize = 50;

/// Counts per decibel of the u8 image (255 counts ~ 80 dB).
pub const COUNTS_PER_DB: f64 = 255.0 / 80.0;

/// A borrowed polar frame.
#[derive(Debug, Clone, Copy)]
pub struct PolarView<'a> {
    pub samples: &'a [u8],
    pub num_beams: usize,
    pub num_samples: usize,
    pub range_start_m: f64,
    pub range_end_m: f64,
}

impl PolarView<'_> {
    fn at(&self, beam: usize, sample: usize) -> u8 {
        self.samples[sample * self.num_beams + beam]
    }

    /// Sample index range whose centres lie in `[r0, r1)`.
    fn samples_in(&self, r0: f64, r1: f64) -> std::ops::Range<usize> {
        let len = (self.range_end_m - self.range_start_m) / self.num_samples as f64;
        let lo = ((r0 - self.range_start_m) / len - 0.5).ceil().max(0.0) as usize;
        let hi = ((r1 - self.range_start_m) / len - 0.5).ceil().max(0.0) as usize;
        lo.min(self.num_samples)..hi.min(self.num_samples)
    }

    /// Residuals (pixel minus the local mean of its beam), same layout.
    pub fn residuals(&self) -> Vec<f64> {
        let (nb, ns) = (self.num_beams, self.num_samples);
        let mut out = vec![0.0; nb * ns];
        for b in 0..nb {
            let mut prefix = Vec::with_capacity(ns + 1);
            prefix.push(0.0);
            for s in 0..ns {
                prefix.push(prefix[s] + self.at(b, s) as f64);
            }
            for s in 0..ns {
                let lo = s.saturating_sub(DETREND_HALF_WINDOW);
                let hi = (s + DETREND_HALF_WINDOW + 1).min(ns);
                let mean = (prefix[hi] - prefix[lo]) / (hi - lo) as f64;
                out[s * nb + b] = self.at(b, s) as f64 - mean;
            }
        }
        out
    }
}

/// Statistics of one range band over several frames.
#[derive(Debug, Clone, PartialEq)]
pub struct BandStats {
    pub range_lo_m: f64,
    pub range_hi_m: f64,
    /// Pixels used.
    pub pixels: usize,
    /// Mean and standard deviation of the u8 values.
    pub mean: f64,
    pub std: f64,
    /// Speckle contrast of the u8 values, std / mean.
    pub contrast: f64,
    /// Speckle contrast of the linear intensity (u8 -> dB -> power): 1 for fully developed
    /// speckle of a homogeneous scene, below 1 when looks are averaged.
    pub linear_contrast: f64,
    /// Standard deviation of the residuals, counts (speckle + noise, trend removed).
    pub residual_std: f64,
    /// Skewness of the residuals (log-domain speckle is skewed towards dark values).
    pub residual_skew: f64,
    /// Correlation of residuals with the next sample of the same beam.
    pub lag1_range: f64,
    /// Correlation of residuals with the same sample of the next beam.
    pub lag1_beam: f64,
}

/// Statistics per range band, pooled over `frames` (all of the same geometry).
pub fn band_stats(frames: &[PolarView<'_>], bands: &[(f64, f64)]) -> Vec<BandStats> {
    let residuals: Vec<Vec<f64>> = frames.iter().map(|f| f.residuals()).collect();
    bands
        .iter()
        .map(|&(r0, r1)| {
            let mut vals = Moments::default();
            let mut lin = Moments::default();
            let mut res = Moments::default();
            let mut pr = Pairs::default();
            let mut pb = Pairs::default();
            for (f, resid) in frames.iter().zip(&residuals) {
                let nb = f.num_beams;
                let range = f.samples_in(r0, r1);
                for s in range.clone() {
                    for b in 0..nb {
                        let v = f.at(b, s) as f64;
                        vals.add(v);
                        lin.add(10f64.powf(v / COUNTS_PER_DB / 10.0));
                        let r = resid[s * nb + b];
                        res.add(r);
                        if s + 1 < range.end {
                            pr.add(r, resid[(s + 1) * nb + b]);
                        }
                        if b + 1 < nb {
                            pb.add(r, resid[s * nb + b + 1]);
                        }
                    }
                }
            }
            BandStats {
                range_lo_m: r0,
                range_hi_m: r1,
                pixels: vals.n,
                mean: vals.mean(),
                std: vals.std(),
                contrast: vals.std() / vals.mean().max(1e-9),
                linear_contrast: lin.std() / lin.mean().max(1e-30),
                residual_std: res.std(),
                residual_skew: res.skew(),
                lag1_range: pr.corr(),
                lag1_beam: pb.corr(),
            }
        })
        .collect()
}

/// Correlation of the residuals of consecutive frames (pixel by pixel), over `[r0, r1)`.
pub fn frame_to_frame_correlation(frames: &[PolarView<'_>], r0: f64, r1: f64) -> f64 {
    let residuals: Vec<Vec<f64>> = frames.iter().map(|f| f.residuals()).collect();
    let mut p = Pairs::default();
    for k in 1..frames.len() {
        let f = &frames[k];
        for s in f.samples_in(r0, r1) {
            for b in 0..f.num_beams {
                let i = s * f.num_beams + b;
                p.add(residuals[k - 1][i], residuals[k][i]);
            }
        }
    }
    p.corr()
}

/// Histogram of u8 values over `[r0, r1)`: fraction of pixels per bin of `bin` counts.
pub fn histogram(frames: &[PolarView<'_>], r0: f64, r1: f64, bin: usize) -> Vec<f64> {
    let bin = bin.max(1);
    let mut h = vec![0usize; 256_usize.div_ceil(bin)];
    let mut n = 0usize;
    for f in frames {
        for s in f.samples_in(r0, r1) {
            for b in 0..f.num_beams {
                h[f.at(b, s) as usize / bin] += 1;
                n += 1;
            }
        }
    }
    h.iter().map(|&c| c as f64 / n.max(1) as f64).collect()
}

/// Histogram of residuals over `[r0, r1)` in bins of `bin` counts from `-half` to `+half`
/// (values outside go to the end bins): fraction of pixels per bin.
pub fn residual_histogram(
    frames: &[PolarView<'_>],
    r0: f64,
    r1: f64,
    bin: f64,
    half: f64,
) -> Vec<f64> {
    let nbins = ((2.0 * half / bin).ceil() as usize).max(1);
    let mut h = vec![0usize; nbins];
    let mut n = 0usize;
    for f in frames {
        let resid = f.residuals();
        for s in f.samples_in(r0, r1) {
            for b in 0..f.num_beams {
                let r = resid[s * f.num_beams + b];
                let k = ((r + half) / bin).floor().clamp(0.0, (nbins - 1) as f64) as usize;
                h[k] += 1;
                n += 1;
            }
        }
    }
    h.iter().map(|&c| c as f64 / n.max(1) as f64).collect()
}

#[derive(Default)]
struct Moments {
    n: usize,
    s1: f64,
    s2: f64,
    s3: f64,
}

impl Moments {
    fn add(&mut self, v: f64) {
        self.n += 1;
        self.s1 += v;
        self.s2 += v * v;
        self.s3 += v * v * v;
    }
    fn mean(&self) -> f64 {
        self.s1 / self.n.max(1) as f64
    }
    fn var(&self) -> f64 {
        (self.s2 / self.n.max(1) as f64 - self.mean().powi(2)).max(0.0)
    }
    fn std(&self) -> f64 {
        self.var().sqrt()
    }
    fn skew(&self) -> f64 {
        let n = self.n.max(1) as f64;
        let m = self.mean();
        let sd = self.std();
        if sd <= 0.0 {
            return 0.0;
        }
        (self.s3 / n - 3.0 * m * self.s2 / n + 2.0 * m.powi(3)) / sd.powi(3)
    }
}

#[derive(Default)]
struct Pairs {
    a: Moments,
    b: Moments,
    sab: f64,
}

impl Pairs {
    fn add(&mut self, x: f64, y: f64) {
        self.a.add(x);
        self.b.add(y);
        self.sab += x * y;
    }
    fn corr(&self) -> f64 {
        let n = self.a.n.max(1) as f64;
        let cov = self.sab / n - self.a.mean() * self.b.mean();
        let d = self.a.std() * self.b.std();
        if d > 0.0 {
            cov / d
        } else {
            0.0
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_chacha::ChaCha8Rng;

    fn view(samples: &[u8], nb: usize, ns: usize) -> PolarView<'_> {
        PolarView {
            samples,
            num_beams: nb,
            num_samples: ns,
            range_start_m: 1.0,
            range_end_m: 2.0,
        }
    }

    #[test]
    fn constant_frame_has_no_spread() {
        let data = vec![100u8; 16 * 200];
        let v = view(&data, 16, 200);
        let b = band_stats(&[v], &[(1.0, 2.0)]);
        assert_eq!(b[0].pixels, 16 * 200);
        assert!((b[0].mean - 100.0).abs() < 1e-9);
        assert!(b[0].std < 1e-6 && b[0].residual_std < 1e-6 && b[0].linear_contrast < 1e-6);
        let h = histogram(&[v], 1.0, 2.0, 10);
        assert!((h[10] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn white_noise_statistics() {
        let (nb, ns) = (32, 400);
        let mut rng = ChaCha8Rng::seed_from_u64(2);
        let data: Vec<u8> = (0..nb * ns).map(|_| rng.gen_range(80..=120)).collect();
        let v = view(&data, nb, ns);
        let b = &band_stats(&[v], &[(1.2, 1.8)])[0];
        // Uniform on 80..=120: std = sqrt((41^2 - 1) / 12) = 11.83.
        assert!((b.std - 11.83).abs() < 0.3, "{}", b.std);
        assert!((b.residual_std - 11.83).abs() < 0.4, "{}", b.residual_std);
        assert!(b.lag1_range.abs() < 0.05 && b.lag1_beam.abs() < 0.05);
        assert!(b.residual_skew.abs() < 0.1);
        // Correlated along range: each value repeated twice -> lag-1 correlation ~0.5.
        let data2: Vec<u8> = (0..nb * ns)
            .map(|i| data[((i / nb) / 2 * 2) * nb + i % nb])
            .collect();
        let b2 = &band_stats(&[view(&data2, nb, ns)], &[(1.2, 1.8)])[0];
        assert!((b2.lag1_range - 0.5).abs() < 0.06, "{}", b2.lag1_range);
        // Two independent frames are uncorrelated; a frame with itself fully.
        let other: Vec<u8> = (0..nb * ns).map(|_| rng.gen_range(80..=120)).collect();
        let c = frame_to_frame_correlation(&[v, view(&other, nb, ns)], 1.2, 1.8);
        assert!(c.abs() < 0.05, "{c}");
        assert!((frame_to_frame_correlation(&[v, v], 1.2, 1.8) - 1.0).abs() < 1e-9);
    }

    #[test]
    fn residual_histogram_sums_to_one() {
        let (nb, ns) = (8, 300);
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let data: Vec<u8> = (0..nb * ns).map(|_| rng.gen_range(0..=255)).collect();
        let h = residual_histogram(&[view(&data, nb, ns)], 1.0, 2.0, 4.0, 40.0);
        assert_eq!(h.len(), 20);
        assert!((h.iter().sum::<f64>() - 1.0).abs() < 1e-9);
    }
}
