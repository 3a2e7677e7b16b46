//! Polar FLS frames to a Cartesian fan image, with the real (uneven) beam bearings.
//!
//! Input: bus layout `samples[sample * num_beams + beam]`, sample `i` at slant range
//! `range_start_m + (i + 0.5) * dr` with `dr = (range_end_m - range_start_m) / num_samples`,
//! beam `b` at bearing `bearings_rad[b]` (positive to starboard; any strictly monotonic order,
//! the bus has beam 0 right-most = largest bearing).
//!
//! Output image axes (see [`CartesianGrid`]): **row 0 is the far edge** (largest forward `x`),
//! rows increase towards the sonar; **column 0 is the port-most**, columns increase to
//! starboard — the usual sonar display, forward up. Coordinates are metres in the sonar's own
//! fan plane: `x` along the sonar axis (forward), `y` to starboard; a return at slant range
//! `r` and bearing `theta` is drawn at `(r cos theta, r sin theta)` (no ground projection).
//!
//! [`PolarToCartesian`] precomputes, for every pixel inside the fan, the four polar neighbours
//! and bilinear weights (in range and in fractional beam index, obtained from the bearing
//! table), so converting a frame is one gather per valid pixel.

use catena_bus::msg::FlsFrameHeader;

/// Errors building a polar-to-Cartesian map or converting a frame.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PolarError {
    /// Fewer than 2 beams or 2 samples: nothing to interpolate.
    #[error(
        "FLS geometry: need at least 2 beams and 2 samples, got {beams} beams x {samples} samples"
    )]
    TooFew { beams: usize, samples: usize },
    /// The range window is not `0 <= start < end`, finite.
    #[error("FLS geometry: bad range window {start_m} .. {end_m} m")]
    BadRange { start_m: f64, end_m: f64 },
    /// A bearing is not finite, not within +-90 deg, or the table is not strictly monotonic.
    #[error("FLS geometry: beam bearing table is invalid at beam {beam}: {why}")]
    BadBearings { beam: usize, why: &'static str },
    /// The header announces more beams than its bearing table holds.
    #[error("FLS header announces {beams} beams, at most {max} are supported")]
    TooManyBeams { beams: usize, max: usize },
    /// The requested resolution is not a positive finite number.
    #[error("Cartesian resolution {0} m is not a positive finite number")]
    BadResolution(f64),
    /// The Cartesian image would be unreasonably large.
    #[error("Cartesian image of {rows}x{cols} pixels exceeds the limit of {max} pixels (resolution too fine?)")]
    TooLarge {
        rows: usize,
        cols: usize,
        max: usize,
    },
    /// The frame's sample count does not match the geometry.
    #[error("FLS frame holds {actual} samples, the geometry expects {expected} ({beams} beams x {samples} samples)")]
    BadFrameSize {
        expected: usize,
        actual: usize,
        beams: usize,
        samples: usize,
    },
}

/// Largest Cartesian image [`PolarToCartesian::new`] accepts, pixels.
pub const MAX_PIXELS: usize = 32 * 1024 * 1024;

/// A row-major f32 image, `data[row * cols + col]`.
#[derive(Debug, Clone, PartialEq, Default)]
pub struct Image {
    pub rows: usize,
    pub cols: usize,
    pub data: Vec<f32>,
}

impl Image {
    /// A zero image.
    pub fn new(rows: usize, cols: usize) -> Image {
        Image {
            rows,
            cols,
            data: vec![0.0; rows * cols],
        }
    }

    /// Pixel `(row, col)`; panics when out of bounds like slice indexing (callers index
    /// images they built).
    #[inline]
    pub fn get(&self, row: usize, col: usize) -> f32 {
        self.data[row * self.cols + col]
    }

    /// Bilinear sample at fractional `(row, col)`; 0 outside the image.
    #[inline]
    pub fn sample_bilinear(&self, row: f64, col: f64) -> f32 {
        if !(row >= 0.0 && col >= 0.0) {
            return 0.0;
        }
        let r0 = row.floor() as usize;
        let c0 = col.floor() as usize;
        if r0 + 1 >= self.rows || c0 + 1 >= self.cols {
            // exact last row/column still interpolates
            if r0 < self.rows && c0 < self.cols && row == r0 as f64 && col == c0 as f64 {
                return self.get(r0, c0);
            }
            return 0.0;
        }
        let fr = (row - r0 as f64) as f32;
        let fc = (col - c0 as f64) as f32;
        let i = r0 * self.cols + c0;
        let a = self.data[i];
        let b = self.data[i + 1];
        let c = self.data[i + self.cols];
        let d = self.data[i + self.cols + 1];
        (1.0 - fr) * ((1.0 - fc) * a + fc * b) + fr * ((1.0 - fc) * c + fc * d)
    }

    /// Resizes to `rows x cols` and zeroes every pixel.
    pub fn reset(&mut self, rows: usize, cols: usize) {
        self.rows = rows;
        self.cols = cols;
        self.data.clear();
        self.data.resize(rows * cols, 0.0);
    }
}

/// Placement of the Cartesian image in the sonar frame (metres, see the module doc).
/// Pixel centres are at integer `(row, col)`: `x_m = x_top_m - row * resolution_m`,
/// `y_m = y_left_m + col * resolution_m`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CartesianGrid {
    pub rows: usize,
    pub cols: usize,
    /// Pixel size, m (square pixels).
    pub resolution_m: f64,
    /// Forward coordinate of the centre of row 0 (the far edge), m.
    pub x_top_m: f64,
    /// Starboard coordinate of the centre of column 0 (the port edge, usually negative), m.
    pub y_left_m: f64,
}

impl CartesianGrid {
    /// Sonar-frame position `(x_fwd_m, y_stbd_m)` of fractional pixel `(row, col)`.
    #[inline]
    pub fn pixel_to_sonar(&self, row: f64, col: f64) -> (f64, f64) {
        (
            self.x_top_m - row * self.resolution_m,
            self.y_left_m + col * self.resolution_m,
        )
    }

    /// Fractional pixel `(row, col)` of sonar-frame position `(x_fwd_m, y_stbd_m)`.
    #[inline]
    pub fn sonar_to_pixel(&self, x_m: f64, y_m: f64) -> (f64, f64) {
        (
            (self.x_top_m - x_m) / self.resolution_m,
            (y_m - self.y_left_m) / self.resolution_m,
        )
    }

    /// Fractional pixel of the sonar origin (outside the image, below its bottom edge).
    pub fn origin_pixel(&self) -> (f64, f64) {
        self.sonar_to_pixel(0.0, 0.0)
    }
}

/// The valid area of a fan: slant range in `[range_start_m, range_end_m]`, bearing between the
/// outermost beam centres.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct FanShape {
    pub range_start_m: f64,
    pub range_end_m: f64,
    pub bearing_min_rad: f64,
    pub bearing_max_rad: f64,
}

impl FanShape {
    /// Whether sonar-frame point `(x, y)` (m) is inside the fan.
    pub fn contains(&self, x_m: f64, y_m: f64) -> bool {
        self.inner_distance_m(x_m, y_m) >= 0.0
    }

    /// Distance from `(x, y)` to the fan's boundary, m: positive inside, negative outside
    /// (outside it is a lower bound of the true distance; only its sign is meant to be used).
    pub fn inner_distance_m(&self, x_m: f64, y_m: f64) -> f64 {
        let r = x_m.hypot(y_m);
        let th = y_m.atan2(x_m);
        let d_near = r - self.range_start_m;
        let d_far = self.range_end_m - r;
        // Perpendicular distance to the radial edges (exact while the angle difference is
        // below 90 deg, which holds for sonar fans).
        let d_left = r
            * (th - self.bearing_min_rad)
                .min(std::f64::consts::FRAC_PI_2)
                .sin();
        let d_right = r
            * (self.bearing_max_rad - th)
                .min(std::f64::consts::FRAC_PI_2)
                .sin();
        d_near.min(d_far).min(d_left).min(d_right)
    }
}

/// Bilinear gather of one valid pixel: the polar sample `base = s0 * num_beams + b0` and its
/// neighbours `+1` (next beam), `+num_beams` (next sample), with weights `fr` (range) and `fb`
/// (beam).
#[derive(Debug, Clone, Copy)]
struct Tap {
    base: u32,
    fr: f32,
    fb: f32,
}

/// A run of valid pixels in one image row: columns `col0..col0 + len`, taps `tap0..tap0 + len`.
#[derive(Debug, Clone, Copy)]
struct Span {
    row: u32,
    col0: u32,
    len: u32,
    tap0: u32,
}

/// Precomputed polar-to-Cartesian map for one FLS geometry and resolution.
#[derive(Debug, Clone)]
pub struct PolarToCartesian {
    grid: CartesianGrid,
    fan: FanShape,
    num_beams: usize,
    num_samples: usize,
    range_start_m: f64,
    range_end_m: f64,
    bearings_rad: Vec<f32>,
    spans: Vec<Span>,
    taps: Vec<Tap>,
    mask: Image,
}

impl PolarToCartesian {
    /// Builds the map for `bearings_rad.len()` beams of `num_samples` samples over the range
    /// window, at `resolution_m` per pixel (`None` = the range resolution).
    pub fn new(
        bearings_rad: &[f32],
        num_samples: usize,
        range_start_m: f64,
        range_end_m: f64,
        resolution_m: Option<f64>,
    ) -> Result<PolarToCartesian, PolarError> {
        let nb = bearings_rad.len();
        if nb < 2 || num_samples < 2 {
            return Err(PolarError::TooFew {
                beams: nb,
                samples: num_samples,
            });
        }
        if !(range_start_m.is_finite()
            && range_end_m.is_finite()
            && range_start_m >= 0.0
            && range_end_m > range_start_m)
        {
            return Err(PolarError::BadRange {
                start_m: range_start_m,
                end_m: range_end_m,
            });
        }
        for (b, &v) in bearings_rad.iter().enumerate() {
            if !v.is_finite() || v.abs() >= std::f32::consts::FRAC_PI_2 {
                return Err(PolarError::BadBearings {
                    beam: b,
                    why: "not a finite angle within +-90 deg",
                });
            }
        }
        let increasing = bearings_rad[1] > bearings_rad[0];
        for b in 1..nb {
            let ok = if increasing {
                bearings_rad[b] > bearings_rad[b - 1]
            } else {
                bearings_rad[b] < bearings_rad[b - 1]
            };
            if !ok {
                return Err(PolarError::BadBearings {
                    beam: b,
                    why: "bearings are not strictly monotonic",
                });
            }
        }
        let dr = (range_end_m - range_start_m) / num_samples as f64;
        let res = resolution_m.unwrap_or(dr);
        if !(res.is_finite() && res > 0.0) {
            return Err(PolarError::BadResolution(res));
        }
        // Bearings in ascending order with their (fractional) beam index.
        let asc: Vec<(f64, f64)> = if increasing {
            bearings_rad
                .iter()
                .enumerate()
                .map(|(b, &v)| (v as f64, b as f64))
                .collect()
        } else {
            bearings_rad
                .iter()
                .enumerate()
                .rev()
                .map(|(b, &v)| (v as f64, b as f64))
                .collect()
        };
        let th_min = asc[0].0;
        let th_max = asc[nb - 1].0;
        let fan = FanShape {
            range_start_m,
            range_end_m,
            bearing_min_rad: th_min,
            bearing_max_rad: th_max,
        };
        // Bounding box of the fan.
        let cos_far = if th_min <= 0.0 && th_max >= 0.0 {
            1.0
        } else {
            th_min.cos().max(th_max.cos())
        };
        let x_max = range_end_m * cos_far;
        let x_min = range_start_m * th_min.cos().min(th_max.cos());
        let y_min = if th_min < 0.0 {
            range_end_m * th_min.sin()
        } else {
            range_start_m * th_min.sin()
        };
        let y_max = if th_max > 0.0 {
            range_end_m * th_max.sin()
        } else {
            range_start_m * th_max.sin()
        };
        let rows_f = ((x_max - x_min) / res).floor() + 1.0;
        let cols_f = ((y_max - y_min) / res).floor() + 1.0;
        // (NaN-safe: anything but a finite product within the limit is refused.)
        let pixels = rows_f * cols_f;
        if pixels.is_nan() || pixels > MAX_PIXELS as f64 {
            return Err(PolarError::TooLarge {
                rows: rows_f.min(usize::MAX as f64) as usize,
                cols: cols_f.min(usize::MAX as f64) as usize,
                max: MAX_PIXELS,
            });
        }
        let (rows, cols) = (rows_f as usize, cols_f as usize);
        let grid = CartesianGrid {
            rows,
            cols,
            resolution_m: res,
            x_top_m: x_max,
            y_left_m: y_min,
        };
        let mut mask = Image::new(rows, cols);
        let mut spans = Vec::new();
        let mut taps = Vec::new();
        let ns = num_samples;
        for row in 0..rows {
            let mut open: Option<Span> = None;
            for col in 0..cols {
                let (x, y) = grid.pixel_to_sonar(row as f64, col as f64);
                let r = x.hypot(y);
                let th = y.atan2(x);
                let inside = r >= range_start_m && r <= range_end_m && th >= th_min && th <= th_max;
                if !inside {
                    if let Some(s) = open.take() {
                        spans.push(s);
                    }
                    continue;
                }
                // Fractional beam index from the bearing table (linear between beam centres).
                let j = match asc.partition_point(|&(v, _)| v <= th) {
                    0 => 0,
                    k => (k - 1).min(nb - 2),
                };
                let (t0, b0) = asc[j];
                let (t1, b1) = asc[j + 1];
                let t = ((th - t0) / (t1 - t0)).clamp(0.0, 1.0);
                let fbi = b0 + t * (b1 - b0);
                let bi = (fbi.floor() as usize).min(nb - 2);
                let fb = (fbi - bi as f64).clamp(0.0, 1.0);
                // Fractional sample index: centres at (i + 0.5) dr.
                let si = ((r - range_start_m) / dr - 0.5).clamp(0.0, (ns - 1) as f64);
                let s0 = (si.floor() as usize).min(ns - 2);
                let fr = (si - s0 as f64).clamp(0.0, 1.0);
                let span = open.get_or_insert(Span {
                    row: row as u32,
                    col0: col as u32,
                    len: 0,
                    tap0: taps.len() as u32,
                });
                span.len += 1;
                taps.push(Tap {
                    base: (s0 * nb + bi) as u32,
                    fr: fr as f32,
                    fb: fb as f32,
                });
                mask.data[row * cols + col] = 1.0;
            }
            if let Some(s) = open.take() {
                spans.push(s);
            }
        }
        Ok(PolarToCartesian {
            grid,
            fan,
            num_beams: nb,
            num_samples,
            range_start_m,
            range_end_m,
            bearings_rad: bearings_rad.to_vec(),
            spans,
            taps,
            mask,
        })
    }

    /// Builds the map for the geometry announced by an FLS frame header.
    pub fn from_header(
        h: &FlsFrameHeader,
        resolution_m: Option<f64>,
    ) -> Result<PolarToCartesian, PolarError> {
        let nb = h.num_beams as usize;
        if nb > h.beam_bearing_rad.len() {
            return Err(PolarError::TooManyBeams {
                beams: nb,
                max: h.beam_bearing_rad.len(),
            });
        }
        PolarToCartesian::new(
            &h.beam_bearing_rad[..nb],
            h.num_samples as usize,
            h.range_start_m,
            h.range_end_m,
            resolution_m,
        )
    }

    /// Whether a frame with this header can be converted with this map (same beams, samples,
    /// range window and bearing table); rebuild the map when it returns false.
    pub fn matches(&self, h: &FlsFrameHeader) -> bool {
        let nb = h.num_beams as usize;
        nb == self.num_beams
            && nb <= h.beam_bearing_rad.len()
            && h.num_samples as usize == self.num_samples
            && h.range_start_m == self.range_start_m
            && h.range_end_m == self.range_end_m
            && h.beam_bearing_rad[..nb] == self.bearings_rad[..]
    }

    /// Image placement in the sonar frame.
    pub fn grid(&self) -> &CartesianGrid {
        &self.grid
    }

    /// The fan's valid area in the sonar frame.
    pub fn fan(&self) -> &FanShape {
        &self.fan
    }

    /// Valid-area mask: 1.0 on pixels inside the fan (those [`Self::convert`] fills), else 0.
    pub fn mask(&self) -> &Image {
        &self.mask
    }

    /// Number of beams and samples per beam the map expects.
    pub fn polar_size(&self) -> (usize, usize) {
        (self.num_beams, self.num_samples)
    }

    /// Smooth window over the fan: 0 outside, rising as a raised cosine over the first
    /// `taper_m` metres inside every edge, 1 deeper inside. Used to apodise the fan edges
    /// before Fourier transforms.
    pub fn apodised_mask(&self, taper_m: f64) -> Image {
        let mut w = Image::new(self.grid.rows, self.grid.cols);
        let taper = taper_m.max(1e-9);
        for span in &self.spans {
            let row = span.row as usize;
            for k in 0..span.len as usize {
                let col = span.col0 as usize + k;
                let (x, y) = self.grid.pixel_to_sonar(row as f64, col as f64);
                let d = self.fan.inner_distance_m(x, y);
                let t = (d / taper).clamp(0.0, 1.0);
                w.data[row * self.grid.cols + col] =
                    (0.5 - 0.5 * (std::f64::consts::PI * t).cos()) as f32;
            }
        }
        w
    }

    /// Converts one polar frame (bus layout, raw 0..255 intensities) into `out`, which is
    /// resized to the grid; pixels outside the fan are 0.
    pub fn convert(&self, samples: &[u8], out: &mut Image) -> Result<(), PolarError> {
        let expected = self.num_beams * self.num_samples;
        if samples.len() != expected {
            return Err(PolarError::BadFrameSize {
                expected,
                actual: samples.len(),
                beams: self.num_beams,
                samples: self.num_samples,
            });
        }
        out.reset(self.grid.rows, self.grid.cols);
        let nb = self.num_beams;
        let cols = self.grid.cols;
        for span in &self.spans {
            let start = span.row as usize * cols + span.col0 as usize;
            let dst = &mut out.data[start..start + span.len as usize];
            let taps = &self.taps[span.tap0 as usize..span.tap0 as usize + span.len as usize];
            for (d, t) in dst.iter_mut().zip(taps) {
                let i = t.base as usize;
                // Indices are within bounds by construction (s0 <= ns-2, b0 <= nb-2), and
                // `samples.len()` was checked above.
                let a = samples[i] as f32;
                let b = samples[i + 1] as f32;
                let c = samples[i + nb] as f32;
                let e = samples[i + nb + 1] as f32;
                let near = a + t.fb * (b - a);
                let far = c + t.fb * (e - c);
                *d = near + t.fr * (far - near);
            }
        }
        Ok(())
    }

    /// Converts one frame into a new image.
    pub fn to_image(&self, samples: &[u8]) -> Result<Image, PolarError> {
        let mut out = Image::default();
        self.convert(samples, &mut out)?;
        Ok(out)
    }
}

/// Synthetic sonar-like polar frames for tests and benchmarks: a persistent random seabed
/// texture (speckle-scale grain, larger patches and bright blobs) seen by a fan in the plane,
/// with independent multiplicative speckle noise per frame. Not a simulator (no chain, no 3-D
/// geometry, no ground truth of any world): the perception crate's own test fixture, which
/// keeps it independent of `catena-sim`. Deterministic for a given seed.
pub mod synthetic {
    /// SplitMix64: a tiny deterministic generator (no dependency needed for fixtures).
    #[derive(Debug, Clone)]
    pub struct SplitMix64(u64);

    impl SplitMix64 {
        pub fn new(seed: u64) -> SplitMix64 {
            SplitMix64(seed)
        }

        pub fn next_u64(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        /// Uniform in `[0, 1)`.
        pub fn uniform(&mut self) -> f64 {
            (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
        }

        /// Standard exponential (mean 1).
        pub fn exponential(&mut self) -> f64 {
            -(1.0 - self.uniform()).ln()
        }

        /// Standard normal (Box-Muller).
        pub fn normal(&mut self) -> f64 {
            let u = 1.0 - self.uniform();
            let v = self.uniform();
            (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
        }
    }

    /// Bearings of `nb` beams spread unevenly over `+-half_fov_deg` like the ARIS tables
    /// (slightly denser near the centre), beam 0 starboard-most (largest bearing), rad.
    pub fn uneven_bearings(nb: usize, half_fov_deg: f64) -> Vec<f32> {
        let den = (nb.max(2) - 1) as f64;
        (0..nb)
            .map(|b| {
                let u = 1.0 - 2.0 * b as f64 / den;
                (half_fov_deg * (0.9 * u + 0.1 * u * u * u)).to_radians() as f32
            })
            .collect()
    }

    /// A random reflectivity map of the seabed on a square grid in world metres
    /// (x north, y east), values around 1.
    #[derive(Debug, Clone)]
    pub struct SeabedTexture {
        cell_m: f64,
        x0_m: f64,
        y0_m: f64,
        nx: usize,
        ny: usize,
        data: Vec<f32>,
    }

    fn box_blur(data: &mut [f32], nx: usize, ny: usize, radius: usize, passes: usize) {
        let mut tmp = vec![0.0f32; data.len()];
        let w = (2 * radius + 1) as f32;
        for _ in 0..passes {
            // along y (contiguous)
            for ix in 0..nx {
                let row = &data[ix * ny..(ix + 1) * ny];
                let out = &mut tmp[ix * ny..(ix + 1) * ny];
                for (iy, o) in out.iter_mut().enumerate() {
                    let mut acc = 0.0;
                    for k in 0..=2 * radius {
                        let j = (iy + k).saturating_sub(radius).min(ny - 1);
                        acc += row[j];
                    }
                    *o = acc / w;
                }
            }
            // along x
            for ix in 0..nx {
                for iy in 0..ny {
                    let mut acc = 0.0;
                    for k in 0..=2 * radius {
                        let j = (ix + k).saturating_sub(radius).min(nx - 1);
                        acc += tmp[j * ny + iy];
                    }
                    data[ix * ny + iy] = acc / w;
                }
            }
        }
    }

    impl SeabedTexture {
        /// Texture over `[x_min, x_max] x [y_min, y_max]` m with `cell_m` cells.
        pub fn new(
            seed: u64,
            x_range_m: (f64, f64),
            y_range_m: (f64, f64),
            cell_m: f64,
        ) -> SeabedTexture {
            let nx = (((x_range_m.1 - x_range_m.0) / cell_m).ceil() as usize).max(2) + 1;
            let ny = (((y_range_m.1 - y_range_m.0) / cell_m).ceil() as usize).max(2) + 1;
            let mut rng = SplitMix64::new(seed);
            let mut fine: Vec<f32> = (0..nx * ny).map(|_| rng.normal() as f32).collect();
            let mut coarse: Vec<f32> = (0..nx * ny).map(|_| rng.normal() as f32).collect();
            box_blur(&mut fine, nx, ny, 1, 2);
            box_blur(&mut coarse, nx, ny, 8, 3);
            let sd = |v: &[f32]| {
                let m = v.iter().sum::<f32>() / v.len() as f32;
                (v.iter().map(|x| (x - m) * (x - m)).sum::<f32>() / v.len() as f32).sqrt()
            };
            let (sf, sc) = (sd(&fine).max(1e-6), sd(&coarse).max(1e-6));
            let mut data: Vec<f32> = fine
                .iter()
                .zip(&coarse)
                .map(|(f, c)| (1.0 + 0.35 * f / sf + 0.3 * c / sc).max(0.05))
                .collect();
            // Bright blobs (stones) of 2-8 cm.
            let area = (x_range_m.1 - x_range_m.0) * (y_range_m.1 - y_range_m.0);
            let nblobs = (area * 6.0) as usize;
            for _ in 0..nblobs {
                let bx = rng.uniform() * nx as f64;
                let by = rng.uniform() * ny as f64;
                let rad = (0.01 + 0.03 * rng.uniform()) / cell_m;
                let amp = (1.0 + 2.0 * rng.uniform()) as f32;
                let r = rad.ceil() as isize + 1;
                for dx in -r..=r {
                    for dy in -r..=r {
                        let ix = bx as isize + dx;
                        let iy = by as isize + dy;
                        if ix < 0 || iy < 0 || ix as usize >= nx || iy as usize >= ny {
                            continue;
                        }
                        let d2 = ((dx * dx + dy * dy) as f64) / (rad * rad);
                        if d2 < 1.0 {
                            data[ix as usize * ny + iy as usize] += amp * (1.0 - d2) as f32;
                        }
                    }
                }
            }
            SeabedTexture {
                cell_m,
                x0_m: x_range_m.0,
                y0_m: y_range_m.0,
                nx,
                ny,
                data,
            }
        }

        /// Reflectivity at world `(x, y)` m, bilinear; 0 outside the textured area.
        pub fn sample(&self, x_m: f64, y_m: f64) -> f32 {
            let fx = (x_m - self.x0_m) / self.cell_m;
            let fy = (y_m - self.y0_m) / self.cell_m;
            if !(fx >= 0.0 && fy >= 0.0) {
                return 0.0;
            }
            let (ix, iy) = (fx.floor() as usize, fy.floor() as usize);
            if ix + 1 >= self.nx || iy + 1 >= self.ny {
                return 0.0;
            }
            let (tx, ty) = ((fx - ix as f64) as f32, (fy - iy as f64) as f32);
            let i = ix * self.ny + iy;
            let a = self.data[i];
            let b = self.data[i + 1];
            let c = self.data[i + self.ny];
            let d = self.data[i + self.ny + 1];
            (1.0 - tx) * ((1.0 - ty) * a + ty * b) + tx * ((1.0 - ty) * c + ty * d)
        }
    }

    /// A fan looking at a [`SeabedTexture`] in the plane.
    #[derive(Debug, Clone)]
    pub struct SyntheticSonar {
        /// Bus order: beam 0 starboard-most.
        pub bearings_rad: Vec<f32>,
        pub num_samples: usize,
        pub range_start_m: f64,
        pub range_end_m: f64,
        /// Strength of the per-frame multiplicative speckle, 0 (none) .. 1 (fully developed,
        /// exponential intensity).
        pub speckle: f64,
        /// Grey level of reflectivity 1.
        pub gain: f64,
    }

    impl SyntheticSonar {
        /// An ARIS-3000-like fan: `nb` beams over +-15 deg, `ns` samples over 1..3.5 m.
        pub fn aris_like(nb: usize, ns: usize) -> SyntheticSonar {
            SyntheticSonar {
                bearings_rad: uneven_bearings(nb, 15.0),
                num_samples: ns,
                range_start_m: 1.0,
                range_end_m: 3.5,
                speckle: 0.3,
                gain: 70.0,
            }
        }

        /// Renders one polar frame (bus layout) for a sonar at world `(x, y)` m with heading
        /// `yaw_rad` (clockwise from north); `noise_seed` draws this frame's speckle.
        pub fn render(
            &self,
            tex: &SeabedTexture,
            pose: (f64, f64, f64),
            noise_seed: u64,
        ) -> Vec<u8> {
            self.render_with(tex, pose, noise_seed, self.speckle)
        }

        /// [`Self::render`] with an explicit speckle strength (0 = the noise-free frame).
        pub fn render_with(
            &self,
            tex: &SeabedTexture,
            pose: (f64, f64, f64),
            noise_seed: u64,
            speckle: f64,
        ) -> Vec<u8> {
            let nb = self.bearings_rad.len();
            let ns = self.num_samples;
            let dr = (self.range_end_m - self.range_start_m) / ns as f64;
            let (px, py, yaw) = pose;
            let (cy, sy) = (yaw.cos(), yaw.sin());
            let mut rng = SplitMix64::new(noise_seed);
            let mut out = vec![0u8; nb * ns];
            for b in 0..nb {
                // Lateral beam footprint: 3 taps over the beam spacing.
                let here = self.bearings_rad[b] as f64;
                let spacing = if b + 1 < nb {
                    (self.bearings_rad[b + 1] as f64 - here).abs()
                } else {
                    (here - self.bearings_rad[b - 1] as f64).abs()
                };
                let taps = [here - spacing / 3.0, here, here + spacing / 3.0];
                for s in 0..ns {
                    let r = self.range_start_m + (s as f64 + 0.5) * dr;
                    let mut v = 0.0f64;
                    for &th in &taps {
                        let (xs, ys) = (r * th.cos(), r * th.sin());
                        let (xw, yw) = (px + cy * xs - sy * ys, py + sy * xs + cy * ys);
                        v += tex.sample(xw, yw) as f64;
                    }
                    v /= 3.0;
                    let noise = 1.0 + speckle * (rng.exponential() - 1.0);
                    let g = self.gain * v * noise * (1.0 - 0.15 * (r - self.range_start_m));
                    out[s * nb + b] = g.round().clamp(0.0, 255.0) as u8;
                }
            }
            out
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Uneven bearings like the ARIS tables: denser at the centre, beam 0 starboard-most.
    fn uneven_bearings(nb: usize, half_fov_deg: f64) -> Vec<f32> {
        (0..nb)
            .map(|b| {
                let u = 1.0 - 2.0 * b as f64 / (nb - 1) as f64; // +1 .. -1
                let a = half_fov_deg * (0.8 * u + 0.2 * u * u * u);
                a.to_radians() as f32
            })
            .collect()
    }

    #[test]
    fn grid_round_trip_and_axes() {
        let p =
            PolarToCartesian::new(&uneven_bearings(32, 15.0), 200, 1.0, 3.5, Some(0.01)).unwrap();
        let g = *p.grid();
        // Row 0 is the far edge, column 0 the port edge.
        let (x0, y0) = g.pixel_to_sonar(0.0, 0.0);
        let (x1, y1) = g.pixel_to_sonar((g.rows - 1) as f64, (g.cols - 1) as f64);
        assert!(x0 > x1 && y0 < y1 && y0 < 0.0 && y1 > 0.0);
        assert!((x0 - 3.5).abs() < 1e-9);
        let (r, c) = g.sonar_to_pixel(2.1, -0.3);
        let (x, y) = g.pixel_to_sonar(r, c);
        assert!((x - 2.1).abs() < 1e-12 && (y + 0.3).abs() < 1e-12);
        let (orow, _) = g.origin_pixel();
        assert!(orow > g.rows as f64);
    }

    #[test]
    fn default_resolution_is_the_range_resolution() {
        let p = PolarToCartesian::new(&uneven_bearings(128, 15.0), 500, 1.0, 3.5, None).unwrap();
        let g = p.grid();
        assert!((g.resolution_m - 0.005).abs() < 1e-12);
        // 2.5 m window at +-15 deg: about 507 x 363 pixels.
        assert!((500..=515).contains(&g.rows), "rows {}", g.rows);
        assert!((355..=370).contains(&g.cols), "cols {}", g.cols);
    }

    #[test]
    fn mask_area_matches_the_fan_area() {
        let b = uneven_bearings(64, 14.0);
        let p = PolarToCartesian::new(&b, 400, 1.0, 3.5, Some(0.005)).unwrap();
        let span = (b[0] - b[63]) as f64;
        let area = 0.5 * span * (3.5f64.powi(2) - 1.0f64.powi(2));
        let px: f32 = p.mask().data.iter().sum();
        let got = px as f64 * 0.005 * 0.005;
        assert!(
            (got / area - 1.0).abs() < 0.01,
            "mask {got} m2 vs fan {area} m2"
        );
    }

    #[test]
    fn interpolation_is_exact_for_linear_functions_of_range_and_beam() {
        let nb = 48;
        let ns = 120;
        let bearings = uneven_bearings(nb, 12.0);
        let p = PolarToCartesian::new(&bearings, ns, 2.0, 5.0, Some(0.02)).unwrap();
        let g = *p.grid();
        let dr = 3.0 / ns as f64;
        // Linear in the sample index.
        let by_sample: Vec<u8> = (0..ns * nb).map(|i| (i / nb) as u8 * 2).collect();
        let img = p.to_image(&by_sample).unwrap();
        // Linear in the beam index.
        let by_beam: Vec<u8> = (0..ns * nb).map(|i| (i % nb) as u8 * 5).collect();
        let imb = p.to_image(&by_beam).unwrap();
        let mut checked = 0;
        for row in 0..g.rows {
            for col in 0..g.cols {
                if p.mask().get(row, col) == 0.0 {
                    assert_eq!(img.get(row, col), 0.0);
                    continue;
                }
                let (x, y) = g.pixel_to_sonar(row as f64, col as f64);
                let r = x.hypot(y);
                let th = y.atan2(x) as f32;
                let si = (r - 2.0) / dr - 0.5;
                if si > 0.0 && si < (ns - 1) as f64 {
                    let want = 2.0 * si;
                    assert!((img.get(row, col) as f64 - want).abs() < 1e-2);
                }
                // Fractional beam index by direct search (bearings decrease with the index).
                let k = (0..nb - 1)
                    .find(|&k| bearings[k] >= th && th >= bearings[k + 1])
                    .unwrap();
                let t = (bearings[k] - th) / (bearings[k] - bearings[k + 1]);
                let want_b = 5.0 * (k as f32 + t);
                assert!(
                    (imb.get(row, col) - want_b).abs() < 2e-2,
                    "{} vs {want_b}",
                    imb.get(row, col)
                );
                checked += 1;
            }
        }
        assert!(checked > 10_000);
    }

    #[test]
    fn point_target_lands_at_its_position() {
        let nb = 128;
        let ns = 500;
        let bearings = uneven_bearings(nb, 15.0);
        let p = PolarToCartesian::new(&bearings, ns, 1.0, 3.5, None).unwrap();
        let g = *p.grid();
        for &(s, b) in &[(100usize, 10usize), (400, 64), (250, 120)] {
            let mut frame = vec![0u8; ns * nb];
            frame[s * nb + b] = 255;
            let img = p.to_image(&frame).unwrap();
            let (imax, _) = img
                .data
                .iter()
                .enumerate()
                .fold((0, f32::MIN), |a, (i, &v)| if v > a.1 { (i, v) } else { a });
            let r = 1.0 + (s as f64 + 0.5) * 0.005;
            let th = bearings[b] as f64;
            let (wr, wc) = g.sonar_to_pixel(r * th.cos(), r * th.sin());
            let (gr, gc) = ((imax / g.cols) as f64, (imax % g.cols) as f64);
            assert!(
                (gr - wr).abs() <= 1.0 && (gc - wc).abs() <= 1.0,
                "target ({s},{b}): got ({gr},{gc}) want ({wr},{wc})"
            );
            // Beam 0 (starboard-most) ends up on the right half.
            if b < 20 {
                assert!(gc > g.cols as f64 / 2.0);
            }
        }
    }

    #[test]
    fn apodised_mask_is_smooth_and_inside_the_mask() {
        let p =
            PolarToCartesian::new(&uneven_bearings(64, 15.0), 250, 1.0, 3.5, Some(0.01)).unwrap();
        let w = p.apodised_mask(0.1);
        let mut full = 0;
        for (wv, mv) in w.data.iter().zip(&p.mask().data) {
            assert!(*wv >= 0.0 && *wv <= 1.0);
            if *mv == 0.0 {
                assert_eq!(*wv, 0.0);
            }
            if *wv > 0.999 {
                full += 1;
            }
        }
        assert!(full > 1000);
        // Along a row, neighbouring values differ by at most ~ pi/2 * res / taper.
        let g = p.grid();
        for row in 0..g.rows {
            for col in 1..g.cols {
                let d = (w.get(row, col) - w.get(row, col - 1)).abs();
                assert!(d < 0.2, "jump {d} at ({row},{col})");
            }
        }
    }

    #[test]
    fn bad_geometry_and_frames_are_errors() {
        let b = uneven_bearings(16, 10.0);
        assert!(matches!(
            PolarToCartesian::new(&b[..1], 100, 1.0, 2.0, None),
            Err(PolarError::TooFew { .. })
        ));
        assert!(matches!(
            PolarToCartesian::new(&b, 100, 2.0, 1.0, None),
            Err(PolarError::BadRange { .. })
        ));
        assert!(matches!(
            PolarToCartesian::new(&b, 100, f64::NAN, 1.0, None),
            Err(PolarError::BadRange { .. })
        ));
        let mut nm = b.clone();
        nm[5] = nm[7];
        assert!(matches!(
            PolarToCartesian::new(&nm, 100, 1.0, 2.0, None),
            Err(PolarError::BadBearings { beam: 6, .. })
        ));
        nm[5] = f32::NAN;
        assert!(matches!(
            PolarToCartesian::new(&nm, 100, 1.0, 2.0, None),
            Err(PolarError::BadBearings { .. })
        ));
        assert!(matches!(
            PolarToCartesian::new(&b, 100, 1.0, 2.0, Some(0.0)),
            Err(PolarError::BadResolution(_))
        ));
        assert!(matches!(
            PolarToCartesian::new(&b, 100, 1.0, 200.0, Some(1e-4)),
            Err(PolarError::TooLarge { .. })
        ));
        let p = PolarToCartesian::new(&b, 100, 1.0, 2.0, None).unwrap();
        let mut out = Image::default();
        assert!(matches!(
            p.convert(&[0u8; 1599], &mut out),
            Err(PolarError::BadFrameSize { expected: 1600, .. })
        ));
    }

    #[test]
    fn header_geometry_round_trip() {
        let mut h = FlsFrameHeader::default();
        let b = uneven_bearings(40, 12.0);
        h.num_beams = 40;
        h.num_samples = 300;
        h.range_start_m = 1.0;
        h.range_end_m = 4.0;
        h.beam_bearing_rad[..40].copy_from_slice(&b);
        let p = PolarToCartesian::from_header(&h, None).unwrap();
        assert!(p.matches(&h));
        h.range_end_m = 4.5;
        assert!(!p.matches(&h));
        h.num_beams = 200; // more than the bus can hold: an error, not a panic
        assert!(matches!(
            PolarToCartesian::from_header(&h, None),
            Err(PolarError::TooManyBeams { .. })
        ));
        assert!(!p.matches(&h));
    }
}
