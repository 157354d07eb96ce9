//! Stage 1 on the CPU: Canny's thresholds, non-maximum suppression and hysteresis (Alg. 2) on the
//! gradient (computed by the GPU in `straighten`, or by the CPU twins here), and the edge cleaning
//! of Alg. 3. The CPU twins of the two GPU kernels of this stage (recursive Gaussian and
//! gradient) are tested against the kernels; [`detect`] runs the whole stage on the CPU and
//! [`detect_from_gradient`] everything after the gradient, for every front end.

use std::time::Instant;

use crate::error::{Error, Result};
use crate::estimate::Timings;
use crate::params::{CleanParams, EdgeParams, EstimateParams};
pub use crate::smoothing::{gradient, smooth_gradient, RecursiveGaussian, GRADIENT_CENTRE, GRADIENT_CORNER};

mod percentile;
mod suppression;
use percentile::percentile_pair;
use suppression::{suppress_row, STRONG, WEAK};
pub use percentile::percentile;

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

/// `f` of the index of every other point within `r` of `p` (a square window) in `index` (the
/// points' indices by pixel, `u32::MAX` where none), in raster order; generic, so that `f` is
/// inlined into the window's loops. Where the window's rows lie inside the image's columns and
/// `r` ≤ 3, each row's cells are tested at once (eight in two SSE2 compares, a bit mask of the
/// points, its bits in order), the same calls in the same order.
#[inline(always)]
fn neighbours(index: &[u32], (w, h, r): (usize, usize, i64), p: &EdgePoint, f: impl FnMut(u32)) {
    #[cfg(target_arch = "x86_64")]
    let mut f = f;
    let (x0, y0) = (p.x as i64, p.y as i64);
    let rows = (y0 - r).max(0)..=(y0 + r).min(h as i64 - 1);
    #[cfg(target_arch = "x86_64")]
    if (1..=3).contains(&r) && x0 >= r && x0 + r < w as i64 && (*rows.end() as usize * w + (x0 - r) as usize + 8) <= index.len() {
        use std::arch::x86_64::*;
        let lanes = (1u32 << (2 * r + 1)) - 1;
        for y in rows {
            let base = y as usize * w + (x0 - r) as usize;
            // SAFETY: eight cells from `base`, inside `index` (tested above for the last row).
            let mask = unsafe {
                let none = _mm_set1_epi32(-1);
                let ptr = index.as_ptr().add(base).cast::<__m128i>();
                let (a, b) = (_mm_loadu_si128(ptr), _mm_loadu_si128(ptr.add(1)));
                let empty = |v: __m128i| _mm_movemask_ps(_mm_castsi128_ps(_mm_cmpeq_epi32(v, none))) as u32;
                !(empty(a) | (empty(b) << 4))
            };
            let mut points = mask & lanes;
            if y == y0 {
                points &= !(1 << r);
            }
            while points != 0 {
                let k = points.trailing_zeros() as usize;
                f(index[base + k]);
                points &= points - 1;
            }
        }
        return;
    }
    #[cfg(not(target_arch = "x86_64"))]
    let _ = (x0, y0, rows);
    neighbours_one_by_one(index, (w, h, r), p, f)
}

/// [`neighbours`] cell by cell: its walk elsewhere, and the reference its masks are tested
/// against.
#[inline(always)]
fn neighbours_one_by_one(index: &[u32], (w, h, r): (usize, usize, i64), p: &EdgePoint, mut f: impl FnMut(u32)) {
    let (x0, y0) = (p.x as i64, p.y as i64);
    for y in (y0 - r).max(0)..=(y0 + r).min(h as i64 - 1) {
        for x in (x0 - r).max(0)..=(x0 + r).min(w as i64 - 1) {
            if x == x0 && y == y0 {
                continue;
            }
            let q = index[y as usize * w + x as usize];
            if q != u32::MAX {
                f(q);
            }
        }
    }
}

/// Alg. 3: remove edge points whose neighbourhood is too small or whose orientation varies too
/// much (corners), then isolated points, then keep one point, the most stable, per
/// (2d+1)×(2d+1) window (d = `min_point_distance_px`), the windows tiling the image from (0, 0).
/// A point outside the `width × height` image (never one of Canny's) is in no neighbourhood and
/// no window: it is removed first.
pub fn clean(edges: &mut Edges, params: &CleanParams) {
    let (w, h) = (edges.width as usize, edges.height as usize);
    edges.points.retain(|p| (p.x as usize) < w && (p.y as usize) < h);
    if edges.points.is_empty() {
        return;
    }
    let mut index = vec![u32::MAX; w * h];
    for (i, p) in edges.points.iter().enumerate() {
        index[p.y as usize * w + p.x as usize] = i as u32;
    }
    let every_point_indexed = edges.points.iter().enumerate().all(|(i, p)| index[p.y as usize * w + p.x as usize] == i as u32);
    let r = params.neighbourhood_radius_px as i64;
    let frame = (w, h, r);

    use rayon::prelude::*;
    // Every point's test reads the index as the pass before left it, so the points of a pass are
    // judged in parallel and the results applied after: the same as one point after another.
    // EOSM(p) and the neighbour count over the whole Canny set.
    let pts = edges.points.clone();
    let (eosm, mut alive): (Vec<f64>, Vec<bool>) = pts
        .par_iter()
        .map(|p| {
            let mut sum = 0.0f64;
            let mut count = 0u32;
            neighbours(&index, frame, p, |q| {
                let o = &pts[q as usize];
                sum += f64::from(p.tx) * f64::from(o.tx) + f64::from(p.ty) * f64::from(o.ty);
                count += 1;
            });
            (sum, !(count < params.min_neighbor_points || sum < f64::from(count) * params.min_orientation_value))
        })
        .unzip();
    let sync = |index: &mut [u32], alive: &[bool]| {
        for (i, p) in pts.iter().enumerate() {
            if !alive[i] {
                index[p.y as usize * w + p.x as usize] = u32::MAX;
            }
        }
    };
    sync(&mut index, &alive);

    // Isolated points, a few passes. A pass changes the neighbour count only of the points
    // around those it removes (the windows are symmetric), and a point kept by the pass that last
    // counted its neighbours keeps its count until one of them goes: so every pass after the
    // first judges only the living neighbours of the points the pass before removed — the
    // points a pass over all of them would remove, and no other. (Only where every point is its
    // pixel's in the index: a second point on a pixel is in no window, so every pass judges all.)
    let mut judged: Option<Vec<usize>> = None;
    for _ in 0..params.isolated_passes {
        let isolated = |&i: &usize| {
            let mut count = 0u32;
            alive[i] && {
                neighbours(&index, frame, &pts[i], |_| count += 1);
                count < params.isolated_min_neighbors
            }
        };
        let removed: Vec<usize> = match &judged {
            None => (0..pts.len()).into_par_iter().filter(isolated).collect(),
            Some(around) => around.par_iter().copied().filter(isolated).collect(),
        };
        if removed.is_empty() {
            break;
        }
        for &i in &removed {
            alive[i] = false;
            let p = &pts[i];
            index[p.y as usize * w + p.x as usize] = u32::MAX;
        }
        let mut around: Vec<usize> = Vec::new();
        for &i in &removed {
            neighbours(&index, frame, &pts[i], |q| around.push(q as usize));
        }
        around.sort_unstable();
        around.dedup();
        judged = every_point_indexed.then_some(around);
    }

    // One point per window: the one with the largest EOSM (the first in raster order on ties).
    if params.min_point_distance_px > 0 {
        // The living points of the index in raster order (Canny's order, else sorted), each
        // against the best of its window so far: the points of a window come in the window's
        // own raster order, so each window sees the comparisons of a walk over its cells, at
        // the cost of the points rather than of every pixel.
        let win = 2 * params.min_point_distance_px as usize + 1;
        let across = w.div_ceil(win);
        let mut best = vec![u32::MAX; across * h.div_ceil(win)];
        let at = |p: &EdgePoint| p.y as usize * w + p.x as usize;
        let mut order: Vec<usize> = (0..pts.len()).filter(|&i| alive[i] && index[at(&pts[i])] == i as u32).collect();
        if !order.windows(2).all(|o| at(&pts[o[0]]) < at(&pts[o[1]])) {
            order.sort_unstable_by_key(|&i| at(&pts[i]));
        }
        for q in order {
            let p = &pts[q];
            let window = &mut best[p.y as usize / win * across + p.x as usize / win];
            match *window as usize {
                b if b == u32::MAX as usize => *window = q as u32,
                b if eosm[q] <= eosm[b] => alive[q] = false,
                b => {
                    alive[b] = false;
                    *window = q as u32;
                }
            }
        }
    }

    let mut kept: Vec<EdgePoint> = pts.iter().enumerate().filter(|(i, _)| alive[*i]).map(|(i, p)| EdgePoint { eosm: eosm[i] as f32, ..*p }).collect();
    kept.sort_by_key(|p| (p.y, p.x));
    edges.points = kept;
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

    /// The cleaning is Alg. 3 as written, one point after another: every pass of the isolated
    /// points judging every living point (not only those around the last pass's removals), the
    /// windows walked cell by cell. On random edge maps, sparse to dense, mostly of one
    /// orientation (some of exactly one: ties between the EOSMs of a window) and some of any; in
    /// raster order, and shuffled with some pixels twice. The default parameters and others
    /// (radii 1–3, up to five passes, one to three neighbours, windows of 0–2).
    /// Points outside the image (a caller's, never Canny's) are removed, not filed under another
    /// pixel or a window past the last, and the points inside are cleaned as without them.
    #[test]
    fn cleaning_removes_the_points_outside_the_image() {
        let point = |x: u32, y: u32| EdgePoint::at(x, y, 1.0, 0.0);
        // Neighbours enough for (9, 7) beside column 8 to pass the tests before the windows.
        let params =
            CleanParams { neighbourhood_radius_px: 1, min_neighbor_points: 2, isolated_min_neighbors: 1, min_point_distance_px: 1, ..CleanParams::default() };
        let inside: Vec<EdgePoint> = (6..9).flat_map(|y| (0..9).map(move |x| point(x, y))).collect();
        let mut alone = Edges { points: inside.clone(), width: 9, height: 9, ..Edges::default() };
        clean(&mut alone, &params);
        assert!(!alone.points.is_empty());
        // (9, 7) is pixel 72's index in a 9-wide image, (0, 8)'s, and its window the tenth of nine.
        let outside = vec![point(9, 7), point(20, 0), point(3, 9), point(0, u32::MAX)];
        for points in [[outside.clone(), inside.clone()].concat(), [inside.clone(), outside.clone()].concat()] {
            let mut with = Edges { points, width: 9, height: 9, ..Edges::default() };
            clean(&mut with, &params);
            assert_eq!(with.points, alone.points);
        }
        let mut none = Edges { points: vec![point(0, 0)], width: 0, height: 0, ..Edges::default() };
        clean(&mut none, &params);
        assert!(none.points.is_empty());
    }

    #[test]
    fn cleaning_is_alg_3_point_after_point() {
        let mut next = crate::testing::xorshift(97531);
        let mut removed_by_passes = 0usize;
        for (w, h, density) in [(40usize, 30usize, 5u64), (64, 48, 15), (97, 61, 30), (50, 50, 60), (33, 80, 8), (45, 35, 40), (52, 31, 45)] {
            let mut points = Vec::new();
            for y in 0..h as u32 {
                for x in 0..w as u32 {
                    if next() % 100 < density {
                        // Mostly one orientation (so that the orientation test keeps them), some any.
                        // One orientation exactly in two maps: ties between the EOSMs of a window.
                        let a = if density % 5 == 0 && density >= 40 {
                            0.9
                        } else if next() % 5 == 0 {
                            (next() % 6283) as f32 / 1000.0
                        } else {
                            0.7 + (next() % 600) as f32 / 1000.0
                        };
                        points.push(EdgePoint::at(x, y, a.cos(), a.sin()));
                    }
                }
            }
            if density >= 30 {
                // Out of raster order, and some pixels twice (the index holds the later point).
                for i in 0..points.len() / 30 {
                    let twin = EdgePoint { tx: -points[i * 30].tx, ..points[i * 30] };
                    points.push(twin);
                }
                for i in (1..points.len()).rev() {
                    points.swap(i, next() as usize % (i + 1));
                }
            }
            let edges = Edges { width: w as u32, height: h as u32, points, ..Default::default() };
            for (radius, passes, min, window) in [(2u32, 4u32, 2u32, 1u32), (1, 5, 1, 0), (3, 3, 3, 2), (2, 0, 2, 1), (2, 5, 3, 0)] {
                let params = CleanParams {
                    neighbourhood_radius_px: radius,
                    isolated_passes: passes,
                    isolated_min_neighbors: min,
                    min_point_distance_px: window,
                    min_neighbor_points: 2,
                    ..Default::default()
                };
                let mut got = edges.clone();
                clean(&mut got, &params);
                let (want, by_passes) = clean_point_after_point(&edges, &params);
                removed_by_passes += by_passes;
                let key = |p: &EdgePoint| (p.x, p.y, p.eosm.to_bits());
                assert_eq!(got.points.iter().map(key).collect::<Vec<_>>(), want.iter().map(key).collect::<Vec<_>>(), "{w}x{h}, {density} %, {params:?}");
            }
        }
        assert!(removed_by_passes > 100, "the isolated points' passes removed {removed_by_passes}");
    }

    /// [`clean`] as Alg. 3 reads, and how many points its isolated passes removed.
    fn clean_point_after_point(edges: &Edges, params: &CleanParams) -> (Vec<EdgePoint>, usize) {
        let (w, h) = (edges.width as usize, edges.height as usize);
        let pts = &edges.points;
        let mut index = vec![u32::MAX; w * h];
        for (i, p) in pts.iter().enumerate() {
            index[p.y as usize * w + p.x as usize] = i as u32;
        }
        let frame = (w, h, i64::from(params.neighbourhood_radius_px));
        let mut eosm = vec![0.0f64; pts.len()];
        let mut alive = vec![true; pts.len()];
        for (i, p) in pts.iter().enumerate() {
            let (mut sum, mut count) = (0.0f64, 0u32);
            neighbours_one_by_one(&index, frame, p, |q| {
                let o = &pts[q as usize];
                sum += f64::from(p.tx) * f64::from(o.tx) + f64::from(p.ty) * f64::from(o.ty);
                count += 1;
            });
            eosm[i] = sum;
            alive[i] = !(count < params.min_neighbor_points || sum < f64::from(count) * params.min_orientation_value);
        }
        let unindex = |index: &mut [u32], alive: &[bool]| {
            for (i, p) in pts.iter().enumerate() {
                if !alive[i] {
                    index[p.y as usize * w + p.x as usize] = u32::MAX;
                }
            }
        };
        unindex(&mut index, &alive);
        let mut by_passes = 0;
        for _ in 0..params.isolated_passes {
            let removed: Vec<usize> = (0..pts.len())
                .filter(|&i| {
                    let mut count = 0;
                    neighbours_one_by_one(&index, frame, &pts[i], |_| count += 1);
                    alive[i] && count < params.isolated_min_neighbors
                })
                .collect();
            if removed.is_empty() {
                break;
            }
            by_passes += removed.len();
            for i in removed {
                alive[i] = false;
            }
            unindex(&mut index, &alive);
        }
        if params.min_point_distance_px > 0 {
            let win = 2 * params.min_point_distance_px as usize + 1;
            for ty in (0..h).step_by(win) {
                for tx in (0..w).step_by(win) {
                    let mut best: Option<usize> = None;
                    for y in ty..(ty + win).min(h) {
                        for x in tx..(tx + win).min(w) {
                            let q = index[y * w + x];
                            if q == u32::MAX {
                                continue;
                            }
                            let q = q as usize;
                            match best {
                                Some(b) if eosm[q] <= eosm[b] => alive[q] = false,
                                Some(b) => {
                                    alive[b] = false;
                                    best = Some(q);
                                }
                                None => best = Some(q),
                            }
                        }
                    }
                }
            }
        }
        let mut kept: Vec<EdgePoint> = (0..pts.len()).filter(|&i| alive[i]).map(|i| EdgePoint { eosm: eosm[i] as f32, ..pts[i] }).collect();
        kept.sort_by_key(|p| (p.y, p.x));
        (kept, by_passes)
    }

    /// The cleaning's neighbour walk by row masks calls its function with the same points in the
    /// same order as cell by cell: every pixel of random index maps (empty to full, the image's
    /// borders and last rows among them, a window reaching past every side) for radii 1–4.
    #[test]
    fn the_neighbours_by_row_masks_are_those_cell_by_cell() {
        let mut next = crate::testing::xorshift(31337);
        let mut calls = 0usize;
        for (w, h) in [(1usize, 1usize), (3, 7), (7, 3), (17, 9), (64, 40), (9, 64)] {
            for density in [0u64, 5, 30, 70, 100] {
                let index: Vec<u32> = (0..w * h).map(|i| if next() % 100 < density { i as u32 } else { u32::MAX }).collect();
                for r in 1..=4i64 {
                    for y in 0..h {
                        for x in 0..w {
                            let p = EdgePoint::at(x as u32, y as u32, 1.0, 0.0);
                            let (mut fast, mut slow) = (Vec::new(), Vec::new());
                            neighbours(&index, (w, h, r), &p, |q| fast.push(q));
                            neighbours_one_by_one(&index, (w, h, r), &p, |q| slow.push(q));
                            assert_eq!(fast, slow, "{w}x{h}, {density} %, r = {r}, at ({x}, {y})");
                            calls += slow.len();
                        }
                    }
                }
            }
        }
        assert!(calls > 100_000, "{calls}");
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
