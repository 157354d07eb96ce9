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
    /// and that radius's point in the input when inside it. Written without a branch, so that
    /// the compiler makes it a loop over eight pixels at once where the CPU allows; every
    /// operation is the same either way (no fused multiply-add), so the same bits.
    #[inline(always)]
    fn row(&self, lut: &[f32], y: usize, row: &mut [[f32; 2]]) {
        let SourceFrame { c, oc, s, xmax, ymax } = *self;
        let last = lut.len().saturating_sub(2);
        for (x, out) in row.iter_mut().enumerate() {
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

    /// [`SourceFrame::row`] compiled for AVX2, FMA and SSE4.1 (a floor is one instruction).
    ///
    /// # Safety
    /// The CPU must have AVX2, FMA and SSE4.1.
    #[cfg(target_arch = "x86_64")]
    #[target_feature(enable = "avx2,fma,sse4.1")]
    unsafe fn row_avx2(&self, lut: &[f32], y: usize, row: &mut [[f32; 2]]) {
        self.row(lut, y, row)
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

    /// The fixed-point taps of every output pixel (made once), or `None` for an input too large
    /// for 32-bit offsets.
    pub(super) fn taps(&self) -> Option<&[Tap]> {
        use rayon::prelude::*;
        let (iw, ih) = self.in_size;
        if iw as u64 * ih as u64 >= u64::from(Tap::EDGE) {
            return None;
        }
        let one = (1u32 << Tap::BITS) as f32;
        Some(self.taps.get_or_init(|| {
            self.source
                .par_iter()
                .map(|sp| {
                    if sp[0].is_nan() {
                        return Tap { offset: Tap::NONE, wx: 0, wy: 0 };
                    }
                    let (x0, y0) = (sp[0] as usize, sp[1] as usize);
                    if x0 + 1 >= iw || y0 + 1 >= ih {
                        return Tap { offset: Tap::EDGE, wx: 0, wy: 0 };
                    }
                    let w = |t: f32| ((t * one + 0.5) as u32).min(1 << Tap::BITS) as u16;
                    Tap { offset: (y0 * iw + x0) as u32, wx: w(sp[0] - x0 as f32), wy: w(sp[1] - y0 as f32) }
                })
                .collect()
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{DistortionModel, ModelKind};
    use crate::params::{CorrectParams, Framing};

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
