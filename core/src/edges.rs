//! Stage 1 on the CPU: Canny's thresholds, non-maximum suppression and hysteresis (Alg. 2) on the
//! gradient (computed by the GPU in `straighten`, or by the CPU twins here), and the edge cleaning
//! of Alg. 3. The CPU twins of the two GPU kernels of this stage (recursive Gaussian and
//! gradient) are tested against the kernels; [`detect`] runs the whole stage on the CPU and
//! [`detect_from_gradient`] everything after the gradient, for every front end.

use std::time::Instant;

use crate::error::{Error, Result};
use crate::estimate::Timings;
use crate::params::{EdgeParams, EstimateParams};
pub use crate::smoothing::{gradient, smooth_gradient, RecursiveGaussian, GRADIENT_CENTRE, GRADIENT_CORNER};

mod clean;
mod percentile;
mod suppression;
pub use clean::clean;
pub use percentile::percentile;
use percentile::percentile_pair;
use suppression::{suppress_row, STRONG, WEAK};

/// The smallest side (pixels) of an image that stage 1 takes.
pub const MIN_SIDE: u32 = 8;

/// Refuse an image with a side under [`MIN_SIDE`] pixels, or with more than
/// [`crate::limits::MAX_PIXELS`].
pub fn check_size(width: u32, height: u32) -> Result<()> {
    if width < MIN_SIDE || height < MIN_SIDE {
        return Err(Error::TooSmall { width, height, min: MIN_SIDE });
    }
    crate::limits::check_pixels(width.into(), height.into())
}

/// Stage 1 after the gradient (`gx`, `gy` of the smoothed `grey`): Canny (Alg. 2), the
/// cleaning (Alg. 3) and, when `params.clean.rim_margin_px > 0`, the image area inside a constant
/// surround with the edge points on its rim dropped ([`crate::frame`]). Adds its times to
/// `timings.canny` and `timings.cleaning`.
pub fn detect_from_gradient(grey: &GreyImage, gx: &[f32], gy: &[f32], params: &EstimateParams, timings: &mut Timings) -> Edges {
    let t = Instant::now();
    let mut e = canny(gx, gy, grey.width as usize, grey.height as usize, &params.edges);
    timings.canny = t.elapsed();
    let t = Instant::now();
    clean(&mut e, &params.clean);
    if params.clean.rim_margin_px > 0.0 {
        let area = crate::frame::find_image_area(grey);
        e.rim_points = crate::frame::drop_rim_points(&mut e.points, &area, params.clean.rim_margin_px);
        e.area = area;
    }
    timings.cleaning = t.elapsed();
    e
}

/// Stage 1 on the CPU: the recursive Gaussian and the gradient (the CPU twins of the kernels),
/// then [`detect_from_gradient`]. Refuses an image smaller than [`MIN_SIDE`].
pub fn detect(grey: &GreyImage, params: &EstimateParams, timings: &mut Timings) -> Result<Edges> {
    check_size(grey.width, grey.height)?;
    let (w, h) = (grey.width as usize, grey.height as usize);
    if grey.data.len() != w * h {
        return Err(Error::param("grey image", grey.data.len(), "holds a number of grey levels other than width x height"));
    }
    let t = Instant::now();
    let filter = RecursiveGaussian::new(params.edges.gaussian_sigma_px, params.edges.gaussian_iterations());
    let (gx, gy) = smooth_gradient(&grey.data, w, h, &filter);
    timings.gradient = t.elapsed();
    Ok(detect_from_gradient(grey, &gx, &gy, params, timings))
}

/// One edge point.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EdgePoint {
    /// Column.
    pub x: u32,
    /// Row.
    pub y: u32,
    /// Unit tangent of the edge, x component: the gradient turned by +90°, (−g_y, g_x)/|g|.
    /// It keeps the edge's polarity (which side is brighter), which Alg. 15–18 use.
    pub tx: f32,
    /// Unit tangent, y component.
    pub ty: f32,
    /// Edge orientation stability measure EOSM(p) of §2.1 (0 before cleaning).
    pub eosm: f32,
    /// Sub-pixel offset of the edge from the pixel centre, x (0 when sub-pixel positions are off:
    /// [`EdgeParams::subpixel`]). Not in the paper.
    pub dx: f32,
    /// Sub-pixel offset, y.
    pub dy: f32,
    /// The sub-pixel offset of the edge from the pixel centre, computed by [`canny`] whether or
    /// not [`EdgeParams::subpixel`] puts it in `dx`, `dy`: the final refinement of the estimate
    /// uses it ([`crate::params::SolverParams::subpixel_refinement`]). Not in the paper.
    pub offset: [f32; 2],
}

impl EdgePoint {
    /// A point at the centre of pixel (`x`, `y`) with unit tangent (`tx`, `ty`).
    pub fn at(x: u32, y: u32, tx: f32, ty: f32) -> Self {
        EdgePoint { x, y, tx, ty, eosm: 0.0, dx: 0.0, dy: 0.0, offset: [0.0; 2] }
    }

    /// Where the edge is: the pixel centre plus the sub-pixel offset.
    pub fn position(&self) -> glam::DVec2 {
        glam::DVec2::new(f64::from(self.x) + f64::from(self.dx), f64::from(self.y) + f64::from(self.dy))
    }
}

/// The edge points of an image, in raster order.
#[derive(Clone, Debug, Default)]
pub struct Edges {
    /// Image width.
    pub width: u32,
    /// Image height.
    pub height: u32,
    /// Edge points after Canny, before cleaning (count only).
    pub canny_count: usize,
    /// The low and high gradient thresholds actually used.
    pub thresholds: (f32, f32),
    /// Cleaned edge points, in raster order.
    pub points: Vec<EdgePoint>,
    /// The image area found inside a constant surround ([`crate::frame`]), when looked for.
    pub area: crate::frame::ImageArea,
    /// Edge points dropped on the rim of that area.
    pub rim_points: usize,
}

/// The sub-pixel position of the edge at pixel `k`, a local maximum of the gradient norm across
/// the edge (not in the paper, whose edge points are pixel centres): the vertex of the parabola
/// through the norms at `k` and its two neighbours along the axis nearer the gradient direction
/// (Devernay's correction of Canny, which is unbiased to a few hundredths of a pixel on straight
/// edges; the axis rather than the diagonal, as Devernay found more accurate), as an offset
/// (dx, dy) from the pixel centre, at most half a pixel. (0, 0) where the parabola is flat.
pub fn subpixel_offset(norm: &[f32], width: usize, k: usize, gx: f32, gy: f32) -> (f32, f32) {
    let horizontal = gx.abs() >= gy.abs();
    let step = if horizontal { 1 } else { width };
    let (a, b, c) = (norm[k - step], norm[k], norm[k + step]);
    let curvature = a - 2.0 * b + c;
    if !(curvature < 0.0) {
        return (0.0, 0.0);
    }
    let eta = (0.5 * (a - c) / curvature).clamp(-0.5, 0.5);
    if horizontal {
        (eta, 0.0)
    } else {
        (0.0, eta)
    }
}

/// Canny (Alg. 2) from the gradient: percentile thresholds, non-maximum suppression along the
/// gradient direction quantised to 0°, 45°, 90°, 135°, and hysteresis through 8-connected
/// neighbours. The outer one-pixel frame is never an edge. With `params.subpixel`, each point
/// also gets the sub-pixel position of its edge ([`subpixel_offset`]).
pub fn canny(gx: &[f32], gy: &[f32], width: usize, height: usize, params: &EdgeParams) -> Edges {
    use rayon::prelude::*;
    // Rows in parallel where each row's result depends on its neighbours only (the norm, the
    // suppression, the points): the same values as in one pass. The hysteresis is one pass.
    // Pixels of a band of 64 rows, the parallel unit of the per-pixel passes.
    const BAND_ROWS: usize = 64;
    let band = width.max(1) * BAND_ROWS;
    let mut norm = vec![0.0f32; gx.len().min(gy.len())];
    norm.par_chunks_mut(band).enumerate().for_each(|(c, out)| {
        let at = c * band;
        for (i, n) in out.iter_mut().enumerate() {
            let (a, b) = (gx[at + i], gy[at + i]);
            *n = (a * a + b * b).sqrt();
        }
    });
    let (mut low, mut high) = percentile_pair(&norm, params.canny_low, params.canny_high);
    low = low.max(params.min_low_threshold as f32);
    high = high.max(params.min_high_threshold as f32);
    let mut edges = Edges { width: width as u32, height: height as u32, thresholds: (low, high), ..Default::default() };
    if width < 3 || height < 3 {
        return edges;
    }

    // Non-maximum suppression: mark strong and weak local maxima.
    let mut class = vec![0u8; width * height];
    class.par_chunks_mut(width).enumerate().for_each(|(y, row)| {
        if y != 0 && y != height - 1 {
            suppress_row(&norm, gx, gy, width, y, (low, high), row);
        }
    });

    // Hysteresis: grow every strong point through connected weak local maxima. Every marked
    // pixel is interior (the suppression leaves the frame unmarked), so its eight neighbours are
    // pixels of the image. The strong points are all taken as seeds at once (found eight classes
    // at a time): the grown set is the same whatever the order of growth.
    let w = width as isize;
    let around = [-w - 1, -w, -w + 1, -1, 1, w - 1, w, w + 1];
    let mut stack: Vec<usize> = Vec::new();
    for_each_strong(&class, |k| stack.push(k));
    while let Some(p) = stack.pop() {
        for d in around {
            let q = p.wrapping_add_signed(d);
            if let Some(c) = class.get_mut(q).filter(|c| **c == WEAK) {
                *c = STRONG;
                stack.push(q);
            }
        }
    }

    let found: Vec<Vec<EdgePoint>> = class
        .par_chunks(band)
        .enumerate()
        .map(|(c, chunk)| {
            let mut out = Vec::new();
            for (r, row) in chunk.chunks(width).enumerate() {
                let y = c * BAND_ROWS + r;
                for_each_strong(row, |x| {
                    let k = y * width + x;
                    let inv = 1.0 / norm[k];
                    let mut p = EdgePoint::at(x as u32, y as u32, -gy[k] * inv, gx[k] * inv);
                    let (ox, oy) = subpixel_offset(&norm, width, k, gx[k], gy[k]);
                    p.offset = [ox, oy];
                    if params.subpixel {
                        (p.dx, p.dy) = (ox, oy);
                    }
                    out.push(p);
                });
            }
            out
        })
        .collect();
    edges.points = found.concat();
    edges.canny_count = edges.points.len();
    edges
}

/// `f` of the index of every [`STRONG`] class of `classes`, in order: eight
/// classes a word, a word without one skipped at once.
#[inline]
fn for_each_strong(classes: &[u8], mut f: impl FnMut(usize)) {
    // Classes are 0, WEAK (1) and STRONG (2): bit 1 of a byte is set only in a strong one.
    const STRONG_BITS: u64 = 0x0202_0202_0202_0202;
    let words = classes.chunks_exact(8);
    let tail = words.remainder();
    for (i, word) in words.enumerate() {
        let Ok(bytes) = <[u8; 8]>::try_from(word) else { continue };
        let mut m = u64::from_le_bytes(bytes) & STRONG_BITS;
        while m != 0 {
            f(8 * i + (m.trailing_zeros() / 8) as usize);
            m &= m - 1;
        }
    }
    let at = classes.len() - tail.len();
    for (i, &c) in tail.iter().enumerate() {
        if c == STRONG {
            f(at + i);
        }
    }
}

/// The factor that brings 16-bit samples to the 0–255 scale: 255 over the largest value of the
/// bits the data use (at least 8 of the 16: a 16-bit file holding 12-bit data, 0–4095, as raw
/// converters and machine-vision cameras write, is scaled by 255/4095, not 1/257). The edge
/// thresholds' floors (`EdgeParams::min_low_threshold`, 2 and 4 grey levels) and the surround's
/// tolerance are in grey levels of that scale: a 12-bit picture read as a 16-bit one had
/// gradients 16 times too small for them ("no edges found").
fn sixteen_bit_scale(samples: impl Iterator<Item = u16>) -> f32 {
    let max = samples.max().unwrap_or(0);
    let bits = (16 - max.leading_zeros()).max(8);
    255.0 / ((1u32 << bits) - 1) as f32
}

/// Grey level of an RGB pixel as the authors weight it: 0.3 R + 0.59 G + 0.11 B.
#[inline]
pub fn grey(r: f32, g: f32, b: f32) -> f32 {
    0.3 * r + 0.59 * g + 0.11 * b
}

/// A grey-level image, 0–255 scale, row-major.
#[derive(Clone, Debug, PartialEq)]
pub struct GreyImage {
    /// Width in pixels.
    pub width: u32,
    /// Height in pixels.
    pub height: u32,
    /// `width × height` grey levels.
    pub data: Vec<f32>,
}

impl GreyImage {
    /// The grey levels of an image as the authors compute them, 0.3 R + 0.59 G + 0.11 B (alpha
    /// ignored), on a 0–255 scale whatever the bit depth.
    pub fn from_image(img: &image::DynamicImage) -> Self {
        let (width, height) = (img.width(), img.height());
        let data = match img {
            image::DynamicImage::ImageLuma8(g) => g.as_raw().iter().map(|&v| f32::from(v)).collect(),
            image::DynamicImage::ImageLumaA8(g) => g.as_raw().chunks_exact(2).map(|p| f32::from(p[0])).collect(),
            image::DynamicImage::ImageLuma16(g) => {
                let k = sixteen_bit_scale(g.as_raw().iter().copied());
                g.as_raw().iter().map(|&v| f32::from(v) * k).collect()
            }
            image::DynamicImage::ImageLumaA16(g) => {
                let k = sixteen_bit_scale(g.as_raw().iter().step_by(2).copied());
                g.as_raw().chunks_exact(2).map(|p| f32::from(p[0]) * k).collect()
            }
            image::DynamicImage::ImageRgb8(c) => c.as_raw().chunks_exact(3).map(|p| grey(f32::from(p[0]), f32::from(p[1]), f32::from(p[2]))).collect(),
            image::DynamicImage::ImageRgba8(c) => c.as_raw().chunks_exact(4).map(|p| grey(f32::from(p[0]), f32::from(p[1]), f32::from(p[2]))).collect(),
            image::DynamicImage::ImageRgb16(c) => {
                let k = sixteen_bit_scale(c.as_raw().iter().copied());
                c.as_raw().chunks_exact(3).map(|p| grey(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])) * k).collect()
            }
            image::DynamicImage::ImageRgba16(c) => {
                let k = sixteen_bit_scale(c.as_raw().chunks_exact(4).flat_map(|p| [p[0], p[1], p[2]]));
                c.as_raw().chunks_exact(4).map(|p| grey(f32::from(p[0]), f32::from(p[1]), f32::from(p[2])) * k).collect()
            }
            other => {
                let c = other.to_rgb32f();
                c.as_raw().chunks_exact(3).map(|p| grey(p[0], p[1], p[2]) * 255.0).collect()
            }
        };
        GreyImage { width, height, data }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The sub-pixel offset is the vertex of the parabola through the three norms (closed form),
    /// along the axis nearer the gradient; and on a blurred step edge at a known sub-pixel
    /// position, Canny's points land on it to a few hundredths of a pixel.
    #[test]
    fn the_subpixel_offset_is_the_parabola_vertex_and_finds_a_step_edge() {
        // Norms of the parabola n(x) = 10 − (x − 0.3)² at x = −1, 0, 1 (width 3, centre k = 1).
        let n = |x: f32| 10.0 - (x - 0.3) * (x - 0.3);
        let norm = [n(-1.0), n(0.0), n(1.0)];
        let (dx, dy) = subpixel_offset(&norm, 3, 1, 1.0, 0.2);
        assert!((dx - 0.3).abs() < 1e-5 && dy == 0.0, "({dx}, {dy})");
        // Vertical gradient: the column through k; a flat profile gives no offset.
        let column = [n(-1.0), 0.0, 0.0, n(0.0), 0.0, 0.0, n(1.0), 0.0, 0.0];
        let (dx, dy) = subpixel_offset(&column, 3, 3, 0.1, -1.0);
        assert!(dx == 0.0 && (dy - 0.3).abs() < 1e-5, "({dx}, {dy})");
        assert_eq!(subpixel_offset(&[5.0, 5.0, 5.0], 3, 1, 1.0, 0.0), (0.0, 0.0));

        // A vertical step at x = 20.37, area-sampled, then the recursive Gaussian and the gradient.
        let (w, h) = (48usize, 16usize);
        let edge = 20.37f32;
        let data: Vec<f32> = (0..w * h).map(|i| 50.0 + 150.0 * ((i % w) as f32 + 0.5 - edge).clamp(0.0, 1.0)).collect();
        let params = EdgeParams { subpixel: true, ..Default::default() };
        let filter = RecursiveGaussian::new(params.gaussian_sigma_px, params.gaussian_iterations());
        let mut smooth = data;
        filter.apply(&mut smooth, w, h);
        let (gx, gy) = gradient(&smooth, w, h);
        let e = canny(&gx, &gy, w, h, &params);
        let inner: Vec<&EdgePoint> = e.points.iter().filter(|p| (4..12).contains(&p.y)).collect();
        assert!(!inner.is_empty());
        for p in inner {
            // Pixel i covers [i − ½, i + ½]: the step lies at x = edge.
            let x = p.position().x;
            assert!((x - f64::from(edge)).abs() < 0.05, "edge point at x = {x}");
        }
        let off = canny(&gx, &gy, w, h, &EdgeParams::default());
        assert!(off.points.iter().all(|p| p.dx == 0.0 && p.dy == 0.0), "off by default");
    }

    /// Canny's points are those of the definition step by step: the thresholds, every interior
    /// pixel suppressed by [`suppression`]'s definition, the hysteresis grown from each strong
    /// pixel in raster order with the image's bounds tested, and the points in raster order. On
    /// random noise (many short chains, grown across the word boundaries of the seed scan) and
    /// on smoothed noise, at sizes from 3×3 to widths that are no multiple of eight and more than one
    /// band of 64 rows.
    #[test]
    fn canny_is_the_definition_step_by_step() {
        let mut next = crate::testing::xorshift(8642);
        let mut points = 0usize;
        for (w, h) in [(3usize, 3usize), (4, 9), (13, 5), (37, 23), (64, 64), (101, 47), (29, 150)] {
            for smooth in [false, true] {
                let mut grey: Vec<f32> = (0..w * h).map(|_| (next() % 256) as f32).collect();
                if smooth {
                    RecursiveGaussian::new(1.5, 3).apply(&mut grey, w, h);
                }
                let (gx, gy) = gradient(&grey, w, h);
                let params = EdgeParams { subpixel: smooth, ..Default::default() };
                let got = canny(&gx, &gy, w, h, &params);
                let want = canny_one_by_one(&gx, &gy, w, h, &params);
                let key = |p: &EdgePoint| (p.x, p.y, p.tx.to_bits(), p.ty.to_bits(), p.dx.to_bits(), p.dy.to_bits(), p.offset.map(f32::to_bits));
                assert_eq!(got.thresholds, want.thresholds, "{w}x{h}");
                assert_eq!(got.points.iter().map(key).collect::<Vec<_>>(), want.points.iter().map(key).collect::<Vec<_>>(), "{w}x{h}, smooth {smooth}");
                assert_eq!(got.canny_count, want.points.len());
                points += want.points.len();
            }
        }
        assert!(points > 2000, "{points}");
    }

    /// [`canny`] as the definition, one pixel at a time.
    fn canny_one_by_one(gx: &[f32], gy: &[f32], width: usize, height: usize, params: &EdgeParams) -> Edges {
        let norm: Vec<f32> = gx.iter().zip(gy).map(|(a, b)| (a * a + b * b).sqrt()).collect();
        let low = percentile(&norm, params.canny_low).max(params.min_low_threshold as f32);
        let high = percentile(&norm, params.canny_high).max(params.min_high_threshold as f32);
        let mut edges = Edges { width: width as u32, height: height as u32, thresholds: (low, high), ..Default::default() };
        if width < 3 || height < 3 {
            return edges;
        }
        let mut class = vec![0u8; width * height];
        for y in 1..height - 1 {
            for x in 1..width - 1 {
                class[y * width + x] = suppression::class_of(&norm, gx, gy, width, y * width + x, low, high);
            }
        }
        let mut stack = Vec::new();
        for k in 0..class.len() {
            if class[k] != STRONG {
                continue;
            }
            stack.push(k);
            while let Some(p) = stack.pop() {
                let (px, py) = ((p % width) as i64, (p / width) as i64);
                for (dx, dy) in (-1i64..=1).flat_map(|dy| (-1i64..=1).map(move |dx| (dx, dy))) {
                    let (nx, ny) = (px + dx, py + dy);
                    if nx < 0 || ny < 0 || nx >= width as i64 || ny >= height as i64 {
                        continue;
                    }
                    let q = ny as usize * width + nx as usize;
                    if class[q] == WEAK {
                        class[q] = STRONG;
                        stack.push(q);
                    }
                }
            }
        }
        for k in (0..class.len()).filter(|&k| class[k] == STRONG) {
            let inv = 1.0 / norm[k];
            let mut p = EdgePoint::at((k % width) as u32, (k / width) as u32, -gy[k] * inv, gx[k] * inv);
            let (ox, oy) = subpixel_offset(&norm, width, k, gx[k], gy[k]);
            p.offset = [ox, oy];
            if params.subpixel {
                (p.dx, p.dy) = (ox, oy);
            }
            edges.points.push(p);
        }
        edges.canny_count = edges.points.len();
        edges
    }

    /// 16-bit samples are scaled by the bits the data use: 12-bit data in a 16-bit file give the
    /// same grey image as the full-range 16-bit one, and a full-range image is unchanged (1/257).
    #[test]
    fn sixteen_bit_data_are_scaled_by_the_bits_they_use() {
        let full: Vec<u16> = (0..64u32).map(|i| (i * 1040) as u16).chain([65535]).collect();
        let twelve: Vec<u16> = (0..64u32).map(|i| (i * 65) as u16).chain([4095]).collect();
        let img = |v: &[u16]| image::DynamicImage::ImageLuma16(image::ImageBuffer::from_raw(v.len() as u32, 1, v.to_vec()).expect("one row"));
        let (a, b) = (GreyImage::from_image(&img(&full)), GreyImage::from_image(&img(&twelve)));
        assert_eq!(a.data[64], 255.0);
        assert_eq!(b.data[64], 255.0);
        for (x, y) in a.data.iter().zip(&b.data) {
            assert!((x - y).abs() < 0.1, "{x} {y}");
        }
        assert!((a.data[1] - 1040.0 / 257.0).abs() < 1e-4);
        // Data within 8 bits are not stretched beyond the 8-bit scale.
        let dark = GreyImage::from_image(&img(&[0, 10, 200]));
        assert!((dark.data[2] - 200.0).abs() < 1e-4);
    }
}
