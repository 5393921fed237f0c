//! A small RGB raster with a world-to-pixel transform, enough for top views of the arena.

use std::path::Path;

use crate::font::glyph;

pub type Rgb = [u8; 3];

pub const WHITE: Rgb = [255, 255, 255];
pub const BLACK: Rgb = [0, 0, 0];
pub const GREY: Rgb = [225, 225, 225];
pub const DARK_GREY: Rgb = [110, 110, 110];
pub const YELLOW: Rgb = [245, 200, 40];
pub const DARK_YELLOW: Rgb = [170, 130, 0];
pub const BLUE: Rgb = [30, 90, 220];
pub const GREEN: Rgb = [20, 160, 60];
pub const RED: Rgb = [210, 40, 40];
pub const PURPLE: Rgb = [130, 60, 180];

pub struct Canvas {
    width: u32,
    height: u32,
    rgb: Vec<u8>,
    /// World square [lo, hi]^2 mapped onto the plot area with `margin` pixels around it.
    lo: f64,
    hi: f64,
    margin: u32,
}

impl Canvas {
    /// A `size` x `size` canvas showing the world square [lo, hi]^2 (y up).
    pub fn new(size: u32, lo: f64, hi: f64) -> Self {
        Self { width: size, height: size, rgb: vec![255; (size * size * 3) as usize], lo, hi, margin: 30 }
    }

    fn scale(&self) -> f64 {
        (self.width - 2 * self.margin) as f64 / (self.hi - self.lo)
    }

    /// Pixel coordinates (fractional) of a world point.
    pub fn to_px(&self, p: [f64; 2]) -> [f64; 2] {
        let s = self.scale();
        [self.margin as f64 + (p[0] - self.lo) * s, (self.height - self.margin) as f64 - (p[1] - self.lo) * s]
    }

    pub fn metres(&self, m: f64) -> f64 {
        m * self.scale()
    }

    pub fn set(&mut self, x: i64, y: i64, c: Rgb) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = ((y as u32 * self.width + x as u32) * 3) as usize;
            self.rgb[i..i + 3].copy_from_slice(&c);
        }
    }

    /// Mixes `c` into a pixel with weight `a` (for translucent fills).
    fn blend(&mut self, x: i64, y: i64, c: Rgb, a: f64) {
        if x >= 0 && y >= 0 && (x as u32) < self.width && (y as u32) < self.height {
            let i = ((y as u32 * self.width + x as u32) * 3) as usize;
            for k in 0..3 {
                self.rgb[i + k] = (self.rgb[i + k] as f64 * (1.0 - a) + c[k] as f64 * a).round() as u8;
            }
        }
    }

    /// Fills the pixels whose centres satisfy `inside(world point)` within a world bounding box.
    pub fn fill_where(
        &mut self,
        lo: [f64; 2],
        hi: [f64; 2],
        c: Rgb,
        alpha: f64,
        inside: impl Fn([f64; 2]) -> bool,
    ) {
        let (a, b) = (self.to_px([lo[0], hi[1]]), self.to_px([hi[0], lo[1]]));
        let s = self.scale();
        for y in a[1].floor().max(0.0) as i64..=b[1].ceil().min(self.height as f64) as i64 {
            for x in a[0].floor().max(0.0) as i64..=b[0].ceil().min(self.width as f64) as i64 {
                let w = [
                    self.lo + (x as f64 + 0.5 - self.margin as f64) / s,
                    self.lo + ((self.height - self.margin) as f64 - (y as f64 + 0.5)) / s,
                ];
                if inside(w) {
                    self.blend(x, y, c, alpha);
                }
            }
        }
    }

    /// A line between world points, `width` pixels wide.
    pub fn line(&mut self, a: [f64; 2], b: [f64; 2], c: Rgb, width: f64) {
        let (pa, pb) = (self.to_px(a), self.to_px(b));
        let n = ((pb[0] - pa[0]).abs().max((pb[1] - pa[1]).abs()).ceil() as usize).max(1);
        let r = (width / 2.0).max(0.75);
        for i in 0..=n {
            let t = i as f64 / n as f64;
            let (x, y) = (pa[0] + t * (pb[0] - pa[0]), pa[1] + t * (pb[1] - pa[1]));
            self.disk_px(x, y, r, c);
        }
    }

    fn disk_px(&mut self, x: f64, y: f64, r: f64, c: Rgb) {
        let ri = r.ceil() as i64;
        for dy in -ri..=ri {
            for dx in -ri..=ri {
                let (px, py) = (x.floor() as i64 + dx, y.floor() as i64 + dy);
                if ((px as f64 + 0.5 - x).powi(2) + (py as f64 + 0.5 - y).powi(2)) <= r * r {
                    self.set(px, py, c);
                }
            }
        }
    }

    /// A filled disk of world radius `r`.
    pub fn disk(&mut self, p: [f64; 2], r: f64, c: Rgb) {
        let q = self.to_px(p);
        self.disk_px(q[0], q[1], self.metres(r).max(1.0), c);
    }

    /// A dot of `r` pixels at a world point.
    pub fn dot(&mut self, p: [f64; 2], r: f64, c: Rgb) {
        let q = self.to_px(p);
        self.disk_px(q[0], q[1], r, c);
    }

    pub fn polygon(&mut self, pts: &[[f64; 2]], c: Rgb, width: f64) {
        for i in 0..pts.len() {
            self.line(pts[i], pts[(i + 1) % pts.len()], c, width);
        }
    }

    /// Text with its top-left corner at pixel (x, y), each font pixel `scale` pixels wide.
    pub fn text(&mut self, x: i64, y: i64, s: &str, c: Rgb, scale: i64) {
        for (k, ch) in s.chars().enumerate() {
            let g = glyph(ch);
            let x0 = x + k as i64 * 6 * scale;
            for (row, bits) in g.iter().enumerate() {
                for col in 0..5 {
                    if bits & (0x10 >> col) != 0 {
                        for sy in 0..scale {
                            for sx in 0..scale {
                                self.set(x0 + col * scale + sx, y + row as i64 * scale + sy, c);
                            }
                        }
                    }
                }
            }
        }
    }

    /// Text placed next to a world point.
    pub fn label(&mut self, p: [f64; 2], s: &str, c: Rgb) {
        let q = self.to_px(p);
        self.text(q[0] as i64 + 8, q[1] as i64 - 18, s, c, 2);
    }

    /// Grid lines every `step` metres, with the arena border.
    pub fn grid(&mut self, step: f64) {
        let n = ((self.hi - self.lo) / step).round() as i64;
        for i in 0..=n {
            let v = self.lo + i as f64 * step;
            let c = if i == 0 || i == n { DARK_GREY } else { GREY };
            self.line([v, self.lo], [v, self.hi], c, 1.0);
            self.line([self.lo, v], [self.hi, v], c, 1.0);
        }
    }

    pub fn encode_png(&self) -> Result<Vec<u8>, String> {
        let mut out = Vec::new();
        {
            let mut enc = png::Encoder::new(&mut out, self.width, self.height);
            enc.set_color(png::ColorType::Rgb);
            enc.set_depth(png::BitDepth::Eight);
            let mut w = enc.write_header().map_err(|e| e.to_string())?;
            w.write_image_data(&self.rgb).map_err(|e| e.to_string())?;
        }
        Ok(out)
    }

    /// Writes the PNG atomically.
    pub fn save(&self, path: &Path) -> Result<(), String> {
        let bytes = self.encode_png()?;
        crate::write::atomic_write(path, &bytes).map_err(|e| format!("cannot write {}: {e}", path.display()))
    }

    /// Tiles equally sized canvases into one, `columns` per row, in reading order.
    pub fn tile(parts: &[Canvas], columns: usize) -> Canvas {
        let (w, h) = parts.first().map_or((1, 1), |c| (c.width, c.height));
        let columns = columns.max(1);
        let rows = parts.len().div_ceil(columns).max(1);
        let (width, height) = (w * columns as u32, h * rows as u32);
        let mut out = Canvas {
            width,
            height,
            rgb: vec![255; (width * height * 3) as usize],
            lo: 0.0,
            hi: 1.0,
            margin: 0,
        };
        for (k, c) in parts.iter().enumerate() {
            let (ox, oy) = ((k % columns) as u32 * w, (k / columns) as u32 * h);
            for y in 0..c.height.min(h) {
                let src = ((y * c.width) * 3) as usize;
                let dst = (((oy + y) * width + ox) * 3) as usize;
                let n = (c.width.min(w) * 3) as usize;
                out.rgb[dst..dst + n].copy_from_slice(&c.rgb[src..src + n]);
            }
        }
        out
    }

    pub fn pixel(&self, x: u32, y: u32) -> Rgb {
        let i = ((y * self.width + x) * 3) as usize;
        [self.rgb[i], self.rgb[i + 1], self.rgb[i + 2]]
    }
}
