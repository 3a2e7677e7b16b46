//! Real-input 2-D FFTs on `rustfft`, with cached plans and scratch buffers.
//!
//! [`Fft2`] transforms a real `rows x cols` f32 image (row-major, `data[row * cols + col]`) into
//! its half spectrum ([`Spectrum`]: the non-negative column frequencies `0..=cols/2`, all row
//! frequencies; the other half follows from Hermitian symmetry) and back. Both directions pack
//! two real rows into one complex FFT and transform only `cols/2 + 1` columns, so a real
//! transform costs about half a complex one. Sizes should be "fast" (products of 2, 3 and 5,
//! see [`fast_size`]); smaller images are zero-padded at the bottom and right
//! ([`Fft2::forward_padded`]).
//!
//! Conventions: the forward transform is unnormalised, `S(kr, kc) = sum_{r,c} x(r, c)
//! exp(-2 pi i (kr r / rows + kc c / cols))`; [`Fft2::inverse`] divides by `rows * cols`, so
//! `inverse(forward(x)) == x`. Correlation: `inverse(&fa.multiply_conj(&fb))[d] =
//! sum_x a(x + d) b(x)` (circular, `d` a (row, col) displacement taken modulo the size), so
//! when `a(x) = b(x - s)` the peak is at `d = s`, and for a template `b` the peak is the
//! template's top-left position in `a`.

use std::sync::Arc;

use rustfft::num_complex::Complex32;
use rustfft::{Fft, FftPlanner};

/// Errors of the FFT helpers (sizes only; they never see untrusted data otherwise).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum FftError {
    /// A zero-sized transform was requested.
    #[error("FFT size {rows}x{cols}: both dimensions must be at least 1")]
    EmptySize { rows: usize, cols: usize },
    /// An input buffer does not have the announced size.
    #[error("FFT input of {actual} values, expected {expected}")]
    BadLength { expected: usize, actual: usize },
    /// An image larger than the transform was given to `forward_padded`.
    #[error("image {img_rows}x{img_cols} does not fit in the {rows}x{cols} transform")]
    TooLarge {
        img_rows: usize,
        img_cols: usize,
        rows: usize,
        cols: usize,
    },
    /// Spectra of different transform sizes were combined.
    #[error("spectrum of size {a_rows}x{a_cols} combined with one of {b_rows}x{b_cols}")]
    SizeMismatch {
        a_rows: usize,
        a_cols: usize,
        b_rows: usize,
        b_cols: usize,
    },
}

/// A fast transform length `>= n` (`fast_size(0) == 1`): the smallest 3-smooth number
/// (`2^a 3^b`) `>= n` unless the smallest 5-smooth one (`2^a 3^b 5^c`) is more than 12.5%
/// shorter (rustfft's radix-2/3 kernels are markedly faster than radix-5: 288x384 takes about
/// 65% of the time of 288x375).
pub fn fast_size(n: usize) -> usize {
    let smooth = |primes: &[usize]| {
        let mut m = n.max(1);
        loop {
            let mut k = m;
            for &p in primes {
                while k.is_multiple_of(p) {
                    k /= p;
                }
            }
            if k == 1 {
                return m;
            }
            m += 1;
        }
    };
    let m3 = smooth(&[2, 3]);
    let m5 = smooth(&[2, 3, 5]);
    if m3 as f64 <= 1.125 * m5 as f64 {
        m3
    } else {
        m5
    }
}

/// Signed frequency index of bin `k` of an `n`-point DFT: `k` for `k <= n/2`, else `k - n`.
#[inline]
pub fn signed_freq(k: usize, n: usize) -> isize {
    if k <= n / 2 {
        k as isize
    } else {
        k as isize - n as isize
    }
}

/// Half spectrum of a real `rows x cols` image.
///
/// Stored column-frequency-major: `data[kc * rows + kr]` for `kc in 0..half_cols()` (=
/// `cols/2 + 1`) and `kr in 0..rows`. Bin `(kr, kc)` has frequency
/// `(signed_freq(kr, rows) / rows, kc / cols)` cycles per pixel (row, column).
#[derive(Debug, Clone, PartialEq)]
pub struct Spectrum {
    rows: usize,
    cols: usize,
    data: Vec<Complex32>,
}

impl Spectrum {
    /// An all-zero spectrum for a `rows x cols` transform.
    pub fn zeros(rows: usize, cols: usize) -> Spectrum {
        Spectrum {
            rows,
            cols,
            data: vec![Complex32::new(0.0, 0.0); (cols / 2 + 1) * rows],
        }
    }

    /// Rows of the transform (spatial size).
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns of the transform (spatial size).
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Number of stored column frequencies, `cols/2 + 1`.
    pub fn half_cols(&self) -> usize {
        self.cols / 2 + 1
    }

    /// Bin `(kr, kc)`, `kc < half_cols()`.
    #[inline]
    pub fn get(&self, kr: usize, kc: usize) -> Complex32 {
        self.data[kc * self.rows + kr]
    }

    /// The stored bins, `data[kc * rows + kr]`.
    pub fn as_slice(&self) -> &[Complex32] {
        &self.data
    }

    /// The stored bins, mutable.
    pub fn as_mut_slice(&mut self) -> &mut [Complex32] {
        &mut self.data
    }

    fn check_same(&self, other: &Spectrum) -> Result<(), FftError> {
        if self.rows != other.rows || self.cols != other.cols {
            return Err(FftError::SizeMismatch {
                a_rows: self.rows,
                a_cols: self.cols,
                b_rows: other.rows,
                b_cols: other.cols,
            });
        }
        Ok(())
    }

    /// `self * conj(other)`, bin by bin (the spectrum of the cross-correlation, see the module
    /// doc for the convention).
    pub fn multiply_conj(&self, other: &Spectrum) -> Result<Spectrum, FftError> {
        let mut out = Spectrum::zeros(self.rows, self.cols);
        self.multiply_conj_into(other, &mut out)?;
        Ok(out)
    }

    /// `out = self * conj(other)` without allocating.
    pub fn multiply_conj_into(&self, other: &Spectrum, out: &mut Spectrum) -> Result<(), FftError> {
        self.check_same(other)?;
        self.check_same(out)?;
        for ((o, a), b) in out.data.iter_mut().zip(&self.data).zip(&other.data) {
            *o = a * b.conj();
        }
        Ok(())
    }

    /// Calls `f(fy, fx, &mut bin)` for every stored bin, with the bin's frequency in cycles per
    /// pixel along rows (`fy`, signed) and columns (`fx >= 0`).
    pub fn for_each_freq_mut(&mut self, mut f: impl FnMut(f32, f32, &mut Complex32)) {
        let rows = self.rows;
        let cols = self.cols as f32;
        for (kc, col) in self.data.chunks_exact_mut(rows).enumerate() {
            let fx = kc as f32 / cols;
            for (kr, v) in col.iter_mut().enumerate() {
                let fy = signed_freq(kr, rows) as f32 / rows as f32;
                f(fy, fx, v);
            }
        }
    }
}

/// A real 2-D FFT of one size with cached plans and scratch buffers (`&mut self` methods
/// reuse them; keep one `Fft2` per size and per thread).
pub struct Fft2 {
    rows: usize,
    cols: usize,
    row_fwd: Arc<dyn Fft<f32>>,
    row_inv: Arc<dyn Fft<f32>>,
    col_fwd: Arc<dyn Fft<f32>>,
    col_inv: Arc<dyn Fft<f32>>,
    /// `ceil(rows/2) * cols` packed row pairs.
    pairs: Vec<Complex32>,
    /// `rows * half_cols` half-spectrum rows before the transpose.
    half: Vec<Complex32>,
    scratch: Vec<Complex32>,
}

impl std::fmt::Debug for Fft2 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fft2")
            .field("rows", &self.rows)
            .field("cols", &self.cols)
            .finish()
    }
}

impl Fft2 {
    /// Plans a `rows x cols` real transform (any sizes >= 1; use [`fast_size`] for speed).
    pub fn new(rows: usize, cols: usize) -> Result<Fft2, FftError> {
        if rows == 0 || cols == 0 {
            return Err(FftError::EmptySize { rows, cols });
        }
        let mut planner = FftPlanner::<f32>::new();
        let row_fwd = planner.plan_fft_forward(cols);
        let row_inv = planner.plan_fft_inverse(cols);
        let col_fwd = planner.plan_fft_forward(rows);
        let col_inv = planner.plan_fft_inverse(rows);
        let scratch_len = [
            row_fwd.get_inplace_scratch_len(),
            row_inv.get_inplace_scratch_len(),
            col_fwd.get_inplace_scratch_len(),
            col_inv.get_inplace_scratch_len(),
        ]
        .into_iter()
        .max()
        .unwrap_or(0);
        let zero = Complex32::new(0.0, 0.0);
        Ok(Fft2 {
            rows,
            cols,
            row_fwd,
            row_inv,
            col_fwd,
            col_inv,
            pairs: vec![zero; rows.div_ceil(2) * cols],
            half: vec![zero; rows * (cols / 2 + 1)],
            scratch: vec![zero; scratch_len],
        })
    }

    /// A transform for images of `img_rows x img_cols`, each dimension padded up to a fast size.
    pub fn for_image(img_rows: usize, img_cols: usize) -> Result<Fft2, FftError> {
        Fft2::new(fast_size(img_rows), fast_size(img_cols))
    }

    /// Rows of the transform.
    pub fn rows(&self) -> usize {
        self.rows
    }

    /// Columns of the transform.
    pub fn cols(&self) -> usize {
        self.cols
    }

    /// Forward transform of a full-size `rows x cols` real image.
    pub fn forward(&mut self, data: &[f32]) -> Result<Spectrum, FftError> {
        let mut out = Spectrum::zeros(self.rows, self.cols);
        self.forward_into(data, &mut out)?;
        Ok(out)
    }

    /// Forward transform into an existing spectrum (no allocation).
    pub fn forward_into(&mut self, data: &[f32], out: &mut Spectrum) -> Result<(), FftError> {
        if data.len() != self.rows * self.cols {
            return Err(FftError::BadLength {
                expected: self.rows * self.cols,
                actual: data.len(),
            });
        }
        self.forward_padded_into(data, self.rows, self.cols, out)
    }

    /// Forward transform of an `img_rows x img_cols` image (row-major) zero-padded at the
    /// bottom and right to the transform size.
    pub fn forward_padded(
        &mut self,
        data: &[f32],
        img_rows: usize,
        img_cols: usize,
    ) -> Result<Spectrum, FftError> {
        let mut out = Spectrum::zeros(self.rows, self.cols);
        self.forward_padded_into(data, img_rows, img_cols, &mut out)?;
        Ok(out)
    }

    /// [`Fft2::forward_padded`] into an existing spectrum.
    pub fn forward_padded_into(
        &mut self,
        data: &[f32],
        img_rows: usize,
        img_cols: usize,
        out: &mut Spectrum,
    ) -> Result<(), FftError> {
        if img_rows > self.rows || img_cols > self.cols {
            return Err(FftError::TooLarge {
                img_rows,
                img_cols,
                rows: self.rows,
                cols: self.cols,
            });
        }
        if data.len() != img_rows * img_cols {
            return Err(FftError::BadLength {
                expected: img_rows * img_cols,
                actual: data.len(),
            });
        }
        if out.rows != self.rows || out.cols != self.cols {
            return Err(FftError::SizeMismatch {
                a_rows: self.rows,
                a_cols: self.cols,
                b_rows: out.rows,
                b_cols: out.cols,
            });
        }
        let (rows, cols, hc) = (self.rows, self.cols, self.cols / 2 + 1);
        let zero = Complex32::new(0.0, 0.0);
        // 1. Pack rows 2p (real part) and 2p+1 (imaginary part); rows beyond the image are 0.
        let npairs_img = img_rows.div_ceil(2);
        for p in 0..npairs_img {
            let dst = &mut self.pairs[p * cols..(p + 1) * cols];
            let ra = &data[2 * p * img_cols..(2 * p + 1) * img_cols];
            let rb = if 2 * p + 1 < img_rows {
                Some(&data[(2 * p + 1) * img_cols..(2 * p + 2) * img_cols])
            } else {
                None
            };
            match rb {
                Some(rb) => {
                    for ((d, &a), &b) in dst.iter_mut().zip(ra).zip(rb) {
                        *d = Complex32::new(a, b);
                    }
                }
                None => {
                    for (d, &a) in dst.iter_mut().zip(ra) {
                        *d = Complex32::new(a, 0.0);
                    }
                }
            }
            for d in &mut dst[img_cols..] {
                *d = zero;
            }
        }
        // 2. Row FFTs of the image's pairs (the padding pairs stay zero).
        let used = npairs_img * cols;
        self.row_fwd
            .process_with_scratch(&mut self.pairs[..used], &mut self.scratch);
        // 3. Unpack both rows' half spectra, then store transposed (column frequency major),
        //    a block of pairs at a time so the transposed writes are contiguous.
        for v in &mut self.half[..] {
            *v = zero;
        }
        const BLOCK: usize = 8;
        for p0 in (0..npairs_img).step_by(BLOCK) {
            let p1 = (p0 + BLOCK).min(npairs_img);
            for kc in 0..hc {
                let kn = (cols - kc) % cols;
                let base = kc * rows;
                for p in p0..p1 {
                    let z = &self.pairs[p * cols..(p + 1) * cols];
                    let zk = z[kc];
                    let zn = z[kn].conj();
                    // X_a = (Z[k] + conj Z[-k]) / 2 ; X_b = (Z[k] - conj Z[-k]) / (2i)
                    let xa = (zk + zn) * 0.5;
                    let d = zk - zn;
                    let xb = Complex32::new(d.im * 0.5, -d.re * 0.5);
                    let ra = 2 * p;
                    self.half[base + ra] = xa;
                    if ra + 1 < rows {
                        self.half[base + ra + 1] = xb;
                    }
                }
            }
        }
        // 4. Column FFTs (contiguous now).
        self.col_fwd
            .process_with_scratch(&mut self.half, &mut self.scratch);
        out.data.copy_from_slice(&self.half);
        Ok(())
    }

    /// Inverse transform to a real `rows x cols` image, normalised (`inverse(forward(x)) == x`).
    /// Only the Hermitian part of a non-Hermitian spectrum is kept (the result is the real part
    /// of the full complex inverse).
    pub fn inverse(&mut self, spec: &Spectrum) -> Result<Vec<f32>, FftError> {
        let mut out = vec![0.0; self.rows * self.cols];
        self.inverse_into(spec, &mut out)?;
        Ok(out)
    }

    /// [`Fft2::inverse`] into an existing buffer of `rows * cols` values.
    pub fn inverse_into(&mut self, spec: &Spectrum, out: &mut [f32]) -> Result<(), FftError> {
        if spec.rows != self.rows || spec.cols != self.cols {
            return Err(FftError::SizeMismatch {
                a_rows: self.rows,
                a_cols: self.cols,
                b_rows: spec.rows,
                b_cols: spec.cols,
            });
        }
        if out.len() != self.rows * self.cols {
            return Err(FftError::BadLength {
                expected: self.rows * self.cols,
                actual: out.len(),
            });
        }
        let (rows, cols, hc) = (self.rows, self.cols, self.cols / 2 + 1);
        // 1. Inverse along the row frequency (contiguous per column frequency).
        self.half.copy_from_slice(&spec.data);
        self.col_inv
            .process_with_scratch(&mut self.half, &mut self.scratch);
        // 2. For each pair of rows, rebuild both full row spectra by Hermitian symmetry and
        //    pack them as X_a + i X_b; one inverse row FFT gives row a (re) and row b (im).
        let npairs = rows.div_ceil(2);
        let nyq = if cols % 2 == 0 { Some(cols / 2) } else { None };
        const BLOCK: usize = 8;
        for p0 in (0..npairs).step_by(BLOCK) {
            let p1 = (p0 + BLOCK).min(npairs);
            for kc in 0..hc {
                let base = kc * rows;
                let edge = kc == 0 || Some(kc) == nyq;
                for p in p0..p1 {
                    let ra = 2 * p;
                    let rb = ra + 1;
                    let mut xa = self.half[base + ra];
                    let mut xb = if rb < rows {
                        self.half[base + rb]
                    } else {
                        Complex32::new(0.0, 0.0)
                    };
                    let dst = &mut self.pairs[p * cols..(p + 1) * cols];
                    if edge {
                        xa.im = 0.0;
                        xb.im = 0.0;
                    }
                    // Z[k] = X_a[k] + i X_b[k]
                    dst[kc] = Complex32::new(xa.re - xb.im, xa.im + xb.re);
                    if !edge {
                        // Z[-k] = conj(X_a[k]) + i conj(X_b[k])
                        dst[cols - kc] = Complex32::new(xa.re + xb.im, -xa.im + xb.re);
                    }
                }
            }
        }
        self.row_inv
            .process_with_scratch(&mut self.pairs, &mut self.scratch);
        let scale = 1.0 / (rows * cols) as f32;
        for p in 0..npairs {
            let z = &self.pairs[p * cols..(p + 1) * cols];
            let ra = 2 * p;
            for (o, v) in out[ra * cols..(ra + 1) * cols].iter_mut().zip(z) {
                *o = v.re * scale;
            }
            let rb = ra + 1;
            if rb < rows {
                for (o, v) in out[rb * cols..(rb + 1) * cols].iter_mut().zip(z) {
                    *o = v.im * scale;
                }
            }
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Reference DFT of a real image, full spectrum, f64.
    fn dft(data: &[f32], rows: usize, cols: usize) -> Vec<(f64, f64)> {
        let mut out = vec![(0.0, 0.0); rows * cols];
        for kr in 0..rows {
            for kc in 0..cols {
                let (mut re, mut im) = (0.0, 0.0);
                for r in 0..rows {
                    for c in 0..cols {
                        let ph = -2.0
                            * std::f64::consts::PI
                            * ((kr * r) as f64 / rows as f64 + (kc * c) as f64 / cols as f64);
                        re += data[r * cols + c] as f64 * ph.cos();
                        im += data[r * cols + c] as f64 * ph.sin();
                    }
                }
                out[kr * cols + kc] = (re, im);
            }
        }
        out
    }

    fn test_image(rows: usize, cols: usize) -> Vec<f32> {
        (0..rows * cols)
            .map(|i| (((i * 7919) % 101) as f32 / 50.0 - 1.0) + (i % 7) as f32 * 0.1)
            .collect()
    }

    #[test]
    fn fast_sizes() {
        assert_eq!(fast_size(0), 1);
        assert_eq!(fast_size(507), 512);
        assert_eq!(fast_size(366), 384);
        assert_eq!(fast_size(7), 8);
        assert_eq!(fast_size(121), 128);
        assert_eq!(fast_size(1000), 1024);
        // 5-smooth wins when the 3-smooth candidate is much longer.
        assert_eq!(fast_size(10), 10);
        assert_eq!(fast_size(5), 5);
        assert_eq!(fast_size(1537), 1728);
        for n in 1..3000 {
            let m = fast_size(n);
            assert!(m >= n && m as f64 <= 1.2 * n as f64 + 2.0, "{n} -> {m}");
        }
    }

    #[test]
    fn forward_matches_reference_dft_for_odd_and_even_sizes() {
        for &(rows, cols) in &[(6, 8), (5, 9), (7, 6), (1, 5), (4, 1), (9, 10)] {
            let img = test_image(rows, cols);
            let mut f = Fft2::new(rows, cols).unwrap();
            let s = f.forward(&img).unwrap();
            let want = dft(&img, rows, cols);
            for kr in 0..rows {
                for kc in 0..s.half_cols() {
                    let got = s.get(kr, kc);
                    let (re, im) = want[kr * cols + kc];
                    assert!(
                        (got.re as f64 - re).abs() < 1e-3 && (got.im as f64 - im).abs() < 1e-3,
                        "{rows}x{cols} bin ({kr},{kc}): got {got}, want {re}+{im}i"
                    );
                }
            }
        }
    }

    #[test]
    fn inverse_round_trips() {
        for &(rows, cols) in &[(6, 8), (5, 9), (7, 6), (1, 5), (4, 1), (16, 15)] {
            let img = test_image(rows, cols);
            let mut f = Fft2::new(rows, cols).unwrap();
            let s = f.forward(&img).unwrap();
            let back = f.inverse(&s).unwrap();
            for (a, b) in img.iter().zip(&back) {
                assert!((a - b).abs() < 1e-4, "{rows}x{cols}: {a} vs {b}");
            }
        }
    }

    #[test]
    fn padded_forward_equals_forward_of_padded_image() {
        let (ir, ic, rows, cols) = (5, 7, 8, 10);
        let img = test_image(ir, ic);
        let mut full = vec![0.0; rows * cols];
        for r in 0..ir {
            full[r * cols..r * cols + ic].copy_from_slice(&img[r * ic..(r + 1) * ic]);
        }
        let mut f = Fft2::new(rows, cols).unwrap();
        let a = f.forward_padded(&img, ir, ic).unwrap();
        let b = f.forward(&full).unwrap();
        for (x, y) in a.as_slice().iter().zip(b.as_slice()) {
            assert!((x - y).norm() < 1e-4);
        }
    }

    #[test]
    fn correlation_peak_is_the_shift() {
        let (rows, cols) = (12, 10);
        let b = test_image(rows, cols);
        let (sr, sc) = (3usize, 7usize);
        // a(x) = b(x - s), circularly
        let mut a = vec![0.0; rows * cols];
        for r in 0..rows {
            for c in 0..cols {
                a[((r + sr) % rows) * cols + (c + sc) % cols] = b[r * cols + c];
            }
        }
        let mut f = Fft2::new(rows, cols).unwrap();
        let fa = f.forward(&a).unwrap();
        let fb = f.forward(&b).unwrap();
        let corr = f.inverse(&fa.multiply_conj(&fb).unwrap()).unwrap();
        let (imax, _) =
            corr.iter().enumerate().fold(
                (0, f32::MIN),
                |acc, (i, &v)| if v > acc.1 { (i, v) } else { acc },
            );
        assert_eq!((imax / cols, imax % cols), (sr, sc));
    }

    #[test]
    fn bad_sizes_are_errors_not_panics() {
        assert!(Fft2::new(0, 4).is_err());
        let mut f = Fft2::new(4, 4).unwrap();
        assert!(f.forward(&[0.0; 15]).is_err());
        assert!(f.forward_padded(&[0.0; 25], 5, 5).is_err());
        assert!(f.forward_padded(&[0.0; 5], 2, 2).is_err());
        let s = Spectrum::zeros(4, 6);
        assert!(f.inverse(&s).is_err());
        assert!(s.multiply_conj(&Spectrum::zeros(4, 4)).is_err());
    }
}
