//! The source map of the native CPU correction ([`super::remap_native`]): the source of every
//! output pixel of a plan, with the remap kernel's f32 arithmetic, made once per plan; and from
//! it, at their first use, the 8-bit bilinear taps in fixed point and nearest's picks.

use super::{nearest, RemapPlan};
use crate::error::Result;

/// The source of every output pixel of a plan, computed once with the remap kernel's arithmetic
/// (f32, as `shaders/remap.wgsl`): the native CPU correction ([`super::remap_native`]) reuses it for
/// every image corrected with the plan, so a batch or a clip pays for it once.
#[derive(Clone, Debug, PartialEq)]
pub struct SourceMap {
    /// Output width.
    pub width: usize,
    /// Output height.
    pub height: usize,
    /// The source (x, y) of each output pixel, row by row; NaN where it has none (outside the
    /// inverse table or outside the input).
    pub source: Vec<[f32; 2]>,
    /// The input's size.
    pub(super) in_size: (usize, usize),
    /// The bilinear taps of 8-bit images in fixed point, made at their first use.
    pub(super) taps: std::sync::OnceLock<Vec<Tap>>,
    /// The input pixel (its index) that nearest copies into each output pixel, [`Tap::NONE`]
    /// where none, made at its first use.
    pub(super) picks: std::sync::OnceLock<Vec<u32>>,
}

/// One output pixel's bilinear sampling of an 8-bit image in fixed point (as OpenCV's
/// `convertMaps`): the input pixel at the top left of its 2×2 neighbourhood and the weights of
/// the right and lower neighbours in 1/4096ths. [`Tap::NONE`]: no source; [`Tap::EDGE`]: a
/// neighbourhood over the edge, sampled by the float path.
#[derive(Clone, Copy, Debug, PartialEq)]
#[repr(C)]
pub(super) struct Tap {
    pub(super) offset: u32,
    pub(super) wx: u16,
    pub(super) wy: u16,
}

impl Tap {
    pub(super) const NONE: u32 = u32::MAX;
    pub(super) const EDGE: u32 = u32::MAX - 1;
    /// Fractional bits of the weights: 12, the most whose sums fit a `u32` at 8 bits.
    pub(super) const BITS: u32 = 12;
}

/// The constants of [`SourceMap::rows`]: the distortion centre `c` and the output's `oc` (f32),
/// the output's pixel size `s` in input pixels and the last input column and row.
struct SourceFrame {
    c: [f32; 2],
    oc: [f32; 2],
    s: f32,
    xmax: f32,
    ymax: f32,
}

impl SourceFrame {
    /// The sources of output row `y` into `row` (NaN where there is none): the output pixel's
    /// position in the undistorted image, its radius interpolated in the inverse table `lut`,
    /// and that radius's point in the input when inside it (no fused multiply-add: the same
    /// bits as [`SourceFrame::row_avx2`]'s lanes).
    #[inline(always)]
    fn row(&self, lut: &[f32], y: usize, row: &mut [[f32; 2]]) {
        self.row_from(lut, y, 0, row)
    }

    /// [`SourceFrame::row`] for the pixels of row `y` from column `first` on (`row` holds them).
    #[inline(always)]
    fn row_from(&self, lut: &[f32], y: usize, first: usize, row: &mut [[f32; 2]]) {
        let SourceFrame { c, oc, s, xmax, ymax } = *self;
        let last = lut.len().saturating_sub(2);
        for (x, out) in (first..).zip(row.iter_mut()) {
            let t = [c[0] + (x as f32 - oc[0]) * s, c[1] + (y as f32 - oc[1]) * s];
            let dv = [t[0] - c[0], t[1] - c[1]];
            let r = (dv[0] * dv[0] + dv[1] * dv[1]).sqrt();
            let fi = r.floor();
            let i = fi as usize;
            // Past the table (or no table): no source.
            let inside_table = i + 1 < lut.len();
            let k = i.min(last);
            let (l0, l1) = (lut.get(k).copied().unwrap_or(f32::NAN), lut.get(k + 1).copied().unwrap_or(f32::NAN));
            let w = r - fi;
            let ratio = (1.0 - w) * l0 + w * l1;
            let sp = [c[0] + dv[0] * ratio, c[1] + dv[1] * ratio];
            let inside = inside_table && sp[0] >= 0.0 && sp[1] >= 0.0 && sp[0] <= xmax && sp[1] <= ymax;
            *out = if inside { sp } else { [f32::NAN; 2] };
        }
    }

    /// [`SourceFrame::row`] eight pixels at a time in AVX2 lanes (the compiler leaves the loop
    /// scalar: its table lookups are two gathers): the same operations lane by lane, in their
    /// order and without fused multiply-adds, so the same bits; the last pixels of a row (fewer
    /// than eight) and a table of fewer than two entries by [`SourceFrame::row`].
    ///
    /// A pixel has a source where its radius's interval lies in the table (`floor(r) < len − 1`,
    /// false for a NaN or infinite radius) and its point lies in the input; the scalar loop's
    /// other pixels (a NaN or infinite radius there reaches the table, but its point is NaN and
    /// fails the test of the input) have none either way.
    ///
    /// # Safety
    /// The CPU must have AVX2, FMA and SSE4.1.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,sse4.1")]
    unsafe fn row_avx2(&self, lut: &[f32], y: usize, row: &mut [[f32; 2]]) {
        use std::arch::x86_64::*;
        // Widths and table lengths within f32's exact integers (2^24): the lanes' x and the
        // table's length as f32 are exact. Otherwise (never for a bounded image) the scalar loop.
        if lut.len() < 2 || row.len() >= 1 << 24 || lut.len() >= 1 << 24 {
            return self.row(lut, y, row);
        }
        let SourceFrame { c, oc, s, xmax, ymax } = *self;
        let set = _mm256_set1_ps;
        let (c0, c1, oc0, s8) = (set(c[0]), set(c[1]), set(oc[0]), set(s));
        // The row's own coordinate is the same in every lane.
        let t1 = c[1] + (y as f32 - oc[1]) * s;
        let dv1 = set(t1 - c[1]);
        let dv1_sq = _mm256_mul_ps(dv1, dv1);
        let (zero, one, nan) = (_mm256_setzero_ps(), set(1.0), set(f32::NAN));
        let (xmax8, ymax8) = (set(xmax), set(ymax));
        let table_end = set((lut.len() - 1) as f32);
        let last = _mm256_set1_epi32((lut.len() - 2) as i32);
        let lanes = _mm256_setr_epi32(0, 1, 2, 3, 4, 5, 6, 7);
        let blocks = row.len() / 8;
        for b in 0..blocks {
            let x = _mm256_cvtepi32_ps(_mm256_add_epi32(_mm256_set1_epi32((8 * b) as i32), lanes));
            let t0 = _mm256_add_ps(c0, _mm256_mul_ps(_mm256_sub_ps(x, oc0), s8));
            let dv0 = _mm256_sub_ps(t0, c0);
            let r = _mm256_sqrt_ps(_mm256_add_ps(_mm256_mul_ps(dv0, dv0), dv1_sq));
            let fi = _mm256_floor_ps(r);
            let inside_table = _mm256_cmp_ps::<_CMP_LT_OQ>(fi, table_end);
            // Lanes outside the table read its first or last interval (their result is dropped).
            let k = _mm256_min_epi32(_mm256_max_epi32(_mm256_cvttps_epi32(fi), _mm256_setzero_si256()), last);
            let l0 = _mm256_i32gather_ps::<4>(lut.as_ptr(), k);
            let l1 = _mm256_i32gather_ps::<4>(lut.as_ptr().add(1), k);
            let w = _mm256_sub_ps(r, fi);
            let ratio = _mm256_add_ps(_mm256_mul_ps(_mm256_sub_ps(one, w), l0), _mm256_mul_ps(w, l1));
            let sp0 = _mm256_add_ps(c0, _mm256_mul_ps(dv0, ratio));
            let sp1 = _mm256_add_ps(c1, _mm256_mul_ps(dv1, ratio));
            let within = _mm256_and_ps(
                _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(sp0, zero), _mm256_cmp_ps::<_CMP_GE_OQ>(sp1, zero)),
                _mm256_and_ps(_mm256_cmp_ps::<_CMP_LE_OQ>(sp0, xmax8), _mm256_cmp_ps::<_CMP_LE_OQ>(sp1, ymax8)),
            );
            let inside = _mm256_and_ps(inside_table, within);
            let (px, py) = (_mm256_blendv_ps(nan, sp0, inside), _mm256_blendv_ps(nan, sp1, inside));
            // (x0 y0 x1 y1 | x4 y4 x5 y5) and (x2 y2 x3 y3 | x6 y6 x7 y7), put in pixel order.
            let (lo, hi) = (_mm256_unpacklo_ps(px, py), _mm256_unpackhi_ps(px, py));
            let dst = row.as_mut_ptr().add(8 * b).cast::<f32>();
            // SAFETY: pixels 8b..8b + 8 of the row, sixteen f32.
            _mm256_storeu_ps(dst, _mm256_permute2f128_ps::<0x20>(lo, hi));
            _mm256_storeu_ps(dst.add(8), _mm256_permute2f128_ps::<0x31>(lo, hi));
        }
        let done = 8 * blocks;
        self.row_from(lut, y, done, &mut row[done..]);
    }
}

impl SourceMap {
    /// The sources of `plan`'s output pixels (rows in parallel).
    pub fn new(plan: &RemapPlan) -> Result<Self> {
        Self::rows(plan, 0, plan.out_size.1 as usize)
    }

    /// The sources of the output rows `first..first + rows` of `plan` (its first row is the
    /// output's row `first`): the same values as those rows of [`SourceMap::new`].
    pub(super) fn rows(plan: &RemapPlan, first: usize, rows: usize) -> Result<Self> {
        use rayon::prelude::*;
        let (iw, ih) = (plan.in_size.0, plan.in_size.1);
        let (ow, oh) = (plan.out_size.0 as usize, rows);
        let lut: Vec<f32> = plan.lut.to_f32();
        let c = [plan.centre.x as f32, plan.centre.y as f32];
        let oc = [plan.out_centre.x as f32, plan.out_centre.y as f32];
        let s = plan.scale as f32;
        let (xmax, ymax) = ((iw.max(1) - 1) as f32, (ih.max(1) - 1) as f32);
        let mut source = crate::limits::try_filled("the correction's source map", ow * oh, [f32::NAN; 2])?;
        let frame = SourceFrame { c, oc, s, xmax, ymax };
        #[cfg(target_arch = "x86_64")]
        let fast = crate::cpu::has_avx2_fma();
        source.par_chunks_mut(ow.max(1)).enumerate().for_each(|(local, row)| {
            let y = first + local;
            #[cfg(target_arch = "x86_64")]
            if fast {
                // SAFETY: the CPU has AVX2, FMA and SSE4.1 (`has_avx2_fma`).
                return unsafe { frame.row_avx2(&lut, y, row) };
            }
            frame.row(&lut, y, row);
        });
        Ok(SourceMap { width: ow, height: oh, source, in_size: (iw as usize, ih as usize), taps: std::sync::OnceLock::new(), picks: std::sync::OnceLock::new() })
    }

    /// The pixel [`nearest`] picks for every output pixel, as an index into the input (made
    /// once), or `None` for an input too large for 32-bit indices.
    pub(super) fn picks(&self) -> Option<&[u32]> {
        use rayon::prelude::*;
        let (iw, ih) = self.in_size;
        if iw as u64 * ih as u64 >= u64::from(Tap::EDGE) {
            return None;
        }
        Some(self.picks.get_or_init(|| {
            self.source
                .par_iter()
                .map(|sp| {
                    if sp[0].is_nan() {
                        return Tap::NONE;
                    }
                    let (x, y) = nearest(*sp);
                    (y * iw + x) as u32
                })
                .collect()
        }))
    }

    /// The fixed-point taps of every output pixel (made once, rows in parallel, eight pixels at
    /// a time in AVX2 lanes where the CPU has them: [`taps_row_avx2`]), or `None` for an input
    /// too large for 32-bit offsets.
    pub(super) fn taps(&self) -> Option<&[Tap]> {
        use rayon::prelude::*;
        let (iw, ih) = self.in_size;
        if iw as u64 * ih as u64 >= u64::from(Tap::EDGE) {
            return None;
        }
        Some(self.taps.get_or_init(|| {
            let width = self.width.max(1);
            let mut taps = vec![Tap { offset: Tap::NONE, wx: 0, wy: 0 }; self.source.len()];
            #[cfg(target_arch = "x86_64")]
            let fast = crate::cpu::has_avx2_fma();
            taps.par_chunks_mut(width).zip(self.source.par_chunks(width)).for_each(|(taps, source)| {
                #[cfg(target_arch = "x86_64")]
                if fast {
                    // SAFETY: the CPU has AVX2, FMA and SSE4.1 (`has_avx2_fma`).
                    return unsafe { taps_row_avx2(source, taps, iw, ih) };
                }
                taps_row(source, taps, iw, ih);
            });
            taps
        }))
    }
}

/// The fixed-point taps of `source`'s pixels into `taps` (as long), for an input of `iw`×`ih`
/// with fewer than [`Tap::EDGE`] pixels: none where the source is NaN, [`Tap::EDGE`] where its
/// 2×2 neighbourhood leaves the input, else its top-left pixel and the weights of its right and
/// lower neighbours rounded to 1/4096ths.
#[inline(always)]
fn taps_row(source: &[[f32; 2]], taps: &mut [Tap], iw: usize, ih: usize) {
    let one = (1u32 << Tap::BITS) as f32;
    for (tap, sp) in taps.iter_mut().zip(source) {
        *tap = if sp[0].is_nan() {
            Tap { offset: Tap::NONE, wx: 0, wy: 0 }
        } else {
            let (x0, y0) = (sp[0] as usize, sp[1] as usize);
            if x0 + 1 >= iw || y0 + 1 >= ih {
                Tap { offset: Tap::EDGE, wx: 0, wy: 0 }
            } else {
                let w = |t: f32| ((t * one + 0.5) as u32).min(1 << Tap::BITS) as u16;
                Tap { offset: (y0 * iw + x0) as u32, wx: w(sp[0] - x0 as f32), wy: w(sp[1] - y0 as f32) }
            }
        };
    }
}

/// [`taps_row`] eight pixels at a time in AVX2 lanes, the same taps: the truncations, the
/// products and sums of the weights and the offset's wrapping arithmetic lane by lane. Blocks
/// with a lane that is neither a NaN source nor a point with both coordinates in [0, 2³¹) (never
/// in a map made by [`SourceMap::rows`], whose sources lie in the input), the last pixels of a
/// row and inputs with a side of 2³¹ pixels or more go to [`taps_row`].
///
/// # Safety
/// The CPU must have AVX2, FMA and SSE4.1.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2,fma,sse4.1")]
unsafe fn taps_row_avx2(source: &[[f32; 2]], taps: &mut [Tap], iw: usize, ih: usize) {
    use std::arch::x86_64::*;
    let n = source.len().min(taps.len());
    if iw > i32::MAX as usize || ih > i32::MAX as usize || iw == 0 || ih == 0 {
        return taps_row(&source[..n], &mut taps[..n], iw, ih);
    }
    let set = _mm256_set1_ps;
    let (zero, limit) = (_mm256_setzero_ps(), set(2_147_483_648.0));
    let (one, half) = (set((1u32 << Tap::BITS) as f32), set(0.5));
    // x0 + 1 >= iw, as x0 > iw − 2 (and likewise y0).
    let (x_last, y_last) = (_mm256_set1_epi32(iw as i32 - 2), _mm256_set1_epi32(ih as i32 - 2));
    let (top, width) = (_mm256_set1_epi32(1 << Tap::BITS), _mm256_set1_epi32(iw as i32));
    let (none, edge) = (_mm256_set1_epi32(Tap::NONE as i32), _mm256_set1_epi32(Tap::EDGE as i32));
    // The eight lanes' x and y from the pixels' pairs (x0 y0 x1 y1 … in two registers).
    let pick_x = _mm256_setr_epi32(0, 2, 4, 6, 1, 3, 5, 7);
    let mut done = 0;
    while done + 8 <= n {
        let ptr = source.as_ptr().add(done).cast::<f32>();
        // SAFETY: pixels done..done + 8, sixteen f32.
        let (a, b) = (_mm256_loadu_ps(ptr), _mm256_loadu_ps(ptr.add(8)));
        // a = x0 y0 x1 y1 x2 y2 x3 y3 → x0 x1 x2 x3 y0 y1 y2 y3 (and b likewise), then the halves.
        let (a, b) = (_mm256_permutevar8x32_ps(a, pick_x), _mm256_permutevar8x32_ps(b, pick_x));
        let (sx, sy) = (_mm256_permute2f128_ps::<0x20>(a, b), _mm256_permute2f128_ps::<0x31>(a, b));
        let is_nan = _mm256_cmp_ps::<_CMP_UNORD_Q>(sx, sx);
        let in_range = |v: __m256| _mm256_and_ps(_mm256_cmp_ps::<_CMP_GE_OQ>(v, zero), _mm256_cmp_ps::<_CMP_LT_OQ>(v, limit));
        let regular = _mm256_or_ps(is_nan, _mm256_and_ps(in_range(sx), in_range(sy)));
        if _mm256_movemask_ps(regular) != 0xff {
            taps_row(&source[done..done + 8], &mut taps[done..done + 8], iw, ih);
            done += 8;
            continue;
        }
        let (x0, y0) = (_mm256_cvttps_epi32(sx), _mm256_cvttps_epi32(sy));
        let at_edge = _mm256_or_si256(_mm256_cmpgt_epi32(x0, x_last), _mm256_cmpgt_epi32(y0, y_last));
        let weight = |v: __m256, v0: __m256i| {
            let t = _mm256_sub_ps(v, _mm256_cvtepi32_ps(v0));
            // `as u32` saturates a negative product to 0; then at most 4096.
            _mm256_min_epi32(_mm256_max_epi32(_mm256_cvttps_epi32(_mm256_add_ps(_mm256_mul_ps(t, one), half)), _mm256_setzero_si256()), top)
        };
        let weights = _mm256_or_si256(weight(sx, x0), _mm256_slli_epi32::<16>(weight(sy, y0)));
        let offset = _mm256_add_epi32(_mm256_mullo_epi32(y0, width), x0);
        let nan = _mm256_castps_si256(is_nan);
        let offset = _mm256_blendv_epi8(_mm256_blendv_epi8(offset, edge, at_edge), none, nan);
        let weights = _mm256_andnot_si256(_mm256_or_si256(at_edge, nan), weights);
        // (offset, weights) pairs in pixel order.
        let (lo, hi) = (_mm256_unpacklo_epi32(offset, weights), _mm256_unpackhi_epi32(offset, weights));
        let dst = taps.as_mut_ptr().add(done).cast::<__m256i>();
        // SAFETY: taps done..done + 8, sixty-four bytes; `Tap` is `repr(C)`: the offset, then wx
        // and wy (the low and high halves of the second word on a little-endian CPU).
        _mm256_storeu_si256(dst, _mm256_permute2x128_si256::<0x20>(lo, hi));
        _mm256_storeu_si256(dst.add(1), _mm256_permute2x128_si256::<0x31>(lo, hi));
        done += 8;
    }
    taps_row(&source[done..n], &mut taps[done..n], iw, ih);
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{DistortionModel, ModelKind};
    use crate::params::{CorrectParams, Framing};

    /// The vector taps are the scalar taps: seeded random sources over inputs of several sizes
    /// (a side of one pixel among them), with NaN sources, points on and past the last column and
    /// row, and the irregular lanes the scalar loop takes (negative, beyond 2³¹, infinite, a NaN
    /// y under a finite x), in rows that are and are not multiples of the eight lanes.
    #[test]
    fn the_vector_taps_are_the_scalar_taps() {
        #[cfg(target_arch = "x86_64")]
        if crate::cpu::has_avx2_fma() {
            let mut next = crate::testing::xorshift(2718);
            let mut unit = move || (next() % 1_000_003) as f32 / 1_000_003.0;
            let mut kinds = [0usize; 4];
            for (iw, ih) in [(1072usize, 712usize), (1, 9), (9, 1), (17, 23), (3000, 2)] {
                for len in [0usize, 5, 8, 16, 61, 1000] {
                    for regular_only in [true, false] {
                        let source: Vec<[f32; 2]> = (0..len)
                            .map(|_| {
                                let (x, y) = (unit() * iw as f32, unit() * ih as f32);
                                match (unit() * 20.0) as u32 {
                                    0 | 1 => [f32::NAN; 2],
                                    2 => [(iw - 1) as f32, y.min((ih - 1) as f32)],
                                    3 => [x.min((iw - 1) as f32), (ih - 1) as f32],
                                    4 => [(iw as f32 - 1.0 - 1e-3).max(0.0), (ih as f32 - 1.0 - 1e-3).max(0.0)],
                                    5 if !regular_only => [-0.5, y],
                                    6 if !regular_only => [3e9, y],
                                    7 if !regular_only => [x, f32::INFINITY],
                                    8 if !regular_only => [x, f32::NAN],
                                    9 if !regular_only => [2_147_483_520.0, 0.0],
                                    _ => [x, y],
                                }
                            })
                            .collect();
                        let mut plain = vec![Tap { offset: 7, wx: 7, wy: 7 }; len];
                        taps_row(&source, &mut plain, iw, ih);
                        let mut fast = vec![Tap { offset: 9, wx: 9, wy: 9 }; len];
                        // SAFETY: the CPU has AVX2, FMA and SSE4.1.
                        unsafe { taps_row_avx2(&source, &mut fast, iw, ih) };
                        assert_eq!(fast, plain, "{iw}x{ih}, {len} pixels, regular only: {regular_only}");
                        for t in &plain {
                            kinds[match t.offset {
                                Tap::NONE => 0,
                                Tap::EDGE => 1,
                                _ if t.wx > 0 && t.wy > 0 => 2,
                                _ => 3,
                            }] += 1;
                        }
                    }
                }
            }
            // No source, over the edge, inside with both weights, inside on a grid line.
            assert!(kinds.iter().all(|&k| k > 20), "{kinds:?}");
        }
    }

    /// The vector rows are the scalar rows bit for bit: every row of plans of several widths
    /// (multiples of the eight lanes, a tail, fewer pixels than the lanes), models and framings,
    /// with whole tables and tables cut to a third, to three and to two entries (the last
    /// interval, and radii past it, in every row), and a frame whose input is smaller than the
    /// output (points outside the input on every side).
    #[test]
    fn the_vector_rows_are_the_scalar_rows() {
        #[cfg(target_arch = "x86_64")]
        if crate::cpu::has_avx2_fma() {
            let bits = |r: &[[f32; 2]]| r.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect::<Vec<_>>();
            let mut compared = 0usize;
            for (w, h) in [(97u32, 61u32), (640, 9), (8, 5), (7, 3), (1, 4), (33, 40)] {
                for (kind, p1, p2) in [(ModelKind::Division, 0.8, 0.1), (ModelKind::Division, -0.2, 0.0), (ModelKind::Polynomial, 0.05, 0.01)] {
                    let model = DistortionModel::from_normalized(kind, p1, p2, 0.45 * f64::from(w), 0.55 * f64::from(h), w, h);
                    for framing in [Framing::Same, Framing::Authors, Framing::Fit] {
                        let mut params = CorrectParams::default();
                        params.framing = framing;
                        let plan = RemapPlan::new(&model, w, h, &params).unwrap();
                        let full = plan.lut.to_f32();
                        for lut in [full.clone(), full[..(full.len() / 3).max(2)].to_vec(), full[..3.min(full.len())].to_vec(), full[..2.min(full.len())].to_vec()] {
                            for (xmax, ymax) in [((w - 1) as f32, (h - 1) as f32), (0.3 * w as f32, 0.6 * h as f32)] {
                                let frame = SourceFrame { c: [plan.centre.x as f32, plan.centre.y as f32], oc: [plan.out_centre.x as f32, plan.out_centre.y as f32], s: plan.scale as f32, xmax, ymax };
                                for y in 0..plan.out_size.1 as usize {
                                    let mut plain = vec![[0.0f32; 2]; plan.out_size.0 as usize];
                                    frame.row(&lut, y, &mut plain);
                                    let mut fast = vec![[1.0f32; 2]; plain.len()];
                                    // SAFETY: the CPU has AVX2, FMA and SSE4.1.
                                    unsafe { frame.row_avx2(&lut, y, &mut fast) };
                                    assert_eq!(bits(&fast), bits(&plain), "{w}x{h} {kind:?} {p1} {framing:?}, a table of {}, row {y}", lut.len());
                                    compared += plain.iter().filter(|p| !p[0].is_nan()).count();
                                }
                            }
                        }
                    }
                }
            }
            // Most of these pixels have a source: the comparison is not of NaNs alone.
            assert!(compared > 100_000, "{compared}");
        }
    }

    /// The source map's rows, in either build, are the formula's bits pixel by pixel: the output
    /// pixel in the undistorted frame, its radius interpolated in the table, its source where it
    /// lies in the input, none past the table's last full interval (a table cut short, and an
    /// empty or one-entry table) or outside the input.
    #[test]
    fn the_source_map_is_the_formula_pixel_by_pixel() {
        let (w, h) = (97u32, 61u32);
        let formula = |plan: &RemapPlan| -> Vec<[u32; 2]> {
            let lut = plan.lut.to_f32();
            let (c, oc, s) = ([plan.centre.x as f32, plan.centre.y as f32], [plan.out_centre.x as f32, plan.out_centre.y as f32], plan.scale as f32);
            let (xmax, ymax) = ((w - 1) as f32, (h - 1) as f32);
            let mut out = Vec::new();
            for y in 0..plan.out_size.1 as usize {
                for x in 0..plan.out_size.0 as usize {
                    let dv = [(c[0] + (x as f32 - oc[0]) * s) - c[0], (c[1] + (y as f32 - oc[1]) * s) - c[1]];
                    let r = (dv[0] * dv[0] + dv[1] * dv[1]).sqrt();
                    let i = r.floor() as usize;
                    let mut sp = [f32::NAN; 2];
                    if i + 1 < lut.len() {
                        let wgt = r - r.floor();
                        let ratio = (1.0 - wgt) * lut[i] + wgt * lut[i + 1];
                        let q = [c[0] + dv[0] * ratio, c[1] + dv[1] * ratio];
                        if q[0] >= 0.0 && q[1] >= 0.0 && q[0] <= xmax && q[1] <= ymax {
                            sp = q;
                        }
                    }
                    out.push([sp[0].to_bits(), sp[1].to_bits()]);
                }
            }
            out
        };
        let bits = |map: &SourceMap| map.source.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect::<Vec<_>>();
        for (kind, p1, p2) in [(ModelKind::Division, 0.8, 0.1), (ModelKind::Division, -0.2, 0.0), (ModelKind::Polynomial, 0.05, 0.0)] {
            let model = DistortionModel::from_normalized(kind, p1, p2, 0.45 * f64::from(w), 0.55 * f64::from(h), w, h);
            for framing in [Framing::Same, Framing::Authors, Framing::Fit] {
                let mut params = CorrectParams::default();
                params.framing = framing;
                let mut plan = RemapPlan::new(&model, w, h, &params).unwrap();
                let map = SourceMap::new(&plan).unwrap();
                assert!(map.source.iter().any(|p| !p[0].is_nan()));
                assert_eq!(bits(&map), formula(&plan), "{kind:?} {p1} {framing:?}");
                // Both builds of a row, where the CPU has the vector one.
                let frame = SourceFrame { c: [plan.centre.x as f32, plan.centre.y as f32], oc: [plan.out_centre.x as f32, plan.out_centre.y as f32], s: plan.scale as f32, xmax: (w - 1) as f32, ymax: (h - 1) as f32 };
                let lut = plan.lut.to_f32();
                for y in [0usize, 20, plan.out_size.1 as usize - 1] {
                    let mut plain = vec![[0.0f32; 2]; plan.out_size.0 as usize];
                    frame.row(&lut, y, &mut plain);
                    #[cfg(target_arch = "x86_64")]
                    if crate::cpu::has_avx2_fma() {
                        let mut fast = vec![[1.0f32; 2]; plain.len()];
                        // SAFETY: the CPU has AVX2, FMA and SSE4.1.
                        unsafe { frame.row_avx2(&lut, y, &mut fast) };
                        assert_eq!(fast.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect::<Vec<_>>(), plain.iter().map(|p| [p[0].to_bits(), p[1].to_bits()]).collect::<Vec<_>>());
                    }
                }
                // The table cut to a third: the outer pixels have no source.
                plan.lut.ratio.truncate(plan.lut.ratio.len() / 3);
                let cut = SourceMap::new(&plan).unwrap();
                assert!(cut.source.iter().filter(|p| p[0].is_nan()).count() > map.source.iter().filter(|p| p[0].is_nan()).count());
                assert_eq!(bits(&cut), formula(&plan), "{kind:?} {p1} {framing:?}, table cut");
                for n in [0, 1] {
                    plan.lut.ratio.truncate(n);
                    assert!(SourceMap::new(&plan).unwrap().source.iter().all(|p| p[0].is_nan() && p[1].is_nan()), "a table of {n}");
                }
            }
        }
    }
}
