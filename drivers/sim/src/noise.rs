//! Sonar noise model of the simulated FLS, and fast table-driven random variates for it.
//!
//! What a pixel holds (linear intensity, before the log compression of [`crate::fls`]):
//!
//! ```text
//! I(b, s) = G(b, r) * X(b, s) * S(b, s)  +  N(r) * E(b, s)
//! ```
//! - `X`: the clean, ray-cast return with beam cross-talk (leakage into neighbour beams and a
//!   weak arc across the whole fan at the same range, see [`NoiseConfig::crosstalk_db`]);
//! - `G`: gain: TVG, the across-fan taper and a fixed per-beam ripple (lens/element spread);
//! - `S`: multiplicative speckle, unit mean: Gamma(L)/L (fully developed speckle for L = 1,
//!   averaged over L independent looks otherwise) times a log-normal pixel jitter
//!   (unresolved scatterer texture), then a short moving average along range and across beams
//!   that correlates neighbouring pixels (lag-1 correlations as in the real recording);
//! - `N E`: additive electronic noise, exponential intensity (Rayleigh amplitude) of mean
//!   `N(r)` = the noise floor amplified by the TVG.
//!
//! Every random draw comes from the caller's seeded RNG; the variates use inverse-CDF tables
//! built once per configuration, so a frame costs about two `u32` draws per pixel.

use rand::RngCore;
use serde::{Deserialize, Serialize};

/// Parameters of the noise model. Defaults are tuned against the real ARIS recording
/// `../shared/data/aris/sample.aris` (see `drivers/sim/README.md`, "Real vs simulated").
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct NoiseConfig {
    /// Number of independent looks L of the Gamma speckle (1 = fully developed, exponential
    /// intensity). Allowed 0.5..=64.
    pub speckle_looks: f64,
    /// Standard deviation of the log-normal pixel jitter, dB. Allowed 0..=10.
    pub pixel_jitter_db: f64,
    /// Moving-average weight of the previous range sample, 0..<1 (0 = independent samples).
    pub range_correlation: f64,
    /// Moving-average weight of the neighbouring beam, 0..<1.
    pub beam_correlation: f64,
    /// Mean electronic noise at 1 m range, in image dB (TVG applied on top). Allowed 0..=80.
    pub noise_floor_db: f64,
    /// Standard deviation of the fixed per-beam gain offsets, dB. Allowed 0..=6.
    pub beam_gain_ripple_db: f64,
    /// Gain loss at the outermost beams (quadratic in bearing), dB. Allowed 0..=20.
    pub fan_edge_loss_db: f64,
    /// Power leaked into the beams at distance 1, 2, 3 from the true beam, dB (negative;
    /// -200 switches a term off). Allowed -200..=0.
    pub crosstalk_db: [f64; 3],
    /// Power leaked from the sum over all beams of a range sample into every beam of that
    /// sample (arcs across the fan from strong targets), dB. Allowed -200..=0.
    pub arc_db: f64,
    /// Standard deviation of the per-link, per-frame variation of specular glints, dB
    /// (small vehicle motions change which facets face the sonar). Allowed 0..=20.
    pub glint_flicker_db: f64,
    /// Probability per link and frame of a strong specular flash. Allowed 0..=1.
    pub flash_probability: f64,
    /// Extra gain of the specular return of a flashing link, dB. Allowed 0..=40.
    pub flash_gain_db: f64,
    /// Mean number of transient point scatterers (particles, bubbles, small fish) per frame.
    /// Allowed 0..=100.
    pub particles_per_frame: f64,
    /// Mean return level of a particle, image dB at the sonar's gain. Allowed 0..=80.
    pub particle_level_db: f64,
}

impl Default for NoiseConfig {
    fn default() -> Self {
        NoiseConfig {
            speckle_looks: 1.2,
            pixel_jitter_db: 1.0,
            range_correlation: 0.08,
            beam_correlation: 0.01,
            noise_floor_db: 2.0,
            beam_gain_ripple_db: 0.7,
            fan_edge_loss_db: 4.0,
            crosstalk_db: [-17.0, -24.0, -30.0],
            arc_db: -46.0,
            glint_flicker_db: 3.0,
            flash_probability: 0.02,
            flash_gain_db: 12.0,
            particles_per_frame: 3.0,
            particle_level_db: 45.0,
        }
    }
}

/// A configuration value outside its allowed range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field} = {value}: allowed {allowed}")]
pub struct RangeError {
    /// Dotted field path, e.g. `noise.speckle_looks`.
    pub field: String,
    pub value: String,
    pub allowed: String,
}

/// Checks `value` in `lo..=hi` (finite); `prefix.field` names it in the error.
pub(crate) fn check_range(
    errors: &mut Vec<RangeError>,
    prefix: &str,
    field: &str,
    value: f64,
    lo: f64,
    hi: f64,
    unit: &str,
) {
    if !(value.is_finite() && value >= lo && value <= hi) {
        errors.push(RangeError {
            field: format!("{prefix}{field}"),
            value: format!("{value}"),
            allowed: format!("{lo}..={hi}{unit}"),
        });
    }
}

impl NoiseConfig {
    /// Every out-of-range field, with its allowed range.
    pub fn check(&self, prefix: &str) -> Vec<RangeError> {
        let mut e = Vec::new();
        let p = prefix;
        check_range(
            &mut e,
            p,
            "speckle_looks",
            self.speckle_looks,
            0.5,
            64.0,
            "",
        );
        check_range(
            &mut e,
            p,
            "pixel_jitter_db",
            self.pixel_jitter_db,
            0.0,
            10.0,
            " dB",
        );
        check_range(
            &mut e,
            p,
            "range_correlation",
            self.range_correlation,
            0.0,
            0.95,
            "",
        );
        check_range(
            &mut e,
            p,
            "beam_correlation",
            self.beam_correlation,
            0.0,
            0.95,
            "",
        );
        check_range(
            &mut e,
            p,
            "noise_floor_db",
            self.noise_floor_db,
            0.0,
            80.0,
            " dB",
        );
        check_range(
            &mut e,
            p,
            "beam_gain_ripple_db",
            self.beam_gain_ripple_db,
            0.0,
            6.0,
            " dB",
        );
        check_range(
            &mut e,
            p,
            "fan_edge_loss_db",
            self.fan_edge_loss_db,
            0.0,
            20.0,
            " dB",
        );
        for (i, v) in self.crosstalk_db.iter().enumerate() {
            check_range(
                &mut e,
                p,
                &format!("crosstalk_db[{i}]"),
                *v,
                -200.0,
                0.0,
                " dB",
            );
        }
        check_range(&mut e, p, "arc_db", self.arc_db, -200.0, 0.0, " dB");
        check_range(
            &mut e,
            p,
            "glint_flicker_db",
            self.glint_flicker_db,
            0.0,
            20.0,
            " dB",
        );
        check_range(
            &mut e,
            p,
            "flash_probability",
            self.flash_probability,
            0.0,
            1.0,
            "",
        );
        check_range(
            &mut e,
            p,
            "flash_gain_db",
            self.flash_gain_db,
            0.0,
            40.0,
            " dB",
        );
        check_range(
            &mut e,
            p,
            "particles_per_frame",
            self.particles_per_frame,
            0.0,
            100.0,
            "",
        );
        check_range(
            &mut e,
            p,
            "particle_level_db",
            self.particle_level_db,
            0.0,
            80.0,
            " dB",
        );
        e
    }
}

/// Number of entries of an inverse-CDF table (a power of two: indexed by the top bits of a
/// `u32`).
const TABLE_BITS: u32 = 12;
const TABLE_LEN: usize = 1 << TABLE_BITS;

/// Inverse-CDF table of a positive random variable: `value(u)` for a uniform `u32` is a draw.
#[derive(Debug, Clone)]
pub struct QuantileTable {
    /// Quantiles at probabilities `(i + 0.5) / TABLE_LEN`, plus one repeated last entry.
    q: Vec<f32>,
}

impl QuantileTable {
    /// Table of `exp(g)` where `g` has the (unnormalised) density `pdf` sampled on the grid
    /// `g0 + k * dg`, `k < n`. The result is rescaled to unit mean.
    fn from_log_density(g0: f64, dg: f64, pdf: &[f64]) -> QuantileTable {
        // Cumulative distribution at the grid points (trapezoid rule).
        let mut cdf = vec![0.0; pdf.len()];
        for k in 1..pdf.len() {
            cdf[k] = cdf[k - 1] + 0.5 * (pdf[k] + pdf[k - 1]) * dg;
        }
        let total = cdf[pdf.len() - 1].max(f64::MIN_POSITIVE);
        let mut q = Vec::with_capacity(TABLE_LEN + 1);
        let mut k = 1;
        for i in 0..TABLE_LEN {
            let p = (i as f64 + 0.5) / TABLE_LEN as f64 * total;
            while k < pdf.len() - 1 && cdf[k] < p {
                k += 1;
            }
            let (c0, c1) = (cdf[k - 1], cdf[k]);
            let f = if c1 > c0 {
                ((p - c0) / (c1 - c0)).clamp(0.0, 1.0)
            } else {
                0.5
            };
            let g = g0 + (k as f64 - 1.0 + f) * dg;
            q.push(g.exp());
        }
        let mean = q.iter().sum::<f64>() / TABLE_LEN as f64;
        let mut q: Vec<f32> = q.iter().map(|v| (v / mean) as f32).collect();
        q.push(q[TABLE_LEN - 1]);
        QuantileTable { q }
    }

    /// Unit-mean Gamma(looks)/looks speckle times a log-normal jitter of `jitter_db` (dB std).
    pub fn speckle(looks: f64, jitter_db: f64) -> QuantileTable {
        let sigma = jitter_db * std::f64::consts::LN_10 / 10.0;
        let dg = 0.01;
        let g0 = -24.0;
        let n = ((6.0 - g0) / dg) as usize;
        // Density of g = ln(Gamma(L)/L): exp(L g - L e^g) (up to a constant).
        let log_gamma: Vec<f64> = (0..n)
            .map(|k| {
                let g = g0 + k as f64 * dg;
                (looks * g - looks * g.exp()).exp()
            })
            .collect();
        let pdf = if sigma > 1e-6 {
            let half = (5.0 * sigma / dg).ceil() as usize;
            let kernel: Vec<f64> = (0..=2 * half)
                .map(|j| {
                    let x = (j as f64 - half as f64) * dg;
                    (-0.5 * (x / sigma).powi(2)).exp()
                })
                .collect();
            (0..n)
                .map(|k| {
                    let mut acc = 0.0;
                    for (j, w) in kernel.iter().enumerate() {
                        let idx = k as isize + j as isize - half as isize;
                        if idx >= 0 && (idx as usize) < n {
                            acc += w * log_gamma[idx as usize];
                        }
                    }
                    acc
                })
                .collect()
        } else {
            log_gamma
        };
        QuantileTable::from_log_density(g0, dg, &pdf)
    }

    /// Unit-mean exponential variable (intensity of Rayleigh-distributed noise).
    pub fn exponential() -> QuantileTable {
        QuantileTable::speckle(1.0, 0.0)
    }

    /// The draw for the uniform `u`.
    #[inline]
    pub fn value(&self, u: u32) -> f32 {
        let i = (u >> (32 - TABLE_BITS)) as usize;
        let f = (u & ((1 << (32 - TABLE_BITS)) - 1)) as f32
            * (1.0 / (1u32 << (32 - TABLE_BITS)) as f32);
        let a = self.q[i];
        a + (self.q[i + 1] - a) * (f - 0.5).max(0.0)
            + (a - self.q[i.saturating_sub(1)]) * (f - 0.5).min(0.0)
    }

    /// Mean of the table (1 by construction, up to the interpolation).
    pub fn mean(&self) -> f64 {
        self.q[..TABLE_LEN].iter().map(|&v| v as f64).sum::<f64>() / TABLE_LEN as f64
    }
}

/// Two uniform `u32` from one `u64` draw.
#[inline]
pub fn two_u32<R: RngCore + ?Sized>(rng: &mut R) -> (u32, u32) {
    let v = rng.next_u64();
    (v as u32, (v >> 32) as u32)
}

/// Uniform in [0, 1).
#[inline]
pub fn uniform<R: RngCore + ?Sized>(rng: &mut R) -> f64 {
    (rng.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
}

/// Standard normal draw (Box-Muller; used a few times per frame only).
pub fn normal<R: RngCore + ?Sized>(rng: &mut R) -> f64 {
    let u1 = uniform(rng).max(1e-300);
    let u2 = uniform(rng);
    (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

/// Poisson draw with mean `lambda` (Knuth; `lambda` is small here).
pub fn poisson<R: RngCore + ?Sized>(rng: &mut R, lambda: f64) -> usize {
    if lambda <= 0.0 {
        return 0;
    }
    let limit = (-lambda.min(100.0)).exp();
    let mut k = 0;
    let mut p = uniform(rng);
    while p > limit && k < 1000 {
        k += 1;
        p *= uniform(rng);
    }
    k
}

/// Fixed, deterministic gain offset of beam `i` in dB (a property of the simulated lens, the
/// same in every run): a hashed standard normal times `std_db`.
pub fn beam_ripple_db(i: usize, std_db: f64) -> f64 {
    let mut z = (i as u64)
        .wrapping_add(0x5e_ed0f_1e75)
        .wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let mut next = || {
        z = z.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut x = z;
        x = (x ^ (x >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        x = (x ^ (x >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((x ^ (x >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    };
    let u1 = next().max(1e-12);
    let u2 = next();
    std_db * (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    fn moments(t: &QuantileTable, n: usize) -> (f64, f64, f64) {
        let mut rng = ChaCha8Rng::seed_from_u64(1);
        let xs: Vec<f64> = (0..n).map(|_| t.value(rng.next_u32()) as f64).collect();
        let m = xs.iter().sum::<f64>() / n as f64;
        let v = xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / n as f64;
        let db: Vec<f64> = xs.iter().map(|x| 10.0 * x.max(1e-30).log10()).collect();
        let mdb = db.iter().sum::<f64>() / n as f64;
        let sdb = (db.iter().map(|x| (x - mdb).powi(2)).sum::<f64>() / n as f64).sqrt();
        (m, v, sdb)
    }

    #[test]
    fn exponential_table_has_unit_mean_and_variance() {
        let (m, v, sdb) = moments(&QuantileTable::exponential(), 200_000);
        assert!((m - 1.0).abs() < 0.01, "mean {m}");
        assert!((v - 1.0).abs() < 0.04, "variance {v}");
        // 10 log10 of an exponential variable has a standard deviation of 5.57 dB.
        assert!((sdb - 5.57).abs() < 0.1, "log std {sdb}");
    }

    #[test]
    fn gamma_table_variance_is_one_over_looks() {
        for looks in [1.5, 2.0, 4.0] {
            let (m, v, _) = moments(&QuantileTable::speckle(looks, 0.0), 200_000);
            assert!((m - 1.0).abs() < 0.01, "L={looks} mean {m}");
            assert!((v - 1.0 / looks).abs() < 0.03, "L={looks} variance {v}");
        }
    }

    #[test]
    fn jitter_adds_log_variance() {
        let (_, _, s0) = moments(&QuantileTable::speckle(4.0, 0.0), 100_000);
        let (m, _, s1) = moments(&QuantileTable::speckle(4.0, 3.0), 100_000);
        assert!((m - 1.0).abs() < 0.01);
        let expect = (s0 * s0 + 9.0).sqrt();
        assert!((s1 - expect).abs() < 0.1, "{s1} vs {expect}");
    }

    #[test]
    fn defaults_are_valid_and_bad_values_are_named() {
        assert!(NoiseConfig::default().check("noise.").is_empty());
        let c = NoiseConfig {
            speckle_looks: 0.0,
            arc_db: 3.0,
            ..NoiseConfig::default()
        };
        let e = c.check("noise.");
        assert_eq!(e.len(), 2);
        assert_eq!(
            e[0].to_string(),
            "noise.speckle_looks = 0: allowed 0.5..=64"
        );
        assert_eq!(e[1].to_string(), "noise.arc_db = 3: allowed -200..=0 dB");
    }

    #[test]
    fn beam_ripple_is_fixed_and_spread() {
        let a: Vec<f64> = (0..128).map(|i| beam_ripple_db(i, 1.0)).collect();
        let b: Vec<f64> = (0..128).map(|i| beam_ripple_db(i, 1.0)).collect();
        assert_eq!(a, b);
        let m = a.iter().sum::<f64>() / 128.0;
        let s = (a.iter().map(|x| (x - m).powi(2)).sum::<f64>() / 128.0).sqrt();
        assert!(m.abs() < 0.3 && (0.7..1.3).contains(&s), "mean {m} std {s}");
    }

    #[test]
    fn poisson_mean() {
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let n = 20_000;
        let m = (0..n).map(|_| poisson(&mut rng, 3.0)).sum::<usize>() as f64 / n as f64;
        assert!((m - 3.0).abs() < 0.06, "{m}");
    }
}
