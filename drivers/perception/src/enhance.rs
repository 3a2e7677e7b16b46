//! Image enhancement (paper section 2.1): `n` consecutive registered Cartesian frames averaged
//! into one image of higher signal-to-noise ratio, in the coordinates of the NEWEST frame.
//!
//! Each older frame `i` is resampled into the newest frame with the composed motion
//! `M_i` = pose of the newest frame in frame `i` (`out(q) = frame_i(M_i.new_to_old(q))`), and
//! so is its valid-area mask; the enhanced image is the normalised average
//! `sum_i warp(frame_i) / sum_i warp(mask_i)` (frames are 0 outside their fan, so edge pixels
//! covered by only some frames are averaged over those). The weight image is
//! `sum_i warp(mask_i) / n`: 1 where every frame covers the pixel, less near the edges that
//! moved; 0 where none does. Only the newest frame's fan is computed (0 outside it).
//! Independent noise falls by about `sqrt(n)` where all frames cover.

use std::collections::VecDeque;

use crate::polar::{CartesianGrid, Image};
use crate::registration::{row_spans, warp_slice_pair_within, Motion2};

/// Errors of the enhancement (sizes and parameters; never data-dependent).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum EnhanceError {
    #[error("enhancement needs at least one frame per image, got n = {0}")]
    BadFrameCount(usize),
    #[error("image of {rows}x{cols} pixels given to an enhancer for {grid_rows}x{grid_cols}")]
    SizeMismatch {
        rows: usize,
        cols: usize,
        grid_rows: usize,
        grid_cols: usize,
    },
    #[error("frame {index}: motion is not finite")]
    BadMotion { index: usize },
}

/// Default number of frames per enhanced image (the paper: 3).
pub const DEFAULT_FRAMES: usize = 3;

/// An enhanced image in the newest frame's coordinates.
#[derive(Debug, Clone, PartialEq)]
pub struct Enhanced {
    /// Average intensity (raw sample units); 0 where `weight` is below `min_weight`.
    pub image: Image,
    /// Fraction of the frames covering each pixel, 0..1 (1 where every frame covers it,
    /// fractional at the edges that moved, 0 outside).
    pub weight: Image,
    /// Frames averaged.
    pub frames: usize,
}

/// Averages `frames` (oldest first) into the last one's coordinates. `motions[i]` is the pose of
/// frame `i` in frame `i - 1` (a [`crate::registration::Registration::motion`]); `motions[0]`
/// is ignored. Pixels covered by less than `min_weight` frames (a count, not a fraction) are 0.
pub fn average_registered(
    frames: &[&Image],
    motions: &[Motion2],
    mask: &Image,
    grid: &CartesianGrid,
    min_weight: f32,
) -> Result<Enhanced, EnhanceError> {
    let n = frames.len();
    if n == 0 || motions.len() != n {
        return Err(EnhanceError::BadFrameCount(n));
    }
    let check = |img: &Image| {
        if img.rows != grid.rows || img.cols != grid.cols || img.data.len() != grid.rows * grid.cols
        {
            Err(EnhanceError::SizeMismatch {
                rows: img.rows,
                cols: img.cols,
                grid_rows: grid.rows,
                grid_cols: grid.cols,
            })
        } else {
            Ok(())
        }
    };
    check(mask)?;
    for f in frames {
        check(f)?;
    }
    for (i, m) in motions.iter().enumerate().skip(1) {
        if !m.is_finite() {
            return Err(EnhanceError::BadMotion { index: i });
        }
    }
    let npx = grid.rows * grid.cols;
    let mut sum = frames[n - 1].data.clone();
    let mut weight = mask.data.clone();
    // Outside the newest fan: nothing (older frames may reach there, but the image is the
    // newest frame's view).
    for (s, &m) in sum.iter_mut().zip(&mask.data) {
        if m == 0.0 {
            *s = 0.0;
        }
    }
    let mut tmp = vec![0.0f32; npx];
    let mut tmp_w = vec![0.0f32; npx];
    // Only the newest frame's fan is computed: the enhanced image lives there.
    let spans = row_spans(mask);
    // Pose of the newest frame in frame i, built from the newest backwards.
    let mut pose = Motion2::IDENTITY;
    for i in (0..n - 1).rev() {
        pose = motions[i + 1].then(&pose);
        warp_slice_pair_within(
            [&frames[i].data, &mask.data],
            grid,
            &pose,
            [&mut tmp, &mut tmp_w],
            &spans,
        );
        for (s, t) in sum.iter_mut().zip(&tmp) {
            *s += t;
        }
        for (w, t) in weight.iter_mut().zip(&tmp_w) {
            *w += t;
        }
    }
    let floor = min_weight.max(1e-3);
    let inv_n = 1.0 / n as f32;
    for (s, w) in sum.iter_mut().zip(weight.iter_mut()) {
        *s = if *w >= floor { *s / *w } else { 0.0 };
        *w *= inv_n;
    }
    Ok(Enhanced {
        image: Image {
            rows: grid.rows,
            cols: grid.cols,
            data: sum,
        },
        weight: Image {
            rows: grid.rows,
            cols: grid.cols,
            data: weight,
        },
        frames: n,
    })
}

/// Streaming enhancement: frames are pushed one by one with the motion from the previous
/// one; every `n`-th frame completes a batch and [`Enhancer::push`] returns its enhanced image
/// (non-overlapping batches, the paper's "an enhanced image every 3 frames").
#[derive(Debug, Clone)]
pub struct Enhancer {
    n: usize,
    grid: CartesianGrid,
    mask: Image,
    min_weight: f32,
    frames: VecDeque<(Image, Motion2)>,
}

impl Enhancer {
    /// An enhancer of `n` frames per image on `grid`; `mask` = the valid fan area (1 inside,
    /// [`crate::polar::PolarToCartesian::mask`]). Output pixels covered by less than half a
    /// frame are 0.
    pub fn new(grid: &CartesianGrid, mask: &Image, n: usize) -> Result<Enhancer, EnhanceError> {
        if n == 0 {
            return Err(EnhanceError::BadFrameCount(n));
        }
        if mask.rows != grid.rows
            || mask.cols != grid.cols
            || mask.data.len() != grid.rows * grid.cols
        {
            return Err(EnhanceError::SizeMismatch {
                rows: mask.rows,
                cols: mask.cols,
                grid_rows: grid.rows,
                grid_cols: grid.cols,
            });
        }
        Ok(Enhancer {
            n,
            grid: *grid,
            mask: mask.clone(),
            min_weight: 0.5,
            frames: VecDeque::with_capacity(n + 1),
        })
    }

    /// Frames per enhanced image.
    pub fn frames_per_image(&self) -> usize {
        self.n
    }

    /// Frames buffered in the current batch (0..n-1 between calls to `push`).
    pub fn len(&self) -> usize {
        self.frames.len()
    }

    /// Whether the current batch is empty.
    pub fn is_empty(&self) -> bool {
        self.frames.is_empty()
    }

    /// Adds the newest frame. `prev_to_this` = pose of this frame in the previously pushed one
    /// (a [`crate::registration::Registration::motion`]); `None` (motion unknown, e.g. after a
    /// gap or a skipped frame) drops the batch in progress and starts a new one with this
    /// frame. Returns the enhanced image, in this frame's coordinates, when this frame
    /// completes a batch of `n`.
    pub fn push(
        &mut self,
        frame: &Image,
        prev_to_this: Option<&Motion2>,
    ) -> Result<Option<Enhanced>, EnhanceError> {
        if frame.rows != self.grid.rows
            || frame.cols != self.grid.cols
            || frame.data.len() != self.grid.rows * self.grid.cols
        {
            return Err(EnhanceError::SizeMismatch {
                rows: frame.rows,
                cols: frame.cols,
                grid_rows: self.grid.rows,
                grid_cols: self.grid.cols,
            });
        }
        let motion = match prev_to_this {
            Some(m) if !m.is_finite() => {
                return Err(EnhanceError::BadMotion {
                    index: self.frames.len(),
                })
            }
            Some(m) => *m,
            None => {
                self.frames.clear();
                Motion2::IDENTITY
            }
        };
        self.frames.push_back((frame.clone(), motion));
        if self.frames.len() < self.n {
            return Ok(None);
        }
        let out = self.current();
        self.frames.clear();
        Ok(out)
    }

    /// Drops the batch in progress.
    pub fn reset(&mut self) {
        self.frames.clear();
    }

    /// The average of the frames buffered so far (fewer than `n`), or `None` when empty.
    pub fn current(&self) -> Option<Enhanced> {
        if self.frames.is_empty() {
            return None;
        }
        let frames: Vec<&Image> = self.frames.iter().map(|(f, _)| f).collect();
        let motions: Vec<Motion2> = self.frames.iter().map(|(_, m)| *m).collect();
        // Sizes and motions were checked on push, so this cannot fail.
        average_registered(&frames, &motions, &self.mask, &self.grid, self.min_weight).ok()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::polar::synthetic::{SeabedTexture, SyntheticSonar};
    use crate::polar::PolarToCartesian;
    use crate::registration::{Registrar, RegistrationConfig};

    fn apply(pose: (f64, f64, f64), m: &Motion2) -> (f64, f64, f64) {
        let (s, c) = pose.2.sin_cos();
        (
            pose.0 + c * m.dx_m - s * m.dy_m,
            pose.1 + s * m.dx_m + c * m.dy_m,
            pose.2 + m.dtheta_rad,
        )
    }

    /// Noise standard deviation of `img` against the clean reference over `sel` pixels.
    fn noise_std(img: &Image, clean: &Image, sel: &[bool]) -> f64 {
        let (mut s1, mut s2, mut n) = (0.0, 0.0, 0.0);
        for ((&keep, &v), &c) in sel.iter().zip(&img.data).zip(&clean.data) {
            if keep {
                let d = (v - c) as f64;
                s1 += d;
                s2 += d * d;
                n += 1.0;
            }
        }
        (s2 / n - (s1 / n).powi(2)).sqrt()
    }

    #[test]
    fn snr_gain_of_three_registered_frames_is_about_sqrt3() {
        let mut sonar = SyntheticSonar::aris_like(128, 500);
        sonar.speckle = 0.6;
        let tex = SeabedTexture::new(5, (-0.5, 4.5), (-2.0, 2.0), 0.005);
        let p2c = PolarToCartesian::new(&sonar.bearings_rad, 500, 1.0, 3.5, None).unwrap();
        let g = *p2c.grid();
        let mut reg = Registrar::new(&p2c, RegistrationConfig::default()).unwrap();
        let steps = [
            Motion2::new(0.0, 0.0, 0.0),
            Motion2::new(0.0171, 0.0043, 0.4f64.to_radians()),
            Motion2::new(0.0133, -0.0061, -0.3f64.to_radians()),
        ];
        let mut pose = (0.5, 0.2, 0.1);
        let mut enh = Enhancer::new(&g, p2c.mask(), 3).unwrap();
        let mut prev: Option<Image> = None;
        let mut newest_clean = Image::default();
        let mut newest_noisy = Image::default();
        let mut out = None;
        for (k, st) in steps.iter().enumerate() {
            pose = apply(pose, st);
            let noisy = p2c
                .to_image(&sonar.render(&tex, pose, 900 + k as u64))
                .unwrap();
            let motion = prev
                .as_ref()
                .map(|p| reg.register(p, &noisy, None).unwrap().motion);
            out = enh.push(&noisy, motion.as_ref()).unwrap();
            assert_eq!(out.is_some(), k == 2);
            prev = Some(noisy.clone());
            newest_clean = p2c
                .to_image(&sonar.render_with(&tex, pose, 0, 0.0))
                .unwrap();
            newest_noisy = noisy;
        }
        assert!(enh.is_empty());
        let e = out.unwrap();
        assert_eq!(e.frames, 3);
        // Pixels covered by all three frames, inside the newest mask.
        let sel: Vec<bool> = (0..g.rows * g.cols)
            .map(|i| p2c.mask().data[i] > 0.0 && e.weight.data[i] > 0.999)
            .collect();
        assert!(sel.iter().filter(|&&b| b).count() > 100_000);
        let single = noise_std(&newest_noisy, &newest_clean, &sel);
        let averaged = noise_std(&e.image, &newest_clean, &sel);
        let gain = single / averaged;
        eprintln!("noise std: single {single:.2}, enhanced {averaged:.2}, SNR gain {gain:.2} (sqrt 3 = 1.73)");
        assert!(gain > 1.5 && gain < 2.3, "SNR gain {gain:.2}");
    }

    #[test]
    fn misregistration_would_lose_the_gain() {
        // The same frames averaged with wrong motions: the gain must collapse (the test above
        // can therefore fail).
        let mut sonar = SyntheticSonar::aris_like(64, 250);
        sonar.speckle = 0.6;
        let tex = SeabedTexture::new(8, (-0.5, 4.5), (-2.0, 2.0), 0.01);
        let p2c = PolarToCartesian::new(&sonar.bearings_rad, 250, 1.0, 3.5, None).unwrap();
        let g = *p2c.grid();
        let m = Motion2::new(0.05, 0.02, 1f64.to_radians());
        let p0 = (0.5, 0.2, 0.1);
        let p1 = apply(p0, &m);
        let a = p2c.to_image(&sonar.render(&tex, p0, 1)).unwrap();
        let b = p2c.to_image(&sonar.render(&tex, p1, 2)).unwrap();
        let clean = p2c.to_image(&sonar.render_with(&tex, p1, 0, 0.0)).unwrap();
        let good =
            average_registered(&[&a, &b], &[Motion2::IDENTITY, m], p2c.mask(), &g, 0.5).unwrap();
        let bad = average_registered(
            &[&a, &b],
            &[Motion2::IDENTITY, Motion2::IDENTITY],
            p2c.mask(),
            &g,
            0.5,
        )
        .unwrap();
        let sel: Vec<bool> = (0..g.rows * g.cols)
            .map(|i| good.weight.data[i] > 0.999 && bad.weight.data[i] > 0.999)
            .collect();
        let eg = noise_std(&good.image, &clean, &sel);
        let eb = noise_std(&bad.image, &clean, &sel);
        assert!(eb > 1.3 * eg, "good {eg:.2} bad {eb:.2}");
    }

    #[test]
    fn bad_inputs_are_errors_and_batches_restart() {
        let p2c = PolarToCartesian::new(
            &crate::polar::synthetic::uneven_bearings(16, 10.0),
            50,
            1.0,
            2.0,
            None,
        )
        .unwrap();
        let g = *p2c.grid();
        assert!(Enhancer::new(&g, p2c.mask(), 0).is_err());
        let mut e = Enhancer::new(&g, p2c.mask(), 2).unwrap();
        assert!(e.current().is_none());
        assert!(e.push(&Image::new(3, 3), None).is_err());
        let z = Image::new(g.rows, g.cols);
        assert!(e.push(&z, None).unwrap().is_none());
        assert!(e.push(&z, Some(&Motion2::new(f64::NAN, 0.0, 0.0))).is_err());
        // An unknown motion restarts the batch: two more frames are needed.
        assert!(e.push(&z, None).unwrap().is_none());
        let done = e
            .push(&z, Some(&Motion2::new(0.01, 0.0, 0.0)))
            .unwrap()
            .unwrap();
        assert_eq!(done.frames, 2);
        assert!(done.weight.data.iter().all(|w| (0.0..=1.0).contains(w)));
        assert!(e.is_empty());
        assert!(average_registered(&[], &[], p2c.mask(), &g, 0.5).is_err());
    }
}
