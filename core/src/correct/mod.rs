//! Stage 4, the distortion-free image (§2.4, Alg. 8, 22–23): how the corrected image is framed
//! in the output, and the CPU twin of the GPU remap; the native CPU correction that CPU adapters
//! take is in `native.rs` (re-exported here).
//!
//! An output pixel u is taken to the undistorted frame as `t = c + scale·(u − c_out)` (c the
//! distortion centre, c_out where the centre lands in the output). Its source in the input is
//! `c + (t − c)·ratio(|t − c|)` with the inverse table of [`crate::model::InverseLut`].

use glam::DVec2;

use crate::error::{Error, Result};
use crate::model::{DistortionModel, InverseLut, ModelKind};
use crate::params::{CorrectParams, Framing, Interpolation};

mod native;
mod source_map;
pub use native::{nearest, remap_banded, remap_native, Sample};
pub use source_map::SourceMap;

/// Everything the remap kernel needs for one image.
#[derive(Clone, Debug, PartialEq)]
pub struct RemapPlan {
    /// Input size.
    pub in_size: (u32, u32),
    /// Output size.
    pub out_size: (u32, u32),
    /// Distortion centre, input pixels.
    pub centre: DVec2,
    /// Position of the centre in the output.
    pub out_centre: DVec2,
    /// Undistorted-frame pixels per output pixel.
    pub scale: f64,
    /// The inverse radial table.
    pub lut: InverseLut,
    /// Resampling filter.
    pub interpolation: Interpolation,
}

impl RemapPlan {
    /// Plan the correction of a `width`×`height` image with `model`.
    pub fn new(model: &DistortionModel, width: u32, height: u32, params: &CorrectParams) -> Result<Self> {
        crate::limits::check_pixels(width.into(), height.into())?;
        let (ow, oh) = params.output_size.unwrap_or((width, height));
        if ow == 0 || oh == 0 {
            return Err(Error::param("output-size", format!("{ow}x{oh}"), "must be at least 1x1"));
        }
        crate::limits::check_pixels(ow.into(), oh.into())?;
        let lut = model.inverse_lut(width, height)?;
        let centre = DVec2::new(model.cx, model.cy);
        // Another output size: the view of the input's size is scaled to cover the output and
        // cropped to it (the larger of the two ratios), so `authors` and `same` show nothing
        // that the same-size output does not (no empty bands from a change of aspect ratio);
        // `fit` and `fill` are then solved on the output frame itself.
        // Pixel centres: the first and last ones of the covering side match the input's.
        let span = |n: u32| f64::from(n.max(2) - 1);
        let zoom = (span(ow) / span(width)).max(span(oh) / span(height));
        let out_centre = DVec2::new(
            f64::from(ow.max(1) - 1) / 2.0 + (centre.x - f64::from(width.max(1) - 1) / 2.0) * zoom,
            f64::from(oh.max(1) - 1) / 2.0 + (centre.y - f64::from(height.max(1) - 1) / 2.0) * zoom,
        );
        let mut plan =
            RemapPlan { in_size: (width, height), out_size: (ow, oh), centre, out_centre, scale: 1.0 / zoom, lut, interpolation: params.interpolation };
        plan.scale = match params.framing {
            Framing::Same => 1.0 / zoom,
            Framing::Authors => authors_scale(model, width, height) / zoom,
            Framing::Fit => plan.fit_scale(model),
            Framing::Fill => plan.fill_scale(model),
        };
        if !(plan.scale.is_finite() && plan.scale > 0.0) {
            return Err(Error::NotInvertible { kind: model.kind.name(), k1: model.k1, k2: model.k2, width, height });
        }
        Ok(plan)
    }

    /// The plan of the chroma planes of a 4:2:0 picture (a video frame's U and V, half the
    /// width and height): the same correction in chroma pixels. A chroma sample `u_c` stands for
    /// luma `2·u_c + ½` (centre sited), so the centres become `(c − ½)/2`, the scale is the same
    /// and the inverse table is read at twice the radius (`ratio_c[m] = ratio[2m]`). Both sides
    /// of the input and of the output must be even.
    pub fn chroma_420(&self) -> Result<RemapPlan> {
        let (iw, ih) = self.in_size;
        let (ow, oh) = self.out_size;
        if iw % 2 == 1 || ih % 2 == 1 || ow % 2 == 1 || oh % 2 == 1 {
            return Err(Error::param("chroma plan", format!("{iw}x{ih} -> {ow}x{oh}"), "needs even sides"));
        }
        let half = |p: DVec2| (p - DVec2::splat(0.5)) / 2.0;
        let ratio = self.lut.ratio.iter().step_by(2).copied().collect();
        Ok(RemapPlan {
            in_size: (iw / 2, ih / 2),
            out_size: (ow / 2, oh / 2),
            centre: half(self.centre),
            out_centre: half(self.out_centre),
            scale: self.scale,
            lut: InverseLut { ratio },
            interpolation: self.interpolation,
        })
    }

    /// The source position of output pixel `u`, if the table covers it.
    pub fn source(&self, u: DVec2) -> Option<DVec2> {
        let t = self.centre + (u - self.out_centre) * self.scale;
        let dv = t - self.centre;
        self.lut.ratio_at(dv.length()).map(|r| self.centre + dv * r)
    }

    /// The output frame's boundary points, in output pixels.
    fn frame_boundary(&self, n: usize) -> Vec<DVec2> {
        let (w, h) = (f64::from(self.out_size.0.max(1) - 1), f64::from(self.out_size.1.max(1) - 1));
        boundary(w, h, n)
    }

    /// Smallest scale that shows every input pixel.
    fn fit_scale(&self, model: &DistortionModel) -> f64 {
        let (w, h) = (f64::from(self.in_size.0.max(1) - 1), f64::from(self.in_size.1.max(1) - 1));
        let (ow, oh) = (f64::from(self.out_size.0.max(1) - 1), f64::from(self.out_size.1.max(1) - 1));
        let c = self.centre;
        let oc = self.out_centre;
        let mut s: f64 = 0.0;
        for b in boundary(w, h, 512) {
            let b = into_domain(model, b);
            let (x, y) = model.undistort(b.x, b.y);
            let d = DVec2::new(x, y) - c;
            let room_x = if d.x > 0.0 { ow - oc.x } else { oc.x };
            let room_y = if d.y > 0.0 { oh - oc.y } else { oc.y };
            if room_x > 0.0 {
                s = s.max(d.x.abs() / room_x);
            }
            if room_y > 0.0 {
                s = s.max(d.y.abs() / room_y);
            }
        }
        s
    }

    /// Largest scale at which every output pixel has a source inside the input.
    fn fill_scale(&self, model: &DistortionModel) -> f64 {
        let (w, h) = (f64::from(self.in_size.0.max(1) - 1), f64::from(self.in_size.1.max(1) - 1));
        let inside = |p: DVec2| p.x >= -1e-9 && p.y >= -1e-9 && p.x <= w + 1e-9 && p.y <= h + 1e-9 && model.in_domain(p.x, p.y, 1e-9);
        let boundary = self.frame_boundary(512);
        let ok = |s: f64| {
            boundary.iter().all(|&u| {
                let t = self.centre + (u - self.out_centre) * s;
                let dv = t - self.centre;
                self.lut.ratio_at(dv.length()).is_some_and(|r| inside(self.centre + dv * r))
            })
        };
        let mut hi = self.fit_scale(model).max(1e-6);
        let mut lo = 0.0;
        if ok(hi) {
            return hi;
        }
        for _ in 0..60 {
            let mid = 0.5 * (lo + hi);
            if ok(mid) {
                lo = mid;
            } else {
                hi = mid;
            }
        }
        // A hair inside, so that the kernel's single-precision sources stay in the image.
        lo * (1.0 - 1e-4)
    }
}

/// `p` pulled towards the centre of the model's image circle onto the circle when it lies
/// outside it (a point of the frame in a fisheye's black surround); `p` itself otherwise.
fn into_domain(model: &DistortionModel, p: DVec2) -> DVec2 {
    match model.circle {
        Some(c) => {
            let centre = DVec2::new(c.x, c.y);
            let d = p - centre;
            let r = d.length();
            if r > c.r {
                centre + d * (c.r / r)
            } else {
                p
            }
        }
        None => p,
    }
}

fn boundary(w: f64, h: f64, n: usize) -> Vec<DVec2> {
    let mut v = Vec::with_capacity(4 * (n + 1));
    for i in 0..=n {
        let f = i as f64 / n as f64;
        v.push(DVec2::new(f * w, 0.0));
        v.push(DVec2::new(f * w, h));
        v.push(DVec2::new(0.0, f * h));
        v.push(DVec2::new(w, f * h));
    }
    v
}

/// The authors' framing: the scale (undistorted pixels per output pixel) of their program's
/// corrected image, which fits the input's size by the middle of two opposite edges — the top
/// and bottom ones for the division model (its "amplification factor" 3), the left and right ones
/// for the polynomial model (2) — taking the smaller of the two ratios.
///
/// Their program reads a PNG with its rows reversed and measures both ratios against one
/// distance: the centre's from the edge it takes as y = 0 (our bottom row, H − 1 − cy) for the
/// division model, from x = 0 (cx) for the polynomial one; and it places the far edge one pixel
/// beyond the last row or column (at y = −1 in our rows, x = W). So the division model's scale
/// is min(R(cy + 1), R(H − 1 − cy)) / (H − 1 − cy) and the polynomial model's
/// min(R(W − cx), R(cx)) / cx, R(r) the corrected radius at radius r along that axis. This is
/// what their images show: checked by hand against their corrected images of the example and of
/// 52 views of three real cameras (mean difference 0.46–0.79 grey levels, where the rule before
/// stop 31, each ratio against its own distance, differed by up to 74 when the centre lay above
/// the middle, or right of it); the closed form is this module's test.
///
/// For a model defined over an image circle (not theirs), each edge's middle is first pulled
/// onto the circle, towards its centre, and each ratio is taken against that point's own radius;
/// so too where their distance is zero (a centre on that row or column, where their program
/// divides by zero).
pub fn authors_scale(model: &DistortionModel, width: u32, height: u32) -> f64 {
    let c = DVec2::new(model.cx, model.cy);
    let (w, h) = (f64::from(width.max(1) - 1), f64::from(height.max(1) - 1));
    let radius = |e: DVec2| {
        let (x, y) = model.undistort(e.x, e.y);
        (DVec2::new(x, y) - c).length()
    };
    let positive = |s: f64| (s.is_finite() && s > 0.0).then_some(s);
    // Each edge's middle against its own radius (pulled onto the image circle first, if any):
    // the rule over an image circle, and where the authors' distance is zero.
    let local = || {
        let ends = match model.kind {
            ModelKind::Division => [DVec2::new(c.x, 0.0), DVec2::new(c.x, h)],
            ModelKind::Polynomial => [DVec2::new(0.0, c.y), DVec2::new(w, c.y)],
        };
        ends.iter()
            .filter_map(|&e| {
                let e = into_domain(model, e);
                let r = (e - c).length();
                (r > 0.0).then(|| radius(e) / r).and_then(positive)
            })
            .fold(f64::INFINITY, f64::min)
    };
    let (ends, base) = match model.kind {
        ModelKind::Division => ([DVec2::new(c.x, -1.0), DVec2::new(c.x, h)], h - c.y),
        ModelKind::Polynomial => ([DVec2::new(w + 1.0, c.y), DVec2::new(0.0, c.y)], c.x),
    };
    let scale = if model.circle.is_some() || !(base > 0.0) {
        local()
    } else {
        ends.iter().filter_map(|&e| positive(radius(e) / base)).fold(f64::INFINITY, f64::min)
    };
    scale.min(1e6)
}

/// CPU twin of `shaders/remap.wgsl` (bilinear only) on an interleaved image with `channels`
/// channels of values in [0, 1]; empty pixels are 0.
pub fn remap_cpu(plan: &RemapPlan, src: &[f32], channels: usize) -> Vec<f32> {
    let (iw, ih) = (plan.in_size.0 as usize, plan.in_size.1 as usize);
    let (ow, oh) = (plan.out_size.0 as usize, plan.out_size.1 as usize);
    let lut: Vec<f32> = plan.lut.to_f32();
    let c = [plan.centre.x as f32, plan.centre.y as f32];
    let oc = [plan.out_centre.x as f32, plan.out_centre.y as f32];
    let s = plan.scale as f32;
    let mut out = vec![0.0f32; ow * oh * channels];
    let texel = |x: i32, y: i32, k: usize| {
        let xc = x.clamp(0, iw as i32 - 1) as usize;
        let yc = y.clamp(0, ih as i32 - 1) as usize;
        src[(yc * iw + xc) * channels + k]
    };
    for y in 0..oh {
        for x in 0..ow {
            let t = [c[0] + (x as f32 - oc[0]) * s, c[1] + (y as f32 - oc[1]) * s];
            let dv = [t[0] - c[0], t[1] - c[1]];
            let r = (dv[0] * dv[0] + dv[1] * dv[1]).sqrt();
            let fi = r.floor();
            let i = fi as usize;
            if i + 1 >= lut.len() {
                continue;
            }
            let w = r - fi;
            let ratio = (1.0 - w) * lut[i] + w * lut[i + 1];
            let sp = [c[0] + dv[0] * ratio, c[1] + dv[1] * ratio];
            if !(sp[0] >= 0.0 && sp[1] >= 0.0 && sp[0] <= (iw - 1) as f32 && sp[1] <= (ih - 1) as f32) {
                continue;
            }
            let f = [sp[0].floor(), sp[1].floor()];
            let tt = [sp[0] - f[0], sp[1] - f[1]];
            let (x0, y0) = (f[0] as i32, f[1] as i32);
            for k in 0..channels {
                let a = texel(x0, y0, k);
                let b = texel(x0 + 1, y0, k);
                let cc = texel(x0, y0 + 1, k);
                let d = texel(x0 + 1, y0 + 1, k);
                let top = a + (b - a) * tt[0];
                let bot = cc + (d - cc) * tt[0];
                out[(y * ow + x) * channels + k] = top + (bot - top) * tt[1];
            }
        }
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::ImageCircle;

    fn close(a: f64, b: f64) -> bool {
        (a - b).abs() <= 1e-12 * b.abs()
    }

    #[test]
    fn the_authors_framing_is_their_programs_formula() {
        // R(r), the corrected radius, by the closed forms of the two models.
        let (w, h) = (1072u32, 712u32);
        let hl = f64::from(h - 1);
        let division = |cx: f64, cy: f64| DistortionModel { kind: ModelKind::Division, k1: -1.5e-6, k2: -1.2e-12, cx, cy, circle: None };
        let polynomial = |cx: f64, cy: f64| DistortionModel { kind: ModelKind::Polynomial, k1: 8.0e-7, k2: 8.8e-12, cx, cy, circle: None };
        let r_div = |m: &DistortionModel, r: f64| r / (1.0 + m.k1 * r * r + m.k2 * r.powi(4));
        let r_pol = |m: &DistortionModel, r: f64| r * (1.0 + m.k1 * r * r + m.k2 * r.powi(4));
        // The division model, its centre above the middle (the example's: their scale is set by
        // the top edge, one row beyond the first, over the centre's distance to the bottom row),
        // and below it (the bottom edge over that same distance: the local ratio).
        for cy in [349.222, 300.0, 400.0, 355.5] {
            let m = division(523.31, cy);
            let want = r_div(&m, cy + 1.0).min(r_div(&m, hl - cy)) / (hl - cy);
            assert!(close(authors_scale(&m, w, h), want), "cy {cy}: {} against {want}", authors_scale(&m, w, h));
        }
        // Below the middle the bottom edge sets it: R(H − 1 − cy)/(H − 1 − cy), as a symmetric rule
        // would give; above it the scale is smaller than that rule's (the picture zoomed in).
        let low = division(523.31, 400.0);
        assert!(close(authors_scale(&low, w, h), r_div(&low, hl - 400.0) / (hl - 400.0)));
        let high = division(523.31, 300.0);
        assert!(authors_scale(&high, w, h) < (r_div(&high, 300.0) / 300.0).min(r_div(&high, hl - 300.0) / (hl - 300.0)));
        // The polynomial model: the left and right edges (the right one a column beyond the last),
        // over the centre's distance to the left one.
        for cx in [527.685, 480.0, 600.0] {
            let m = polynomial(cx, 347.786);
            let want = r_pol(&m, f64::from(w) - cx).min(r_pol(&m, cx)) / cx;
            assert!(close(authors_scale(&m, w, h), want), "cx {cx}");
        }
        // A centre on the row their distances are taken from (they divide by zero): the top
        // edge's own ratio.
        let m = division(500.0, 399.0);
        assert!(close(authors_scale(&m, w, 400), r_div(&m, 399.0) / 399.0));
        // A model over an image circle (not the authors'): each edge's middle pulled onto the
        // circle (from 350 and 361 px to its 300, the centre at the circle's), each
        // ratio against its own radius.
        let circle = ImageCircle { x: 530.0, y: 350.0, r: 300.0 };
        let m = DistortionModel { circle: Some(circle), ..division(530.0, 350.0) };
        assert!(close(authors_scale(&m, w, h), r_div(&m, 300.0) / 300.0));
    }
}
