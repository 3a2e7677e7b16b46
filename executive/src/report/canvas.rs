//! A small deterministic RGB raster for report figures: lines, discs, circles and a 5x7
//! bitmap font, written as PNG. Same input, same bytes (no fonts or system state involved).

use std::io::Write;
use std::path::Path;

use anyhow::Context;

pub type Rgb = [u8; 3];

pub const BLACK: Rgb = [0, 0, 0];
pub const GREY: Rgb = [170, 170, 170];
pub const LIGHT_GREY: Rgb = [225, 225, 225];
pub const BLUE: Rgb = [30, 90, 220];
pub const GREEN: Rgb = [20, 170, 60];
pub const RED: Rgb = [220, 30, 30];
pub const DARK: Rgb = [70, 70, 70];

/// An RGB image with a world-to-pixel mapping for a top-down NED view: east to the right,
/// north up.
pub struct Canvas {
    pub width: usize,
    pub height: usize,
    pixels: Vec<u8>,
    /// World window: north (x) and east (y) ranges, m.
    x_min: f64,
    y_min: f64,
    scale_px_per_m: f64,
    margin_px: f64,
}

impl Canvas {
    /// A canvas showing the NED box `[x_min, x_max] x [y_min, y_max]` at a scale that fits
    /// `max_px` pixels on the long side, with a margin for the legend.
    pub fn for_world(x_min: f64, x_max: f64, y_min: f64, y_max: f64, max_px: usize) -> Self {
        let margin_px = 40.0;
        let span_x = (x_max - x_min).max(0.5);
        let span_y = (y_max - y_min).max(0.5);
        let scale = (max_px as f64 - 2.0 * margin_px) / span_x.max(span_y);
        let width = (span_y * scale + 2.0 * margin_px).ceil() as usize;
        let height = (span_x * scale + 2.0 * margin_px).ceil() as usize + 30;
        Self {
            width,
            height,
            pixels: vec![255; width * height * 3],
            x_min,
            y_min,
            scale_px_per_m: scale,
            margin_px,
        }
    }

    pub fn scale_px_per_m(&self) -> f64 {
        self.scale_px_per_m
    }

    /// Pixel coordinates (column, row) of a world point (north, east).
    pub fn to_px(&self, north_m: f64, east_m: f64) -> (f64, f64) {
        let col = self.margin_px + (east_m - self.y_min) * self.scale_px_per_m;
        let row = self.height as f64
            - 30.0
            - self.margin_px
            - (north_m - self.x_min) * self.scale_px_per_m;
        (col, row)
    }

    pub fn set(&mut self, col: i64, row: i64, color: Rgb) {
        if col < 0 || row < 0 || col as usize >= self.width || row as usize >= self.height {
            return;
        }
        let i = (row as usize * self.width + col as usize) * 3;
        self.pixels[i..i + 3].copy_from_slice(&color);
    }

    /// A line between two pixel positions, `thickness` pixels wide.
    pub fn line_px(&mut self, a: (f64, f64), b: (f64, f64), color: Rgb, thickness: f64) {
        let len = ((b.0 - a.0).powi(2) + (b.1 - a.1).powi(2)).sqrt();
        let n = (len * 2.0).ceil().max(1.0) as usize;
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let p = (a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t);
            self.disc_px(p, thickness / 2.0, color);
        }
    }

    /// A line between two world points.
    pub fn line(&mut self, a: (f64, f64), b: (f64, f64), color: Rgb, thickness: f64) {
        let pa = self.to_px(a.0, a.1);
        let pb = self.to_px(b.0, b.1);
        self.line_px(pa, pb, color, thickness);
    }

    pub fn polyline(&mut self, points: &[(f64, f64)], color: Rgb, thickness: f64) {
        for w in points.windows(2) {
            self.line(w[0], w[1], color, thickness);
        }
    }

    /// A filled disc of `radius_px` around a pixel position.
    pub fn disc_px(&mut self, c: (f64, f64), radius_px: f64, color: Rgb) {
        let r = radius_px.max(0.5);
        let (c0, c1) = ((c.0 - r).floor() as i64, (c.0 + r).ceil() as i64);
        let (r0, r1) = ((c.1 - r).floor() as i64, (c.1 + r).ceil() as i64);
        for row in r0..=r1 {
            for col in c0..=c1 {
                let dx = col as f64 - c.0;
                let dy = row as f64 - c.1;
                if dx * dx + dy * dy <= r * r {
                    self.set(col, row, color);
                }
            }
        }
    }

    /// A filled disc around a world point.
    pub fn disc(&mut self, north_m: f64, east_m: f64, radius_px: f64, color: Rgb) {
        let p = self.to_px(north_m, east_m);
        self.disc_px(p, radius_px, color);
    }

    /// A circle outline of `radius_m` around a world point.
    pub fn circle(&mut self, north_m: f64, east_m: f64, radius_m: f64, color: Rgb) {
        let c = self.to_px(north_m, east_m);
        let r = radius_m * self.scale_px_per_m;
        let n = (r * 8.0).ceil().max(16.0) as usize;
        for i in 0..n {
            let a = i as f64 / n as f64 * std::f64::consts::TAU;
            self.set(
                (c.0 + r * a.cos()).round() as i64,
                (c.1 + r * a.sin()).round() as i64,
                color,
            );
        }
    }

    /// Text in the built-in 5x7 font, top-left at a pixel position, `scale` pixels per dot.
    pub fn text(&mut self, col: i64, row: i64, s: &str, color: Rgb, scale: i64) {
        let mut x = col;
        for ch in s.chars() {
            let glyph = glyph(ch.to_ascii_uppercase());
            for (gy, bits) in glyph.iter().enumerate() {
                for gx in 0..5 {
                    if bits & (0x10 >> gx) != 0 {
                        for sy in 0..scale {
                            for sx in 0..scale {
                                self.set(x + gx * scale + sx, row + gy as i64 * scale + sy, color);
                            }
                        }
                    }
                }
            }
            x += 6 * scale;
        }
    }

    /// Writes the canvas as PNG through a temporary file, so a crash never leaves half a file.
    pub fn save_png(&self, path: &Path) -> anyhow::Result<()> {
        let tmp = path.with_extension("png.tmp");
        {
            let file = std::fs::File::create(&tmp)
                .with_context(|| format!("cannot create {}", tmp.display()))?;
            let mut w = std::io::BufWriter::new(file);
            let mut enc = png::Encoder::new(&mut w, self.width as u32, self.height as u32);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut writer = enc
                .write_header()
                .with_context(|| format!("cannot write {}", tmp.display()))?;
            writer
                .write_image_data(&self.pixels)
                .with_context(|| format!("cannot write {}", tmp.display()))?;
            writer.finish()?;
            w.flush()?;
        }
        std::fs::rename(&tmp, path)
            .with_context(|| format!("cannot move {} to {}", tmp.display(), path.display()))?;
        Ok(())
    }
}

/// 5x7 glyphs, one byte per row, bit 4 = leftmost column.
fn glyph(c: char) -> [u8; 7] {
    match c {
        'A' => [0x0E, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'B' => [0x1E, 0x11, 0x11, 0x1E, 0x11, 0x11, 0x1E],
        'C' => [0x0E, 0x11, 0x10, 0x10, 0x10, 0x11, 0x0E],
        'D' => [0x1E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x1E],
        'E' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x1F],
        'F' => [0x1F, 0x10, 0x10, 0x1E, 0x10, 0x10, 0x10],
        'G' => [0x0E, 0x11, 0x10, 0x17, 0x11, 0x11, 0x0F],
        'H' => [0x11, 0x11, 0x11, 0x1F, 0x11, 0x11, 0x11],
        'I' => [0x0E, 0x04, 0x04, 0x04, 0x04, 0x04, 0x0E],
        'J' => [0x07, 0x02, 0x02, 0x02, 0x02, 0x12, 0x0C],
        'K' => [0x11, 0x12, 0x14, 0x18, 0x14, 0x12, 0x11],
        'L' => [0x10, 0x10, 0x10, 0x10, 0x10, 0x10, 0x1F],
        'M' => [0x11, 0x1B, 0x15, 0x15, 0x11, 0x11, 0x11],
        'N' => [0x11, 0x11, 0x19, 0x15, 0x13, 0x11, 0x11],
        'O' => [0x0E, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'P' => [0x1E, 0x11, 0x11, 0x1E, 0x10, 0x10, 0x10],
        'Q' => [0x0E, 0x11, 0x11, 0x11, 0x15, 0x12, 0x0D],
        'R' => [0x1E, 0x11, 0x11, 0x1E, 0x14, 0x12, 0x11],
        'S' => [0x0F, 0x10, 0x10, 0x0E, 0x01, 0x01, 0x1E],
        'T' => [0x1F, 0x04, 0x04, 0x04, 0x04, 0x04, 0x04],
        'U' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x11, 0x0E],
        'V' => [0x11, 0x11, 0x11, 0x11, 0x11, 0x0A, 0x04],
        'W' => [0x11, 0x11, 0x11, 0x15, 0x15, 0x15, 0x0A],
        'X' => [0x11, 0x11, 0x0A, 0x04, 0x0A, 0x11, 0x11],
        'Y' => [0x11, 0x11, 0x0A, 0x04, 0x04, 0x04, 0x04],
        'Z' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x10, 0x1F],
        '0' => [0x0E, 0x11, 0x13, 0x15, 0x19, 0x11, 0x0E],
        '1' => [0x04, 0x0C, 0x04, 0x04, 0x04, 0x04, 0x0E],
        '2' => [0x0E, 0x11, 0x01, 0x02, 0x04, 0x08, 0x1F],
        '3' => [0x1F, 0x02, 0x04, 0x02, 0x01, 0x11, 0x0E],
        '4' => [0x02, 0x06, 0x0A, 0x12, 0x1F, 0x02, 0x02],
        '5' => [0x1F, 0x10, 0x1E, 0x01, 0x01, 0x11, 0x0E],
        '6' => [0x06, 0x08, 0x10, 0x1E, 0x11, 0x11, 0x0E],
        '7' => [0x1F, 0x01, 0x02, 0x04, 0x08, 0x08, 0x08],
        '8' => [0x0E, 0x11, 0x11, 0x0E, 0x11, 0x11, 0x0E],
        '9' => [0x0E, 0x11, 0x11, 0x0F, 0x01, 0x02, 0x0C],
        '.' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x0C, 0x0C],
        ',' => [0x00, 0x00, 0x00, 0x00, 0x0C, 0x04, 0x08],
        ':' => [0x00, 0x0C, 0x0C, 0x00, 0x0C, 0x0C, 0x00],
        '-' => [0x00, 0x00, 0x00, 0x1F, 0x00, 0x00, 0x00],
        '+' => [0x00, 0x04, 0x04, 0x1F, 0x04, 0x04, 0x00],
        '=' => [0x00, 0x00, 0x1F, 0x00, 0x1F, 0x00, 0x00],
        '/' => [0x00, 0x01, 0x02, 0x04, 0x08, 0x10, 0x00],
        '(' => [0x02, 0x04, 0x08, 0x08, 0x08, 0x04, 0x02],
        ')' => [0x08, 0x04, 0x02, 0x02, 0x02, 0x04, 0x08],
        '%' => [0x18, 0x19, 0x02, 0x04, 0x08, 0x13, 0x03],
        '_' => [0x00, 0x00, 0x00, 0x00, 0x00, 0x00, 0x1F],
        _ => [0x00; 7],
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn north_is_up_and_east_is_right() {
        let c = Canvas::for_world(0.0, 10.0, 0.0, 10.0, 500);
        let (col0, row0) = c.to_px(0.0, 0.0);
        let (col_n, row_n) = c.to_px(5.0, 0.0);
        let (col_e, row_e) = c.to_px(0.0, 5.0);
        assert!(row_n < row0 && (col_n - col0).abs() < 1e-9);
        assert!(col_e > col0 && (row_e - row0).abs() < 1e-9);
    }

    #[test]
    fn drawing_is_deterministic_and_clipped() {
        let draw = || {
            let mut c = Canvas::for_world(-1.0, 1.0, -1.0, 1.0, 200);
            c.line((-5.0, -5.0), (5.0, 5.0), RED, 2.0); // runs off the canvas: clipped
            c.disc(0.0, 0.0, 4.0, BLUE);
            c.text(2, 2, "track 1.5 m", BLACK, 1);
            c.pixels.clone()
        };
        assert_eq!(draw(), draw());
    }
}
