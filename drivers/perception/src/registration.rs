//! Fourier-based registration of consecutive Cartesian FLS frames (paper section 2.1,
//! "Image enhancement", after Hurtós et al. 2015): rotation from the polar-resampled
//! magnitude spectra, translation by phase correlation, on frames apodised with a smooth fan
//! mask so the fan's edges do not dominate.
//!
//! Motion model ([`Motion2`]): a rigid motion of the sonar in its own fan plane. Rotation is
//! about the sonar origin; scale is fixed (same range resolution), so no log-polar is needed.
//!
//! Steps for a pair (previous, current):
//! 1. Each frame is prepared once ([`Registrar::prepare`]): its window-weighted mean is
//!    removed, it is multiplied by the apodised fan window (raised cosine over `taper_m`), and
//!    split by range into a far and a near band (cross-faded over `split_taper_m`); each band is
//!    Fourier transformed (real FFT, 3-smooth padded sizes). From the band power spectra the
//!    *rotation signature* is sampled on rings x angles (`angle_bins` over 180 deg, `ring_min ..
//!    ring_max` cycles/pixel), log-compressed, high-passed along the angle (removes the
//!    sensor-fixed anisotropy: beam pattern, window) and normalised per ring.
//! 2. Rotation, coarse: circular cross-correlation of the two signatures along the angle (a
//!    rotation of the image is a shift of its magnitude spectrum along the angle, whatever the
//!    translation), searched over +-`max_rotation_rad` (or around the prediction), parabolic
//!    sub-bin refinement. This estimate is biased towards 0 by what is fixed to the sensor (a
//!    few hundredths to a tenth of a degree), hence:
//! 3. Two-band rounds: the previous frame is rotated by the current estimate about the sonar
//!    origin; each band is phase-correlated with the current frame's band (normalised
//!    cross-power spectrum times a Gaussian of `peak_sigma_px`, so the peak has a known
//!    Gaussian shape, and a low cut at `lowcut_cycles_px` against smooth sensor-fixed
//!    patterns), the peak refined by a 3-point Gaussian fit per axis. A residual rotation `d`
//!    about the origin moves the far band sideways relative to the near one (`u_b = t' + d (-c_y,
//!    c_x)` at the band centroids `c_b`): least squares on the four shift components give the
//!    translation and `d`. One round at half resolution (`coarse_round`) refines the rotation,
//!    the final round gives the result — at half resolution by default, at full resolution
//!    with [`RegistrationConfig::accurate`].
//! 4. Quality: the normalised peak height (1 = identical shifted images) and the
//!    peak-to-sidelobe ratio (PSR) of the bands used. When weak, when the frame has no texture
//!    (`min_texture_std`), or when far from the navigation-predicted motion, the prediction is
//!    used instead ([`MotionSource::Predicted`]), or no motion ([`MotionSource::Unavailable`]).
//!
//! Accuracy on the synthetic 128 x 500 fan (5 mm pixels, tests below): worst 0.07 px at the fan
//! centre and 0.02 deg (default), 0.05 px / 0.02 deg (accurate). Cost per new frame (release,
//! one thread): about 1.7 ms (default) / 4 ms (accurate); see `benches/registration.rs`.

use catena_bus::msg::FlsFrameHeader;
use nalgebra::{Isometry3, Rotation3, Translation3, UnitQuaternion, Vector3};
use rustfft::num_complex::Complex32;

use crate::fft::{Fft2, FftError, Spectrum};
use crate::polar::{CartesianGrid, Image, PolarToCartesian};

/// Errors of the registration (sizes only: weak or degenerate images are not errors, they
/// give a weak quality and the fallback).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum RegistrationError {
    /// An image does not have the grid's size.
    #[error("image of {rows}x{cols} pixels given to a registrar for {grid_rows}x{grid_cols}")]
    SizeMismatch {
        rows: usize,
        cols: usize,
        grid_rows: usize,
        grid_cols: usize,
    },
    /// A configuration value is out of its range.
    #[error("registration config: {0}")]
    BadConfig(String),
    #[error(transparent)]
    Fft(#[from] FftError),
}

/// Rigid motion between two frames: the pose of the NEW frame's sonar in the OLD frame's
/// sonar coordinates (fan plane, x forward, y starboard, m; rotation about the sonar origin,
/// rad, positive = yaw to starboard). A point seen at `p_new` in the new frame is at
/// `p_old = R(dtheta) p_new + (dx, dy)` in the old one.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct Motion2 {
    pub dx_m: f64,
    pub dy_m: f64,
    pub dtheta_rad: f64,
}

impl Motion2 {
    /// No motion.
    pub const IDENTITY: Motion2 = Motion2 {
        dx_m: 0.0,
        dy_m: 0.0,
        dtheta_rad: 0.0,
    };

    pub fn new(dx_m: f64, dy_m: f64, dtheta_rad: f64) -> Motion2 {
        Motion2 {
            dx_m,
            dy_m,
            dtheta_rad,
        }
    }

    /// `p_old = R p_new + t`.
    #[inline]
    pub fn new_to_old(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let (s, c) = self.dtheta_rad.sin_cos();
        (c * x_m - s * y_m + self.dx_m, s * x_m + c * y_m + self.dy_m)
    }

    /// `p_new = R^T (p_old - t)`.
    #[inline]
    pub fn old_to_new(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        let (s, c) = self.dtheta_rad.sin_cos();
        let (x, y) = (x_m - self.dx_m, y_m - self.dy_m);
        (c * x + s * y, -s * x + c * y)
    }

    /// The motion the other way round (pose of the old frame in the new one).
    pub fn inverse(&self) -> Motion2 {
        let (x, y) = self.old_to_new(0.0, 0.0);
        Motion2::new(x, y, -self.dtheta_rad)
    }

    /// Composition: `self` = pose of frame k-1 in frame k-2, `next` = pose of frame k in
    /// frame k-1; the result is the pose of frame k in frame k-2.
    pub fn then(&self, next: &Motion2) -> Motion2 {
        let (x, y) = self.new_to_old(next.dx_m, next.dy_m);
        Motion2::new(x, y, wrap_angle(self.dtheta_rad + next.dtheta_rad))
    }

    /// Whether every field is finite.
    pub fn is_finite(&self) -> bool {
        self.dx_m.is_finite() && self.dy_m.is_finite() && self.dtheta_rad.is_finite()
    }
}

fn wrap_angle(a: f64) -> f64 {
    let t = std::f64::consts::TAU;
    let mut w = a % t;
    if w > std::f64::consts::PI {
        w -= t;
    } else if w < -std::f64::consts::PI {
        w += t;
    }
    w
}

/// Pose of the sonar in the world (NED) at ping time from the frame's navigation estimate and
/// mounting, or `None` when the navigation was not valid or not finite.
pub fn sonar_pose_world(h: &FlsFrameHeader) -> Option<Isometry3<f64>> {
    if h.nav_valid != 1 {
        return None;
    }
    let vals = h
        .nav_position_ned_m
        .iter()
        .chain(&h.nav_orientation_rad)
        .chain(&h.mounting.position_body_m)
        .chain(&h.mounting.orientation_rad);
    if vals.clone().any(|v| !v.is_finite()) {
        return None;
    }
    let [r, p, y] = h.nav_orientation_rad;
    let body = Isometry3::from_parts(
        Translation3::from(Vector3::from(h.nav_position_ned_m)),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(r, p, y)),
    );
    // Mounting convention of the bus: positive pitch tilts the sonar DOWN, i.e. body->sonar =
    // Rz(yaw) Ry(-pitch) Rx(roll) (the opposite of the aerospace nose-up pitch used for the
    // vehicle attitude).
    let [mr, mp, my] = h.mounting.orientation_rad;
    let mount = Isometry3::from_parts(
        Translation3::from(Vector3::from(h.mounting.position_body_m)),
        UnitQuaternion::from_rotation_matrix(&Rotation3::from_euler_angles(mr, -mp, my)),
    );
    Some(body * mount)
}

/// The motion between two frames predicted from their navigation estimates: the relative sonar
/// pose, expressed in the previous sonar frame and projected onto its fan plane (x, y and the
/// rotation about the sonar's z axis). `None` when either frame has no valid navigation.
pub fn predict_motion(prev: &FlsFrameHeader, cur: &FlsFrameHeader) -> Option<Motion2> {
    let a = sonar_pose_world(prev)?;
    let b = sonar_pose_world(cur)?;
    let rel = a.inverse() * b;
    let t = rel.translation.vector;
    let m = rel.rotation.to_rotation_matrix();
    let dtheta = m[(1, 0)].atan2(m[(0, 0)]);
    let out = Motion2::new(t.x, t.y, dtheta);
    out.is_finite().then_some(out)
}

/// Registration parameters (defaults suit 5 mm pixels and consecutive frames at 1-15 fps).
#[derive(Debug, Clone, PartialEq)]
pub struct RegistrationConfig {
    /// Width of the raised-cosine taper inside the fan edges, m.
    pub taper_m: f64,
    /// Half-width of the cross-fade between the far and the near band, m.
    pub split_taper_m: f64,
    /// Run one two-band round at half resolution (2x2 reduced images) before the final
    /// round: refines the spectral rotation cheaply so that the final round is not smeared by
    /// the residual rotation.
    pub coarse_round: bool,
    /// Final round at full resolution (true: best accuracy, [`RegistrationConfig::accurate`])
    /// or at half resolution (false, the default: about 2.5x cheaper per frame, errors about
    /// 1.3x larger in pixels — 0.07 px worst on the synthetic 5 mm fan, a fraction of a
    /// millimetre, ample for enhancement and grouping).
    pub full_resolution: bool,
    /// Extra final-level two-band rounds after the first (each: one warp, two band FFTs and
    /// two inverse FFTs).
    pub refine_iterations: usize,
    /// Estimate the rotation (false: translation only, rotation taken from the prediction or 0).
    pub estimate_rotation: bool,
    /// Largest rotation searched between two frames without a prediction, rad.
    pub max_rotation_rad: f64,
    /// Largest translation searched without a prediction, m.
    pub max_shift_m: f64,
    /// Angle bins of the rotation signature over 180 deg.
    pub angle_bins: usize,
    /// Rings of the rotation signature.
    pub rings: usize,
    /// Frequency band of the rotation signature, cycles per pixel.
    pub ring_min: f64,
    pub ring_max: f64,
    /// Width of the angular high-pass of the signature (moving average removed), rad.
    pub angle_highpass_rad: f64,
    /// Standard deviation of the Gaussian peak shape imposed on the phase correlation, px
    /// (a low-pass: it also suppresses the beam-interpolation pattern of the far range).
    pub peak_sigma_px: f64,
    /// Low-frequency cut of the phase correlation, cycles/pixel: weights are multiplied by
    /// `1 - exp(-f^2 / (2 lowcut^2))`, which removes the smooth sensor-fixed intensity pattern
    /// (range gain, beam pattern) that would pull the estimate towards no motion. 0 = off.
    pub lowcut_cycles_px: f64,
    /// Minimum standard deviation of the intensities inside the fan window (raw sample units)
    /// for a frame to be registered at all: blank, saturated or flat frames have no texture
    /// (their phase correlation would only match rounding residue of the window shape).
    pub min_texture_std: f64,
    /// Minimum peak-to-sidelobe ratio for the image estimate to be trusted.
    pub min_psr: f64,
    /// Minimum normalised peak height (0..1) for the image estimate to be trusted.
    pub min_peak: f64,
    /// Largest disagreement with the predicted translation accepted, m.
    pub max_deviation_m: f64,
    /// Largest disagreement with the predicted rotation accepted, rad.
    pub max_deviation_rad: f64,
}

impl Default for RegistrationConfig {
    fn default() -> Self {
        RegistrationConfig {
            taper_m: 0.06,
            split_taper_m: 0.1,
            coarse_round: true,
            full_resolution: false,
            refine_iterations: 0,
            estimate_rotation: true,
            max_rotation_rad: 8f64.to_radians(),
            max_shift_m: 0.3,
            angle_bins: 360,
            rings: 48,
            ring_min: 0.04,
            ring_max: 0.3,
            angle_highpass_rad: 10f64.to_radians(),
            peak_sigma_px: 1.5,
            lowcut_cycles_px: 0.02,
            min_texture_std: 0.5,
            min_psr: 10.0,
            min_peak: 0.02,
            max_deviation_m: 0.1,
            max_deviation_rad: 3f64.to_radians(),
        }
    }
}

impl RegistrationConfig {
    /// The cheaper preset, identical to the default: both two-band rounds at half resolution.
    pub fn fast() -> RegistrationConfig {
        RegistrationConfig::default()
    }

    /// The accurate preset: the final two-band round at full resolution (about 2.5x the cost
    /// per frame; on the synthetic tests 0.05 px / 0.02 deg worst instead of 0.07 px /
    /// 0.02 deg).
    pub fn accurate() -> RegistrationConfig {
        RegistrationConfig {
            full_resolution: true,
            ..RegistrationConfig::default()
        }
    }

    fn check(&self) -> Result<(), RegistrationError> {
        let bad = |s: &str| Err(RegistrationError::BadConfig(s.to_string()));
        let pos = |v: f64| v.is_finite() && v > 0.0;
        if !pos(self.taper_m) || !pos(self.split_taper_m) {
            return bad("taper_m and split_taper_m must be > 0");
        }
        if !pos(self.max_rotation_rad) || self.max_rotation_rad > 0.5 {
            return bad("max_rotation_rad must be in (0, 0.5]");
        }
        if !pos(self.max_shift_m) {
            return bad("max_shift_m must be > 0");
        }
        if self.angle_bins < 16 || self.rings < 2 {
            return bad("need angle_bins >= 16 and rings >= 2");
        }
        if !(self.ring_min > 0.0 && self.ring_max > self.ring_min && self.ring_max < 0.49) {
            return bad("need 0 < ring_min < ring_max < 0.49 cycles/pixel");
        }
        if !pos(self.angle_highpass_rad) || !pos(self.peak_sigma_px) {
            return bad("angle_highpass_rad and peak_sigma_px must be > 0");
        }
        if !(self.lowcut_cycles_px.is_finite() && (0.0..0.2).contains(&self.lowcut_cycles_px)) {
            return bad("lowcut_cycles_px must be in [0, 0.2)");
        }
        if !(self.min_psr.is_finite() && self.min_peak.is_finite()) {
            return bad("min_psr and min_peak must be finite");
        }
        if !(self.min_texture_std.is_finite() && self.min_texture_std >= 0.0) {
            return bad("min_texture_std must be >= 0");
        }
        if !pos(self.max_deviation_m) || !pos(self.max_deviation_rad) {
            return bad("max_deviation_m and max_deviation_rad must be > 0");
        }
        Ok(())
    }
}

/// Where a [`Registration`]'s motion comes from.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionSource {
    /// The image estimate, strong and consistent with the prediction (if any).
    Image,
    /// The navigation prediction (image estimate weak or inconsistent).
    Predicted,
    /// Weak image estimate and no prediction: the motion is [`Motion2::IDENTITY`].
    Unavailable,
}

/// Quality figures of an image estimate.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct RegistrationQuality {
    /// Phase-correlation peak height normalised so that identical (shifted) images give 1.
    pub peak: f64,
    /// Peak-to-sidelobe ratio of the phase correlation: (peak - mean) / std outside the peak.
    pub psr: f64,
    /// Normalised correlation of the rotation signatures at the estimated rotation (-1..1;
    /// 0 when the rotation was not estimated).
    pub rotation_peak: f64,
    /// Range bands whose phase correlation was strong: 2 = translation and rotation refined
    /// from both, 1 = translation from one band with the spectral rotation, 0 = weak.
    pub bands: u8,
}

/// Result of registering one frame pair.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Registration {
    /// The motion to use (see `source`).
    pub motion: Motion2,
    pub source: MotionSource,
    /// What the images alone gave, whatever `source` is.
    pub image_motion: Motion2,
    pub quality: RegistrationQuality,
}

/// One resolution level of a prepared frame.
#[derive(Debug, Clone)]
struct LevelFrame {
    /// Mean-removed, windowed image (level grid size).
    windowed: Vec<f32>,
    /// Spectra of the far and near bands of `windowed`.
    bands: [Spectrum; 2],
}

/// A frame ready for registration (computed once per frame, reused for two pairs).
#[derive(Debug, Clone)]
pub struct PreparedFrame {
    /// One per level of the registrar (see `Registrar::full` / `half`).
    levels: Vec<LevelFrame>,
    signature: Vec<f32>,
    /// Window-weighted standard deviation of the frame's intensities, raw sample units.
    texture_std: f64,
}

impl PreparedFrame {
    /// Window-weighted standard deviation of the frame's intensities (raw sample units): a
    /// measure of how much texture there is to register.
    pub fn texture_std(&self) -> f64 {
        self.texture_std
    }
}

/// One bilinear tap of the rotation signature into the half spectrum.
#[derive(Debug, Clone, Copy)]
struct SigTap {
    idx: [u32; 4],
    w: [f32; 4],
}

/// One of the two range bands used for phase correlation.
#[derive(Debug, Clone)]
struct Band {
    /// First image row of the band and number of rows.
    row0: usize,
    rows: usize,
    /// Split weight per band row (multiplies the windowed image), sums to 1 with the other band.
    split: Vec<f32>,
    /// Centroid of the band's squared window, sonar frame m.
    centroid_m: (f64, f64),
}

/// Per-band phase-correlation result.
#[derive(Debug, Clone, Copy, Default)]
struct BandShift {
    /// Shift of the band's content in metres (model `cur(q) = K(q + u)`).
    u_m: (f64, f64),
    peak: f64,
    psr: f64,
}

/// Result of one two-band round: translation `t'` in the rotated frame, residual rotation,
/// bands used and the per-band figures.
#[derive(Debug, Clone, Copy, Default)]
struct Round {
    t_m: (f64, f64),
    d_rad: f64,
    bands_used: u8,
    shifts: [BandShift; 2],
}

/// Phase-correlation machinery at one resolution.
#[derive(Debug)]
struct Level {
    grid: CartesianGrid,
    window: Image,
    window_sum: f64,
    bands: [Band; 2],
    fft: Fft2,
    /// Peak-shape (and low-cut) weight per stored spectrum bin.
    gauss: Vec<f32>,
    /// Correlation value of a perfect match (to normalise the peak to 1).
    gauss_norm: f32,
    // scratch
    band_img: Vec<f32>,
    warped: Vec<f32>,
    warped_bands: [Spectrum; 2],
    cross: Spectrum,
    corr: Vec<f32>,
}

impl Level {
    /// `base_res_m`: pixel size the config's frequencies refer to (the full-resolution grid).
    fn new(
        grid: &CartesianGrid,
        window: Image,
        cfg: &RegistrationConfig,
        base_res_m: f64,
    ) -> Result<Level, RegistrationError> {
        let split_half_px = cfg.split_taper_m / grid.resolution_m;
        let bands = make_bands(grid, &window, split_half_px);
        let band_rows = bands[0].rows.max(bands[1].rows);
        let fft = Fft2::for_image(band_rows, grid.cols)?;
        let (fr, fc) = (fft.rows(), fft.cols());
        // The peak shape is set in full-resolution pixels; a reduced level keeps at least one of
        // its own pixels (a narrower peak is poorly sampled by the 3-point fit).
        let ratio = grid.resolution_m / base_res_m;
        let sigma = (cfg.peak_sigma_px / ratio).max(1.0_f64.min(cfg.peak_sigma_px));
        let s2 = 2.0 * (std::f64::consts::PI * sigma).powi(2);
        // The low cut is a physical frequency: scale it to this level's pixels.
        let lc = cfg.lowcut_cycles_px * grid.resolution_m / base_res_m;
        let weight = |f2: f64| -> f64 {
            let lp = (-(s2) * f2).exp();
            if lc > 0.0 {
                lp * (1.0 - (-f2 / (2.0 * lc * lc)).exp())
            } else {
                lp
            }
        };
        let mut g = Spectrum::zeros(fr, fc);
        g.for_each_freq_mut(|fy, fx, v| {
            *v = Complex32::new(weight((fy * fy + fx * fx) as f64) as f32, 0.0);
        });
        let gauss: Vec<f32> = g.as_slice().iter().map(|v| v.re).collect();
        // Perfect match value: mean of the weights over the full (Hermitian) spectrum.
        let mut full = 0.0f64;
        for kr in 0..fr {
            for kc in 0..fc {
                let fy = crate::fft::signed_freq(kr, fr) as f64 / fr as f64;
                let fx = crate::fft::signed_freq(kc, fc) as f64 / fc as f64;
                full += weight(fy * fy + fx * fx);
            }
        }
        let window_sum: f64 = window.data.iter().map(|&w| w as f64).sum();
        Ok(Level {
            band_img: vec![0.0; band_rows * grid.cols],
            warped: vec![0.0; grid.rows * grid.cols],
            warped_bands: [Spectrum::zeros(fr, fc), Spectrum::zeros(fr, fc)],
            cross: Spectrum::zeros(fr, fc),
            corr: vec![0.0; fr * fc],
            gauss_norm: (full / (fr * fc) as f64) as f32,
            grid: *grid,
            window,
            window_sum,
            bands,
            fft,
            gauss,
        })
    }

    /// FFT of band `b` of a windowed level-size image into `out`.
    fn band_fft(
        &mut self,
        src: &[f32],
        b: usize,
        out: &mut Spectrum,
    ) -> Result<(), RegistrationError> {
        let cols = self.grid.cols;
        let band = &self.bands[b];
        let n = band.rows * cols;
        for (k, &s) in band.split.iter().enumerate() {
            let r = band.row0 + k;
            let dst = &mut self.band_img[k * cols..(k + 1) * cols];
            for (d, &v) in dst.iter_mut().zip(&src[r * cols..(r + 1) * cols]) {
                *d = v * s;
            }
        }
        let rows = band.rows;
        self.fft
            .forward_padded_into(&self.band_img[..n], rows, cols, out)?;
        Ok(())
    }

    /// Mean removal, windowing and band FFTs of one level image.
    fn prepare(&mut self, data: &[f32]) -> Result<LevelFrame, RegistrationError> {
        let mut acc = 0.0f64;
        for (&v, &w) in data.iter().zip(&self.window.data) {
            if v.is_finite() {
                acc += (v * w) as f64;
            }
        }
        let mean = if self.window_sum > 0.0 {
            (acc / self.window_sum) as f32
        } else {
            0.0
        };
        let windowed: Vec<f32> = data
            .iter()
            .zip(&self.window.data)
            .map(|(&v, &w)| if v.is_finite() { (v - mean) * w } else { 0.0 })
            .collect();
        let (fr, fc) = (self.fft.rows(), self.fft.cols());
        let mut bands = [Spectrum::zeros(fr, fc), Spectrum::zeros(fr, fc)];
        for (b, spec) in bands.iter_mut().enumerate() {
            self.band_fft(&windowed, b, spec)?;
        }
        Ok(LevelFrame { windowed, bands })
    }

    /// Phase correlation of one band against the (rotated) reference; the peak is searched
    /// within `half_m` of `center_m` (a band shift, metres).
    fn band_shift(
        &mut self,
        cur: &Spectrum,
        reference: &Spectrum,
        center_m: (f64, f64),
        half_m: f64,
    ) -> Result<BandShift, RegistrationError> {
        cur.multiply_conj_into(reference, &mut self.cross)?;
        // Normalised cross-power spectrum times the peak-shape weights (bins with no energy,
        // e.g. blank frames, stay 0).
        for (v, &g) in self.cross.as_mut_slice().iter_mut().zip(&self.gauss) {
            let n2 = v.norm_sqr();
            *v = if n2 > 1e-30 {
                *v * (g / n2.sqrt())
            } else {
                Complex32::new(0.0, 0.0)
            };
        }
        self.fft.inverse_into(&self.cross, &mut self.corr)?;
        // cur(p) = ref(p - s) in pixels; a band shift u (m, model cur(q) = K(q + u)) is the
        // pixel shift s = (u_x / res, -u_y / res).
        let res = self.grid.resolution_m;
        let (fr, fc) = (self.fft.rows() as isize, self.fft.cols() as isize);
        let half_px = (half_m / res).ceil() as isize;
        let hr = half_px.min(fr / 2 - 2).max(1);
        let hcl = half_px.min(fc / 2 - 2).max(1);
        let (cr, cc) = (
            (center_m.0 / res).round() as isize,
            (-center_m.1 / res).round() as isize,
        );
        let corr = &self.corr;
        let at = |r: isize, c: isize| -> f32 {
            corr[(r.rem_euclid(fr) * fc + c.rem_euclid(fc)) as usize]
        };
        let mut best = (cr, cc, f32::MIN);
        for r in cr - hr..=cr + hr {
            for c in cc - hcl..=cc + hcl {
                let v = at(r, c);
                if v > best.2 {
                    best = (r, c, v);
                }
            }
        }
        let (pr, pc, pv) = best;
        let dr = gauss_fit(at(pr - 1, pc), pv, at(pr + 1, pc));
        let dc = gauss_fit(at(pr, pc - 1), pv, at(pr, pc + 1));
        let (sr, sc) = (pr as f64 + dr, pc as f64 + dc);
        // PSR: statistics outside a (2*5+1)^2 zone around the peak.
        let (mut s1, mut s2) = sums(corr);
        let excl = 5isize;
        let mut n = corr.len() as f64;
        for r in pr - excl..=pr + excl {
            for c in pc - excl..=pc + excl {
                let v = at(r, c) as f64;
                s1 -= v;
                s2 -= v * v;
                n -= 1.0;
            }
        }
        let mean = s1 / n.max(1.0);
        let var = (s2 / n.max(1.0) - mean * mean).max(0.0);
        let psr = if var > 0.0 {
            (pv as f64 - mean) / var.sqrt()
        } else {
            0.0
        };
        let peak = if self.gauss_norm > 0.0 {
            (pv / self.gauss_norm) as f64
        } else {
            0.0
        };
        Ok(BandShift {
            u_m: (sr * res, -sc * res),
            peak,
            psr,
        })
    }

    /// One two-band round: rotate `prev` by `theta0`, phase-correlate both bands with `cur`,
    /// and combine. Model: cur(q) = K(R(d) q + t'), K = prev rotated by theta0,
    /// t' = R(theta0)^T t; band b sees u_b = t' + d (-c_y, c_x) at its centroid c.
    fn round(
        &mut self,
        prev: &LevelFrame,
        cur: &LevelFrame,
        theta0: f64,
        predicted: Option<Motion2>,
        cfg: &RegistrationConfig,
    ) -> Result<Round, RegistrationError> {
        let use_warp = theta0.abs() > 1e-6;
        let mut wb = std::mem::replace(
            &mut self.warped_bands,
            [Spectrum::zeros(0, 0), Spectrum::zeros(0, 0)],
        );
        let result = self.round_with(prev, cur, theta0, predicted, cfg, use_warp, &mut wb);
        self.warped_bands = wb;
        result
    }

    #[allow(clippy::too_many_arguments)]
    fn round_with(
        &mut self,
        prev: &LevelFrame,
        cur: &LevelFrame,
        theta0: f64,
        predicted: Option<Motion2>,
        cfg: &RegistrationConfig,
        use_warp: bool,
        wb: &mut [Spectrum; 2],
    ) -> Result<Round, RegistrationError> {
        if use_warp {
            let rot = Motion2::new(0.0, 0.0, theta0);
            let mut warped = std::mem::take(&mut self.warped);
            warp_slice(&prev.windowed, &self.grid, &rot, &mut warped);
            let r0 = self.band_fft(&warped, 0, &mut wb[0]);
            let r1 = r0.and_then(|_| self.band_fft(&warped, 1, &mut wb[1]));
            self.warped = warped;
            r1?;
        }
        let (center_t, half_m) = match predicted {
            Some(p) => {
                let (s, c) = (-theta0).sin_cos();
                (
                    (c * p.dx_m - s * p.dy_m, s * p.dx_m + c * p.dy_m),
                    cfg.max_deviation_m,
                )
            }
            None => ((0.0, 0.0), cfg.max_shift_m),
        };
        let mut shifts = [BandShift::default(); 2];
        for (b, shift) in shifts.iter_mut().enumerate() {
            let reference = if use_warp { &wb[b] } else { &prev.bands[b] };
            *shift = self.band_shift(&cur.bands[b], reference, center_t, half_m)?;
        }
        let c = [self.bands[0].centroid_m, self.bands[1].centroid_m];
        let (tx, ty, d, bands_used) = combine_bands(&shifts, &c, cfg);
        Ok(Round {
            t_m: (tx, ty),
            d_rad: d,
            bands_used,
            shifts,
        })
    }
}

/// Largest residual rotation one two-band round may apply on top of the estimate it starts
/// from, rad; beyond it the bands are deemed inconsistent.
const MAX_REFINEMENT_RAD: f64 = 0.02;

/// Splits the image rows into a far and a near half with a raised-cosine cross-fade of
/// `half_px` rows half-width between them.
fn make_bands(grid: &CartesianGrid, window: &Image, half_px: f64) -> [Band; 2] {
    let (rows, cols) = (grid.rows, grid.cols);
    let half = (half_px.round() as usize).clamp(1, rows / 4);
    // Split at the middle row: both bands (and their FFTs) are half the image high.
    let split = (rows / 2).clamp(half + 1, rows - half - 1);
    // Far-band weight of image row r: 1 above split-half, 0 below split+half.
    let far_w = |r: usize| -> f32 {
        let t = (r as f64 - (split - half) as f64) / (2 * half) as f64;
        let t = t.clamp(0.0, 1.0);
        (0.5 + 0.5 * (std::f64::consts::PI * t).cos()) as f32
    };
    let far_end = split + half + 1;
    let near_start = split - half;
    let make = |row0: usize, nrows: usize, far: bool| -> Band {
        let split: Vec<f32> = (row0..row0 + nrows)
            .map(|r| if far { far_w(r) } else { 1.0 - far_w(r) })
            .collect();
        let (mut sw, mut sx, mut sy) = (0.0f64, 0.0f64, 0.0f64);
        for (k, &s) in split.iter().enumerate() {
            let r = row0 + k;
            for c in 0..cols {
                let w = (window.data[r * cols + c] * s) as f64;
                let w2 = w * w;
                let (x, y) = grid.pixel_to_sonar(r as f64, c as f64);
                sw += w2;
                sx += w2 * x;
                sy += w2 * y;
            }
        }
        let centroid_m = if sw > 0.0 {
            (sx / sw, sy / sw)
        } else {
            (0.0, 0.0)
        };
        Band {
            row0,
            rows: nrows,
            split,
            centroid_m,
        }
    };
    [
        make(0, far_end, true),
        make(near_start, rows - near_start, false),
    ]
}

/// 2x2 box reduction of a `grid`-sized image and the grid of the result (pixel centres at the
/// block centres).
fn reduce2(data: &[f32], grid: &CartesianGrid, out: &mut Vec<f32>) -> CartesianGrid {
    let (rows, cols) = (grid.rows / 2, grid.cols / 2);
    out.clear();
    out.resize(rows * cols, 0.0);
    let w = grid.cols;
    for r in 0..rows {
        let (a, b) = (
            &data[2 * r * w..(2 * r + 1) * w],
            &data[(2 * r + 1) * w..(2 * r + 2) * w],
        );
        for (c, o) in out[r * cols..(r + 1) * cols].iter_mut().enumerate() {
            *o = 0.25 * (a[2 * c] + a[2 * c + 1] + b[2 * c] + b[2 * c + 1]);
        }
    }
    CartesianGrid {
        rows,
        cols,
        resolution_m: 2.0 * grid.resolution_m,
        x_top_m: grid.x_top_m - 0.5 * grid.resolution_m,
        y_left_m: grid.y_left_m + 0.5 * grid.resolution_m,
    }
}

/// Registers frames of one Cartesian grid. Holds FFT plans and scratch: one per thread.
#[derive(Debug)]
pub struct Registrar {
    cfg: RegistrationConfig,
    grid: CartesianGrid,
    /// The resolution levels in use (full and/or half), see `full` and `half`.
    levels: Vec<Level>,
    /// Index in `levels` of the full-resolution level, if used.
    full: Option<usize>,
    /// Index in `levels` of the half-resolution level, if used.
    half: Option<usize>,
    /// Index of the level of the final rounds (and of the rotation signature).
    fine: usize,
    /// The full-resolution apodised window.
    window_full: Image,
    sig_taps: Vec<SigTap>,
    reduced: Vec<f32>,
}

impl Registrar {
    /// A registrar for the images of `p2c`, windowed with its apodised fan mask.
    pub fn new(
        p2c: &PolarToCartesian,
        cfg: RegistrationConfig,
    ) -> Result<Registrar, RegistrationError> {
        cfg.check()?;
        let window = p2c.apodised_mask(cfg.taper_m);
        Registrar::with_window(p2c.grid(), window, cfg)
    }

    /// A registrar with an explicit window (grid size, values in 0..1, smooth).
    pub fn with_window(
        grid: &CartesianGrid,
        window: Image,
        cfg: RegistrationConfig,
    ) -> Result<Registrar, RegistrationError> {
        cfg.check()?;
        if window.rows != grid.rows
            || window.cols != grid.cols
            || window.data.len() != grid.rows * grid.cols
        {
            return Err(RegistrationError::SizeMismatch {
                rows: window.rows,
                cols: window.cols,
                grid_rows: grid.rows,
                grid_cols: grid.cols,
            });
        }
        if grid.rows < 32 || grid.cols < 32 {
            return Err(RegistrationError::BadConfig(format!(
                "image of {}x{} pixels is too small to register (32x32 at least)",
                grid.rows, grid.cols
            )));
        }
        let mut reduced = Vec::new();
        let mut levels = Vec::new();
        let mut full = None;
        let mut half = None;
        if cfg.full_resolution {
            full = Some(levels.len());
            levels.push(Level::new(grid, window.clone(), &cfg, grid.resolution_m)?);
        }
        if cfg.coarse_round || !cfg.full_resolution {
            let hgrid = reduce2(&window.data, grid, &mut reduced);
            let hwin = Image {
                rows: hgrid.rows,
                cols: hgrid.cols,
                data: reduced.clone(),
            };
            half = Some(levels.len());
            levels.push(Level::new(&hgrid, hwin, &cfg, grid.resolution_m)?);
        }
        let fine = full.or(half).unwrap_or(0);
        // Rotation signature taps on the final level's band spectra: ring i, angle j ->
        // frequency rho (sin phi, cos phi) in (row, col) cycles/pixel, folded into the stored
        // half plane (col freq >= 0).
        let (fr, fc) = (levels[fine].fft.rows(), levels[fine].fft.cols());
        let hc = fc / 2 + 1;
        let mut sig_taps = Vec::with_capacity(cfg.rings * cfg.angle_bins);
        for i in 0..cfg.rings {
            let rho =
                cfg.ring_min + (cfg.ring_max - cfg.ring_min) * i as f64 / (cfg.rings - 1) as f64;
            for j in 0..cfg.angle_bins {
                let phi = std::f64::consts::PI * j as f64 / cfg.angle_bins as f64;
                let (mut fy, mut fx) = (rho * phi.sin(), rho * phi.cos());
                if fx < 0.0 {
                    fy = -fy;
                    fx = -fx;
                }
                let kr = (fy * fr as f64).rem_euclid(fr as f64);
                let kc = (fx * fc as f64).min((hc - 1) as f64 - 1e-9);
                let (r0, c0) = (kr.floor() as usize % fr, kc.floor() as usize);
                let (tr, tc) = ((kr - kr.floor()) as f32, (kc - kc.floor()) as f32);
                let r1 = (r0 + 1) % fr;
                let c1 = (c0 + 1).min(hc - 1);
                let id = |r: usize, c: usize| (c * fr + r) as u32;
                sig_taps.push(SigTap {
                    idx: [id(r0, c0), id(r0, c1), id(r1, c0), id(r1, c1)],
                    w: [
                        (1.0 - tr) * (1.0 - tc),
                        (1.0 - tr) * tc,
                        tr * (1.0 - tc),
                        tr * tc,
                    ],
                });
            }
        }
        Ok(Registrar {
            cfg,
            grid: *grid,
            levels,
            full,
            half,
            fine,
            window_full: window,
            sig_taps,
            reduced,
        })
    }

    /// The configuration in use.
    pub fn config(&self) -> &RegistrationConfig {
        &self.cfg
    }

    /// The apodised fan window (full resolution).
    pub fn window(&self) -> &Image {
        &self.window_full
    }

    /// Size of the final level's band FFTs, (rows, cols).
    pub fn fft_size(&self) -> (usize, usize) {
        (
            self.levels[self.fine].fft.rows(),
            self.levels[self.fine].fft.cols(),
        )
    }

    fn check_image(&self, img: &Image) -> Result<(), RegistrationError> {
        if img.rows != self.grid.rows
            || img.cols != self.grid.cols
            || img.data.len() != img.rows * img.cols
        {
            return Err(RegistrationError::SizeMismatch {
                rows: img.rows,
                cols: img.cols,
                grid_rows: self.grid.rows,
                grid_cols: self.grid.cols,
            });
        }
        Ok(())
    }

    /// Windowing, band FFTs (per level) and rotation signature of one frame.
    pub fn prepare(&mut self, img: &Image) -> Result<PreparedFrame, RegistrationError> {
        self.check_image(img)?;
        let texture_std = {
            let (mut sw, mut s1, mut s2) = (0.0f64, 0.0f64, 0.0f64);
            for (&v, &w) in img.data.iter().zip(&self.window_full.data) {
                if v.is_finite() && w > 0.0 {
                    let (v, w) = (v as f64, w as f64);
                    sw += w;
                    s1 += w * v;
                    s2 += w * v * v;
                }
            }
            if sw > 0.0 {
                let m = s1 / sw;
                (s2 / sw - m * m).max(0.0).sqrt()
            } else {
                0.0
            }
        };
        let mut levels: Vec<Option<LevelFrame>> = vec![None; self.levels.len()];
        if let Some(f) = self.full {
            levels[f] = Some(self.levels[f].prepare(&img.data)?);
        }
        if let Some(h) = self.half {
            let mut reduced = std::mem::take(&mut self.reduced);
            reduce2(&img.data, &self.grid, &mut reduced);
            let r = self.levels[h].prepare(&reduced);
            self.reduced = reduced;
            levels[h] = Some(r?);
        }
        // Every level was prepared just above.
        let levels: Vec<LevelFrame> = levels.into_iter().flatten().collect();
        let signature = self.signature(&levels[self.fine].bands);
        Ok(PreparedFrame {
            levels,
            signature,
            texture_std,
        })
    }

    /// Rotation signature from the summed power spectra of the full-resolution bands.
    fn signature(&self, bands: &[Spectrum; 2]) -> Vec<f32> {
        let na = self.cfg.angle_bins;
        let (d0, d1) = (bands[0].as_slice(), bands[1].as_slice());
        let mut sig = vec![0.0f32; self.sig_taps.len()];
        for (s, t) in sig.iter_mut().zip(&self.sig_taps) {
            let mut p = 0.0f32;
            for k in 0..4 {
                let i = t.idx[k] as usize;
                p += t.w[k] * (d0[i].norm_sqr() + d1[i].norm_sqr());
            }
            *s = 0.5 * (p + 1e-20).ln();
        }
        // Per ring: remove a circular moving average (angular high-pass), then unit norm.
        let half = ((self.cfg.angle_highpass_rad / std::f64::consts::PI * na as f64 / 2.0).round()
            as usize)
            .clamp(1, na / 2 - 1);
        let w = (2 * half + 1) as f32;
        let mut tmp = vec![0.0f32; na];
        for ring in sig.chunks_exact_mut(na) {
            let mut run: f32 = (0..=2 * half).map(|k| ring[(k + na - half) % na]).sum();
            for (j, t) in tmp.iter_mut().enumerate() {
                *t = ring[j] - run / w;
                run += ring[(j + half + 1) % na] - ring[(j + na - half) % na];
            }
            let norm = tmp.iter().map(|v| v * v).sum::<f32>().sqrt();
            let inv = if norm > 0.0 { 1.0 / norm } else { 0.0 };
            for (r, t) in ring.iter_mut().zip(&tmp) {
                *r = t * inv;
            }
        }
        sig
    }

    /// Rotation from the signatures, searched over `[lo, hi]` rad; (estimate, correlation).
    fn rotation(&self, a: &PreparedFrame, b: &PreparedFrame, lo: f64, hi: f64) -> (f64, f64) {
        let na = self.cfg.angle_bins;
        let bin = std::f64::consts::PI / na as f64;
        let s_lo = (lo / bin).floor() as isize - 1;
        let s_hi = (hi / bin).ceil() as isize + 1;
        let nr = self.cfg.rings as f64;
        // c(s) = sum_j cur(j) prev(j + s): the current spectrum is the previous one rotated.
        let corr_at = |s: isize| -> f64 {
            let sh = s.rem_euclid(na as isize) as usize;
            let mut acc = 0.0f32;
            for (rb, ra) in b
                .signature
                .chunks_exact(na)
                .zip(a.signature.chunks_exact(na))
            {
                // prev(j + s) for j in 0..na is ra[sh..] followed by ra[..sh].
                acc += dot(&rb[..na - sh], &ra[sh..]) + dot(&rb[na - sh..], &ra[..sh]);
            }
            acc as f64 / nr
        };
        let vals: Vec<(isize, f64)> = (s_lo..=s_hi).map(|s| (s, corr_at(s))).collect();
        // Best interior bin (the two ends only serve the parabola).
        let mut best = 1;
        for k in 1..vals.len() - 1 {
            if vals[k].1 > vals[best].1 {
                best = k;
            }
        }
        let (cm, c0, cp) = (vals[best - 1].1, vals[best].1, vals[best + 1].1);
        let den = cm - 2.0 * c0 + cp;
        let delta = if den < 0.0 {
            (0.5 * (cm - cp) / den).clamp(-0.5, 0.5)
        } else {
            0.0
        };
        ((vals[best].0 as f64 + delta) * bin, c0)
    }

    /// Registers two prepared frames; `predicted` (pose of `cur` in `prev`, from navigation)
    /// centres the searches and is the fallback.
    pub fn register_prepared(
        &mut self,
        prev: &PreparedFrame,
        cur: &PreparedFrame,
        predicted: Option<Motion2>,
    ) -> Result<Registration, RegistrationError> {
        if prev.levels.len() != self.levels.len() || cur.levels.len() != self.levels.len() {
            return Err(RegistrationError::BadConfig(
                "prepared frames come from a registrar with another configuration".to_string(),
            ));
        }
        let predicted = predicted.filter(|p| p.is_finite());
        let cfg = self.cfg.clone();
        // A prediction beyond what one frame interval can hold (navigation jump or reset) stays
        // the fallback but does not steer the searches.
        let plausible = predicted.filter(|p| {
            p.dx_m.hypot(p.dy_m) <= cfg.max_shift_m
                && wrap_angle(p.dtheta_rad).abs() <= cfg.max_rotation_rad
        });
        if prev.texture_std < cfg.min_texture_std || cur.texture_std < cfg.min_texture_std {
            tracing::trace!(
                prev = prev.texture_std,
                cur = cur.texture_std,
                "no texture to register"
            );
            let (motion, source) = match predicted {
                Some(p) => (p, MotionSource::Predicted),
                None => (Motion2::IDENTITY, MotionSource::Unavailable),
            };
            return Ok(Registration {
                motion,
                source,
                image_motion: Motion2::IDENTITY,
                quality: RegistrationQuality::default(),
            });
        }
        // 1. Coarse rotation from the spectra.
        let (mut theta0, rot_peak) = if cfg.estimate_rotation {
            let (lo, hi) = match plausible {
                Some(p) => (
                    p.dtheta_rad - cfg.max_deviation_rad,
                    p.dtheta_rad + cfg.max_deviation_rad,
                ),
                None => (-cfg.max_rotation_rad, cfg.max_rotation_rad),
            };
            self.rotation(prev, cur, lo, hi)
        } else {
            (plausible.map_or(0.0, |p| p.dtheta_rad), 0.0)
        };
        // 2. Two-band rounds: the rotation residual measured from how the far band moved
        //    sideways relative to the near band is added to the rotation; the last round gives
        //    the translation. First (optionally) at half resolution, then at the final level.
        if let (true, Some(h)) = (self.cfg.coarse_round, self.half) {
            let r =
                self.levels[h].round(&prev.levels[h], &cur.levels[h], theta0, plausible, &cfg)?;
            if r.bands_used == 2 {
                theta0 += r.d_rad;
            }
        }
        let f = self.fine;
        let mut last = Round::default();
        for iter in 0..=cfg.refine_iterations {
            last =
                self.levels[f].round(&prev.levels[f], &cur.levels[f], theta0, plausible, &cfg)?;
            if iter < cfg.refine_iterations && last.bands_used == 2 && last.d_rad.abs() > 1e-5 {
                theta0 += last.d_rad;
            } else {
                break;
            }
        }
        let Round {
            t_m: (tpx, tpy),
            d_rad: d,
            bands_used,
            shifts,
        } = last;
        let theta = theta0 + d;
        let (s, co) = theta0.sin_cos();
        let image_motion = Motion2::new(co * tpx - s * tpy, s * tpx + co * tpy, theta);
        let used: Vec<&BandShift> = match bands_used {
            2 => shifts.iter().collect(),
            _ => vec![if shifts[0].psr >= shifts[1].psr {
                &shifts[0]
            } else {
                &shifts[1]
            }],
        };
        let quality = RegistrationQuality {
            peak: used.iter().map(|s| s.peak).sum::<f64>() / used.len() as f64,
            psr: used.iter().map(|s| s.psr).fold(f64::INFINITY, f64::min),
            rotation_peak: rot_peak,
            bands: bands_used,
        };
        let strong_all = bands_used > 0 && image_motion.is_finite();
        let consistent = predicted.is_none_or(|p| {
            (image_motion.dx_m - p.dx_m).hypot(image_motion.dy_m - p.dy_m) <= cfg.max_deviation_m
                && wrap_angle(image_motion.dtheta_rad - p.dtheta_rad).abs() <= cfg.max_deviation_rad
        });
        let (motion, source) = match (strong_all && consistent, predicted) {
            (true, _) => (image_motion, MotionSource::Image),
            (false, Some(p)) => (p, MotionSource::Predicted),
            (false, None) => (Motion2::IDENTITY, MotionSource::Unavailable),
        };
        tracing::trace!(?image_motion, ?source, ?quality, "registered frame pair");
        Ok(Registration {
            motion,
            source,
            image_motion,
            quality,
        })
    }

    /// Registers two Cartesian frames (prepares both; use [`Self::prepare`] and
    /// [`Self::register_prepared`] in a stream to transform each frame once).
    pub fn register(
        &mut self,
        prev: &Image,
        cur: &Image,
        predicted: Option<Motion2>,
    ) -> Result<Registration, RegistrationError> {
        let a = self.prepare(prev)?;
        let b = self.prepare(cur)?;
        self.register_prepared(&a, &b, predicted)
    }
}

/// Resamples an older frame into a newer frame's pixels: `out(q) = src(m.new_to_old(q))`
/// (bilinear, 0 where the source falls outside), `m` = pose of the newer frame in the older.
/// `src` and `out` are `grid.rows x grid.cols`.
pub fn warp_slice(src: &[f32], grid: &CartesianGrid, m: &Motion2, out: &mut [f32]) {
    warp_n([src], grid, m, [out], None);
}

/// [`warp_slice`] of two images with the same motion in one pass (e.g. a frame and its
/// mask): the source coordinates are computed once.
pub fn warp_slice_pair(src: [&[f32]; 2], grid: &CartesianGrid, m: &Motion2, out: [&mut [f32]; 2]) {
    warp_n(src, grid, m, out, None);
}

/// Column range `[start, end)` of the non-zero pixels of each row of a mask (`(0, 0)` for an
/// empty row), to restrict [`warp_slice_pair_within`] to a frame's fan.
pub fn row_spans(mask: &Image) -> Vec<(usize, usize)> {
    (0..mask.rows)
        .map(|r| {
            let row = &mask.data[r * mask.cols..(r + 1) * mask.cols];
            match (
                row.iter().position(|&v| v != 0.0),
                row.iter().rposition(|&v| v != 0.0),
            ) {
                (Some(a), Some(b)) => (a, b + 1),
                _ => (0, 0),
            }
        })
        .collect()
}

/// [`warp_slice_pair`] computing only the output columns inside `spans` (one per row, see
/// [`row_spans`]); the other output pixels are 0.
pub fn warp_slice_pair_within(
    src: [&[f32]; 2],
    grid: &CartesianGrid,
    m: &Motion2,
    out: [&mut [f32]; 2],
    spans: &[(usize, usize)],
) {
    warp_n(src, grid, m, out, Some(spans));
}

fn warp_n<const N: usize>(
    src: [&[f32]; N],
    grid: &CartesianGrid,
    m: &Motion2,
    mut out: [&mut [f32]; N],
    spans: Option<&[(usize, usize)]>,
) {
    let (rows, cols) = (grid.rows, grid.cols);
    let n = rows * cols;
    if rows < 2
        || cols < 2
        || src.iter().any(|s| s.len() < n)
        || out.iter().any(|o| o.len() < n)
        || spans.is_some_and(|s| s.len() < rows)
    {
        for o in out.iter_mut() {
            o.fill(0.0);
        }
        return;
    }
    let (s, c) = m.dtheta_rad.sin_cos();
    // Source pixel of output pixel (row, col) is affine: r' = r00 + c*row + s*col,
    // c' = c00 - s*row + c*col (derived from pixel_to_sonar / sonar_to_pixel).
    let (x0, y0) = grid.pixel_to_sonar(0.0, 0.0);
    let (xs, ys) = m.new_to_old(x0, y0);
    let (r00, c00) = grid.sonar_to_pixel(xs, ys);
    // Keep the source strictly inside [0, n-1) so the 2x2 neighbourhood exists.
    let rmax = rows as f64 - 1.0 - 1e-6;
    let cmax = cols as f64 - 1.0 - 1e-6;
    let (rlim, clim) = (rows - 2, cols - 2);
    for row in 0..rows {
        let rb = r00 + c * row as f64;
        let cb = c00 - s * row as f64;
        let span = row * cols..(row + 1) * cols;
        // Columns whose source lies inside: intersect {0 <= rb + s k <= rmax} and
        // {0 <= cb + c k <= cmax} over k.
        let (mut lo, mut hi) = (0.0f64, (cols - 1) as f64);
        for (base, slope, max) in [(rb, s, rmax), (cb, c, cmax)] {
            if slope.abs() < 1e-12 {
                if !(0.0..=max).contains(&base) {
                    lo = 1.0;
                    hi = 0.0;
                }
            } else {
                let (a, b) = ((0.0 - base) / slope, (max - base) / slope);
                lo = lo.max(a.min(b));
                hi = hi.min(a.max(b));
            }
        }
        let mut k0 = lo.max(0.0).ceil() as usize;
        let mut k1 = if hi < 0.0 {
            0
        } else {
            (hi.floor() as usize + 1).min(cols)
        };
        if let Some(sp) = spans {
            k0 = k0.max(sp[row].0);
            k1 = k1.min(sp[row].1);
        }
        for o in out.iter_mut() {
            let dst = &mut o[span.clone()];
            if k0 >= k1 {
                dst.fill(0.0);
            } else {
                dst[..k0].fill(0.0);
                dst[k1..].fill(0.0);
            }
        }
        if k0 >= k1 {
            continue;
        }
        let (rb32, cb32, s32, c32) = (rb as f32, cb as f32, s as f32, c as f32);
        for k in k0..k1 {
            let kk = k as f32;
            let r = rb32 + s32 * kk;
            let cc = cb32 + c32 * kk;
            // In range by construction up to f32 rounding; `as usize` saturates at 0 and the
            // `min` keeps the 2x2 neighbourhood inside (a rounding excess only extrapolates by
            // a few 1e-5 px).
            let r0 = (r as usize).min(rlim);
            let c0 = (cc as usize).min(clim);
            let (fr, fc) = (r - r0 as f32, cc - c0 as f32);
            let i = r0 * cols + c0;
            for (sv, o) in src.iter().zip(out.iter_mut()) {
                let (a, b) = (sv[i], sv[i + 1]);
                let (e, f) = (sv[i + cols], sv[i + cols + 1]);
                let top = a + fc * (b - a);
                let bot = e + fc * (f - e);
                o[row * cols + k] = top + fr * (bot - top);
            }
        }
    }
}

/// Sum and sum of squares (f64 per chunk of f32 accumulators: vectorises, stays accurate).
fn sums(v: &[f32]) -> (f64, f64) {
    let (mut s1, mut s2) = (0.0f64, 0.0f64);
    for chunk in v.chunks(1024) {
        let mut a = [0.0f32; 8];
        let mut b = [0.0f32; 8];
        let mut it = chunk.chunks_exact(8);
        for x in &mut it {
            for k in 0..8 {
                a[k] += x[k];
                b[k] += x[k] * x[k];
            }
        }
        for &x in it.remainder() {
            a[0] += x;
            b[0] += x * x;
        }
        s1 += a.iter().map(|&x| x as f64).sum::<f64>();
        s2 += b.iter().map(|&x| x as f64).sum::<f64>();
    }
    (s1, s2)
}

/// Dot product with several accumulators (vectorises).
#[inline]
fn dot(a: &[f32], b: &[f32]) -> f32 {
    let n = a.len().min(b.len());
    let (a, b) = (&a[..n], &b[..n]);
    let mut acc = [0.0f32; 8];
    let mut ca = a.chunks_exact(8);
    let mut cb = b.chunks_exact(8);
    for (x, y) in (&mut ca).zip(&mut cb) {
        for k in 0..8 {
            acc[k] += x[k] * y[k];
        }
    }
    let mut tail = 0.0;
    for (x, y) in ca.remainder().iter().zip(cb.remainder()) {
        tail += x * y;
    }
    acc.iter().sum::<f32>() + tail
}

/// [`warp_slice`] for images.
pub fn warp_image(src: &Image, grid: &CartesianGrid, m: &Motion2) -> Image {
    let mut out = Image::new(grid.rows, grid.cols);
    if src.rows == grid.rows && src.cols == grid.cols && grid.rows >= 2 && grid.cols >= 2 {
        warp_slice(&src.data, grid, m, &mut out.data);
    }
    out
}

/// Sub-sample offset of a peak from three samples: Gaussian (log-parabola) fit, or a parabola
/// when a sample is not positive; within +-0.5.
fn gauss_fit(m: f32, z: f32, p: f32) -> f64 {
    if m > 0.0 && z > 0.0 && p > 0.0 {
        let (lm, lz, lp) = ((m as f64).ln(), (z as f64).ln(), (p as f64).ln());
        let den = lm - 2.0 * lz + lp;
        if den < 0.0 {
            return (0.5 * (lm - lp) / den).clamp(-0.5, 0.5);
        }
    }
    let den = (m - 2.0 * z + p) as f64;
    if den < 0.0 {
        (0.5 * (m - p) as f64 / den).clamp(-0.5, 0.5)
    } else {
        0.0
    }
}

/// Translation `t'` (m, in the rotated frame) and residual rotation from the band shifts: both
/// bands strong -> least squares on the 4 shift components; one strong band (or inconsistent
/// bands) -> that band's shift and no residual rotation. Returns (t'_x, t'_y, d, bands used).
fn combine_bands(
    shifts: &[BandShift; 2],
    c: &[(f64, f64); 2],
    cfg: &RegistrationConfig,
) -> (f64, f64, f64, u8) {
    let strong = |s: &BandShift| {
        s.psr >= cfg.min_psr && s.peak >= cfg.min_peak && s.u_m.0.is_finite() && s.u_m.1.is_finite()
    };
    let best = if shifts[0].psr >= shifts[1].psr { 0 } else { 1 };
    let single = |k: usize, used: u8| (shifts[k].u_m.0, shifts[k].u_m.1, 0.0, used);
    match (strong(&shifts[0]), strong(&shifts[1])) {
        (true, true) => match solve_bands(shifts, c) {
            Some((tx, ty, d)) if d.abs() <= MAX_REFINEMENT_RAD => (tx, ty, d, 2),
            _ => single(best, 1),
        },
        (true, false) => single(0, 1),
        (false, true) => single(1, 1),
        (false, false) => single(best, 0),
    }
}

/// Least squares for (t'_x, t'_y, d) from the band shifts `u_b = t' + d (-c_y, c_x)`.
fn solve_bands(shifts: &[BandShift; 2], c: &[(f64, f64); 2]) -> Option<(f64, f64, f64)> {
    let mut ata = nalgebra::Matrix3::<f64>::zeros();
    let mut atb = nalgebra::Vector3::<f64>::zeros();
    for (s, &(cx, cy)) in shifts.iter().zip(c) {
        let rows = [
            (nalgebra::Vector3::new(1.0, 0.0, -cy), s.u_m.0),
            (nalgebra::Vector3::new(0.0, 1.0, cx), s.u_m.1),
        ];
        for (a, b) in rows {
            ata += a * a.transpose();
            atb += a * b;
        }
    }
    let x = ata.lu().solve(&atb)?;
    x.iter()
        .all(|v| v.is_finite())
        .then_some((x[0], x[1], x[2]))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::polar::synthetic::{SeabedTexture, SyntheticSonar};

    struct Rig {
        sonar: SyntheticSonar,
        tex: SeabedTexture,
        p2c: PolarToCartesian,
    }

    fn rig(nb: usize, ns: usize, seed: u64) -> Rig {
        let sonar = SyntheticSonar::aris_like(nb, ns);
        let tex = SeabedTexture::new(seed, (-0.5, 4.5), (-2.0, 2.0), 0.005);
        let p2c = PolarToCartesian::new(
            &sonar.bearings_rad,
            ns,
            sonar.range_start_m,
            sonar.range_end_m,
            None,
        )
        .unwrap();
        Rig { sonar, tex, p2c }
    }

    /// Pose of the second sonar given the first's and the motion (pose of 2nd in 1st).
    fn apply(pose: (f64, f64, f64), m: &Motion2) -> (f64, f64, f64) {
        let (s, c) = pose.2.sin_cos();
        (
            pose.0 + c * m.dx_m - s * m.dy_m,
            pose.1 + s * m.dx_m + c * m.dy_m,
            pose.2 + m.dtheta_rad,
        )
    }

    fn frame(r: &Rig, pose: (f64, f64, f64), seed: u64) -> Image {
        r.p2c.to_image(&r.sonar.render(&r.tex, pose, seed)).unwrap()
    }

    #[test]
    fn motion_algebra() {
        let a = Motion2::new(0.3, -0.1, 0.2);
        let b = Motion2::new(-0.05, 0.2, -0.35);
        let (x, y) = a.new_to_old(1.0, 2.0);
        let (u, v) = a.old_to_new(x, y);
        assert!((u - 1.0).abs() < 1e-12 && (v - 2.0).abs() < 1e-12);
        let id = a.then(&a.inverse());
        assert!(id.dx_m.abs() < 1e-12 && id.dy_m.abs() < 1e-12 && id.dtheta_rad.abs() < 1e-12);
        // (a then b) maps like a(b(p)).
        let ab = a.then(&b);
        let (p, q) = b.new_to_old(0.7, -0.4);
        let (p, q) = a.new_to_old(p, q);
        let (p2, q2) = ab.new_to_old(0.7, -0.4);
        assert!((p - p2).abs() < 1e-12 && (q - q2).abs() < 1e-12);
    }

    #[test]
    fn prediction_from_navigation() {
        let a = FlsFrameHeader {
            nav_valid: 1,
            nav_position_ned_m: [10.0, 5.0, 3.0],
            nav_orientation_rad: [0.0, 0.0, 0.5],
            mounting: catena_bus::msg::Mounting {
                position_body_m: [0.6, 0.0, 0.2],
                orientation_rad: [0.0, 15f64.to_radians(), 0.0],
            },
            ..FlsFrameHeader::default()
        };
        let mut b = a;
        // Vehicle moves 0.1 m forward along its heading and yaws 2 deg to starboard.
        b.nav_position_ned_m[0] += 0.1 * 0.5f64.cos();
        b.nav_position_ned_m[1] += 0.1 * 0.5f64.sin();
        b.nav_orientation_rad[2] += 2f64.to_radians();
        // +15 deg mounting pitch looks down: the sonar's x axis has a positive (down) z in NED.
        let pose = sonar_pose_world(&a).unwrap();
        let boresight = pose.rotation * Vector3::x();
        assert!(
            (boresight.z - 15f64.to_radians().sin()).abs() < 1e-9,
            "{boresight:?}"
        );
        let m = predict_motion(&a, &b).unwrap();
        // Forward in the tilted sonar frame: about 0.1 cos(15 deg), plus the lever arm of the
        // 0.6 m offset swung by 2 deg (sideways ~ 0.6 * 0.035 = 2 cm).
        assert!(
            (m.dx_m - 0.1 * 15f64.to_radians().cos()).abs() < 2e-3,
            "{m:?}"
        );
        assert!(m.dy_m > 0.015 && m.dy_m < 0.025, "{m:?}");
        assert!(
            (m.dtheta_rad - 2f64.to_radians()).abs() < 0.1f64.to_radians(),
            "{m:?}"
        );
        b.nav_valid = 0;
        assert!(predict_motion(&a, &b).is_none());
        b.nav_valid = 1;
        b.nav_position_ned_m[2] = f64::NAN;
        assert!(predict_motion(&a, &b).is_none());
    }

    #[test]
    fn warp_moves_content_as_the_motion_says() {
        let r = rig(64, 250, 3);
        let g = *r.p2c.grid();
        let pose0 = (0.0, 0.0, 0.0);
        let m = Motion2::new(0.04, -0.02, 1.5f64.to_radians());
        let old = frame(&r, pose0, 1);
        let new_clean = r
            .p2c
            .to_image(&r.sonar.render_with(&r.tex, apply(pose0, &m), 1, 0.0))
            .unwrap();
        let old_clean = r
            .p2c
            .to_image(&r.sonar.render_with(&r.tex, pose0, 1, 0.0))
            .unwrap();
        let warped = warp_image(&old_clean, &g, &m);
        // Compare inside both masks, away from edges.
        let (mut err, mut n, mut var) = (0.0, 0, 0.0);
        let wmask = warp_image(r.p2c.mask(), &g, &m);
        for i in 0..g.rows * g.cols {
            if r.p2c.mask().data[i] > 0.0 && wmask.data[i] > 0.999 {
                let d = (warped.data[i] - new_clean.data[i]) as f64;
                err += d * d;
                var += (new_clean.data[i] as f64 - 70.0).powi(2);
                n += 1;
            }
        }
        assert!(n > 1000);
        assert!(
            err / var < 0.1,
            "warp residual {:.3} of the signal variance",
            err / var
        );
        drop(old);
    }

    fn check_pair(
        r: &Rig,
        reg: &mut Registrar,
        m: Motion2,
        seed: u64,
        predicted: Option<Motion2>,
    ) -> (f64, f64, Registration) {
        let pose0 = (1.0, 0.5, 0.3);
        let a = frame(r, pose0, seed);
        let b = frame(r, apply(pose0, &m), seed + 1000);
        let out = reg.register(&a, &b, predicted).unwrap();
        let res = r.p2c.grid().resolution_m;
        let e = out.image_motion;
        // Translation error: displacement error at the fan centre, pixels (at the sonar origin
        // it would mostly measure the rotation error times the range); rotation error, deg.
        let xc = 0.5 * (r.sonar.range_start_m + r.sonar.range_end_m);
        let (ex, ey) = e.new_to_old(xc, 0.0);
        let (tx, ty) = m.new_to_old(xc, 0.0);
        let et = (ex - tx).hypot(ey - ty) / res;
        let er = (e.dtheta_rad - m.dtheta_rad).to_degrees().abs();
        (et, er, out)
    }

    /// Real data: every consecutive pair of the ARIS 1200 recording (48 beams x 2000 samples,
    /// 3.3-23.4 m) registers without error and gives a sane motion.
    #[test]
    fn real_aris_recording_registers_every_pair() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/aris/sample.aris"
        );
        let mut file = catena_aris::ArisFile::open(path)
            .unwrap_or_else(|e| panic!("real-data fixture {path} is required: {e}"));
        let frames: Vec<catena_aris::ArisFrame> = file
            .frames()
            .map(|f| f.expect("fixture frames are valid"))
            .collect();
        assert!(frames.len() >= 2, "{} frames", frames.len());
        let f0 = &frames[0];
        let bearings: Vec<f32> = f0.beam_bearing_rad.iter().map(|&b| b as f32).collect();
        let p2c = PolarToCartesian::new(
            &bearings,
            f0.num_samples,
            f0.range_start_m,
            f0.range_end_m,
            None,
        )
        .unwrap();
        let g = *p2c.grid();
        let cfg = RegistrationConfig::default();
        let mut reg = Registrar::new(&p2c, cfg.clone()).unwrap();
        let mut prev: Option<PreparedFrame> = None;
        let mut pairs = 0;
        for f in &frames {
            assert_eq!(f.num_beams, f0.num_beams);
            let img = p2c.to_image(&f.samples).unwrap();
            let prep = reg.prepare(&img).unwrap();
            if let Some(p) = &prev {
                let out = reg.register_prepared(p, &prep, None).unwrap();
                let m = out.image_motion;
                eprintln!(
                    "ARIS frames {} -> {}: dx {:+.4} m dy {:+.4} m dtheta {:+.3} deg | psr {:.1} peak {:.3} rot {:.3} bands {} -> {:?}",
                    f.index - 1, f.index, m.dx_m, m.dy_m, m.dtheta_rad.to_degrees(),
                    out.quality.psr, out.quality.peak, out.quality.rotation_peak, out.quality.bands, out.source
                );
                assert!(m.is_finite() && out.motion.is_finite());
                // Sane: inside the search ranges (a hand-held/ROV sonar between two pings).
                assert!(
                    m.dx_m.hypot(m.dy_m) <= cfg.max_shift_m * 1.5 + 2.0 * g.resolution_m,
                    "{m:?}"
                );
                assert!(m.dtheta_rad.abs() <= cfg.max_rotation_rad + 0.02, "{m:?}");
                assert!(out.quality.psr.is_finite() && out.quality.peak.is_finite());
                pairs += 1;
            }
            prev = Some(prep);
        }
        assert_eq!(pairs, frames.len() - 1);
    }

    /// Real texture with a known motion: a real ARIS frame and a copy of it moved by a known
    /// motion (resampled, then cut to the fan as the sonar would see it).
    #[test]
    fn real_aris_texture_with_known_motion_is_recovered() {
        let path = concat!(
            env!("CARGO_MANIFEST_DIR"),
            "/../../../shared/data/aris/sample.aris"
        );
        let mut file = catena_aris::ArisFile::open(path)
            .unwrap_or_else(|e| panic!("real-data fixture {path} is required: {e}"));
        let f = file.read_frame(2).expect("fixture frame");
        let bearings: Vec<f32> = f.beam_bearing_rad.iter().map(|&b| b as f32).collect();
        let p2c = PolarToCartesian::new(
            &bearings,
            f.num_samples,
            f.range_start_m,
            f.range_end_m,
            None,
        )
        .unwrap();
        let g = *p2c.grid();
        let a = p2c.to_image(&f.samples).unwrap();
        for cfg in [
            RegistrationConfig::default(),
            RegistrationConfig::accurate(),
        ] {
            let mut reg = Registrar::new(&p2c, cfg).unwrap();
            for m in [
                Motion2::new(0.043, -0.021, 0.0),
                Motion2::new(-0.02, 0.035, 0.6f64.to_radians()),
                Motion2::new(0.05, 0.0, -1.1f64.to_radians()),
            ] {
                let mut b = warp_image(&a, &g, &m);
                for (v, w) in b.data.iter_mut().zip(&p2c.mask().data) {
                    *v *= w;
                }
                let out = reg.register(&a, &b, None).unwrap();
                let e = out.image_motion;
                let xc = 0.5 * (f.range_start_m + f.range_end_m);
                let (ex, ey) = e.new_to_old(xc, 0.0);
                let (tx, ty) = m.new_to_old(xc, 0.0);
                let et = (ex - tx).hypot(ey - ty) / g.resolution_m;
                let er = (e.dtheta_rad - m.dtheta_rad).to_degrees().abs();
                eprintln!(
                    "real texture, truth {m:?}: est {e:?}, error {et:.3} px {er:.4} deg, psr {:.1}",
                    out.quality.psr
                );
                assert_eq!(out.source, MotionSource::Image);
                // 1 cm pixels and a fan centre 13 m out: 0.005 deg of rotation error is already
                // 0.1 px there, hence the looser translation bound than on the 5 mm synthetic fan.
                assert!(et < 0.3 && er < 0.05, "error {et:.3} px {er:.4} deg");
            }
        }
    }

    #[test]
    fn unrelated_or_blank_frames_fall_back() {
        let r = rig(64, 250, 21);
        let other = SeabedTexture::new(999, (-0.5, 4.5), (-2.0, 2.0), 0.01);
        let mut reg = Registrar::new(&r.p2c, RegistrationConfig::default()).unwrap();
        let a = frame(&r, (0.0, 0.0, 0.0), 1);
        let b = r
            .p2c
            .to_image(&r.sonar.render(&other, (0.0, 0.0, 0.0), 2))
            .unwrap();
        let pred = Motion2::new(0.02, 0.0, 0.0);
        // Unrelated scenes: weak, so the prediction (or nothing) is used.
        let out = reg.register(&a, &b, Some(pred)).unwrap();
        eprintln!(
            "unrelated: psr {:.1} peak {:.3}",
            out.quality.psr, out.quality.peak
        );
        assert_eq!(out.source, MotionSource::Predicted);
        assert_eq!(out.motion, pred);
        let out = reg.register(&a, &b, None).unwrap();
        assert_eq!(out.source, MotionSource::Unavailable);
        assert_eq!(out.motion, Motion2::IDENTITY);
        // Blank and saturated frames: no panic, no image estimate.
        let g = r.p2c.grid();
        let zero = Image::new(g.rows, g.cols);
        let mut sat = Image::new(g.rows, g.cols);
        for (v, w) in sat.data.iter_mut().zip(&r.p2c.mask().data) {
            *v = 255.0 * w;
        }
        for (x, y) in [(&zero, &zero), (&a, &zero), (&sat, &sat), (&sat, &a)] {
            let out = reg.register(x, y, Some(pred)).unwrap();
            assert_eq!(out.source, MotionSource::Predicted, "{:?}", out.quality);
            assert!(out.image_motion.is_finite());
        }
        // A NaN prediction is ignored, not propagated.
        let out = reg
            .register(&a, &a, Some(Motion2::new(f64::NAN, 0.0, 0.0)))
            .unwrap();
        assert_eq!(out.source, MotionSource::Image);
        assert!(out.motion.is_finite());
        // A strong estimate far from the prediction is rejected in favour of the prediction.
        let m = Motion2::new(0.03, 0.0, 0.0);
        let c = frame(&r, apply((0.0, 0.0, 0.0), &m), 3);
        let far_pred = Motion2::new(0.03 + 0.2, 0.0, 0.0);
        let out = reg.register(&a, &c, Some(far_pred)).unwrap();
        assert_eq!(out.source, MotionSource::Predicted);
        let out = reg
            .register(&a, &c, Some(Motion2::new(0.04, 0.01, 0.0)))
            .unwrap();
        assert_eq!(out.source, MotionSource::Image);
        assert!((out.motion.dx_m - 0.03).abs() < 0.002, "{:?}", out.motion);
        // Absurd predictions (navigation jump) do not steer the search and cannot overflow it.
        for huge in [
            Motion2::new(1e9, -1e9, 0.0),
            Motion2::new(0.0, 0.0, 1e9),
            Motion2::new(f64::MAX, 1.0, -1e300),
        ] {
            let out = reg.register(&a, &c, Some(huge)).unwrap();
            assert_eq!(out.source, MotionSource::Predicted);
            assert!(
                (out.image_motion.dx_m - 0.03).abs() < 0.002,
                "{:?}",
                out.image_motion
            );
        }
        // Wrong sizes are errors.
        assert!(matches!(
            reg.register(&a, &Image::new(3, 3), None),
            Err(RegistrationError::SizeMismatch { .. })
        ));
    }

    #[test]
    fn known_shifts_and_rotations_are_recovered_to_a_tenth() {
        let r = rig(128, 500, 11);
        let cases = [
            Motion2::new(0.0, 0.0, 0.0),
            Motion2::new(0.0123, 0.0, 0.0),
            Motion2::new(0.031, -0.0172, 0.0),
            Motion2::new(-0.008, 0.0257, 0.0),
            Motion2::new(0.0, 0.0, 0.7f64.to_radians()),
            Motion2::new(0.0, 0.0, -2.3f64.to_radians()),
            Motion2::new(0.025, 0.011, 1.2f64.to_radians()),
            Motion2::new(0.04, -0.02, -0.45f64.to_radians()),
            Motion2::new(0.0137, 0.0061, 3.1f64.to_radians()),
        ];
        for (name, cfg) in [
            ("default", RegistrationConfig::default()),
            ("accurate", RegistrationConfig::accurate()),
        ] {
            let mut reg = Registrar::new(&r.p2c, cfg).unwrap();
            let mut worst = (0.0f64, 0.0f64);
            for (k, m) in cases.iter().enumerate() {
                let (et, er, out) = check_pair(&r, &mut reg, *m, 100 + k as u64, None);
                eprintln!(
                    "{name} case {k}: truth ({:.4}, {:.4}, {:.3} deg) est ({:.4}, {:.4}, {:.3} deg) err {et:.3} px {er:.3} deg psr {:.1} peak {:.3} rot {:.3}",
                    m.dx_m, m.dy_m, m.dtheta_rad.to_degrees(), out.image_motion.dx_m, out.image_motion.dy_m,
                    out.image_motion.dtheta_rad.to_degrees(), out.quality.psr, out.quality.peak, out.quality.rotation_peak
                );
                assert_eq!(out.source, MotionSource::Image);
                assert_eq!(out.quality.bands, 2);
                worst = (worst.0.max(et), worst.1.max(er));
            }
            eprintln!("{name} worst: {:.3} px, {:.3} deg", worst.0, worst.1);
            assert!(worst.0 < 0.1, "{name}: translation error {:.3} px", worst.0);
            assert!(worst.1 < 0.1, "{name}: rotation error {:.3} deg", worst.1);
        }
    }
}
