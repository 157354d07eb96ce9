//! The PanoTools family: a Lensfun database entry and a Hugin project (`.pto`).

use glam::DVec2;

use super::fit::{self, Stats};
use super::{default_focal, fit_failed, px, ExportFile, ExportOptions, Exported, Residual, TOLERANCE_PX};
use crate::correct::RemapPlan;
use crate::error::Result;
use crate::model::DistortionModel;

/// Radius normalisation of PanoTools and Hugin: 1 is half the shorter image side.
fn panotools_norm(width: u32, height: u32) -> f64 {
    f64::from(width.min(height)) / 2.0
}

/// Lensfun's (0.3): 1 is half the shorter side of the calibration's aspect ratio fitted to the
/// diagonal between the corner pixels' centres, hypot(w − 1, h − 1) / (2 hypot(long/short, 1))
/// (measured against lensfunpy: 239.58 px on a 640x480 image, not 240).
fn lensfun_norm(width: u32, height: u32) -> f64 {
    let (w, h) = (f64::from(width.max(2) - 1), f64::from(height.max(2) - 1));
    let aspect = f64::from(width.max(height)) / f64::from(width.min(height).max(1));
    0.5 * w.hypot(h) / aspect.hypot(1.0)
}

/// The PanoTools polynomial r_d = r'(a ρ³ + b ρ² + c ρ + 1 − a − b − c), ρ = r'/n, keeps the
/// radius n (half the shorter side) fixed rather than the scale at the centre, so its undistorted
/// frame is ours scaled by some s about the centre (r' = s·r_u), which the user's output field
/// of view absorbs. s is searched (from a fifth to five times n / r̂(n)); for each, a, b, c are
/// fitted by least squares to the error in r_d, or in r_u (weighted by our model's slope dr_u/dr_d,
/// what an inverse sees). The pick minimises the RMS error of the forward map over the image
/// (what `nona` and Lensfun's correction evaluate), about `centre`. Returns (a, b, c, s).
fn fit_ptlens(model: &DistortionModel, width: u32, height: u32, centre: DVec2, samples: &[(f64, f64)], n: f64) -> Option<([f64; 3], f64)> {
    // The scale at n, or at the edge of the model's domain when n lies beyond it (a fisheye's
    // image circle smaller than the frame: past its rim the model is not defined).
    let at = n.min(model.r_max(width, height));
    let s0 = at / model.radial(at);
    if !(s0.is_finite() && s0 > 0.0) {
        return None;
    }
    let slope: Vec<f64> = samples.iter().map(|&(_, rd)| model.radial_derivative(rd).abs()).collect();
    // (a, b, c), s, score
    let mut best: Option<([f64; 3], f64, f64)> = None;
    for i in 0..=80 {
        let scale = s0 * 25f64.powf(f64::from(i) / 80.0) / 5.0;
        for by_ru in [false, true] {
            let rows: Vec<(Vec<f64>, f64)> = samples
                .iter()
                .zip(&slope)
                .map(|(&(ru, rd), &sl)| {
                    let w = if by_ru { sl } else { 1.0 };
                    let r = scale * ru;
                    let rho = r / n;
                    (vec![w * r * (rho.powi(3) - 1.0), w * r * (rho * rho - 1.0), w * r * (rho - 1.0)], w * (rd - r))
                })
                .collect();
            let Some(v) = fit::least_squares(&rows) else { continue };
            let abc = [v[0], v[1], v[2]];
            let map = ptlens(abc, n, scale);
            let score = fit::forward(model, width, height, centre, &map).rms;
            let better = |(_, _, b): ([f64; 3], f64, f64)| score < b;
            if best.is_none_or(better) {
                best = Some((abc, scale, score));
            }
        }
    }
    best.map(|(abc, s, _)| (abc, s))
}

/// The PanoTools map, taking our undistorted radius.
fn ptlens(abc: [f64; 3], n: f64, scale: f64) -> impl Fn(f64) -> f64 {
    move |ru: f64| {
        let r = scale * ru;
        let rho = r / n;
        r * (abc[0] * rho.powi(3) + abc[1] * rho * rho + abc[2] * rho + 1.0 - abc[0] - abc[1] - abc[2])
    }
}

/// Lensfun's reverse (undistorting) ptlens map, as Lensfun 0.3 computes it: Newton's method on
/// ρ(aρ³ + bρ² + cρ + 1 − a − b − c) = ρ_d in its units (ρ = r'/n), started at ρ = ρ_d, stopped
/// when the residual is below 10⁻⁵, and given up after six steps, when the point is left where
/// it is (as it is for a negative root). Takes the distorted radius in pixels; gives our
/// undistorted radius (r' over the scale s) and whether the iteration converged.
fn lensfun_newton(abc: [f64; 3], n: f64, scale: f64) -> impl Fn(f64) -> (f64, bool) {
    const NEWTON_EPS: f64 = 1e-5;
    let [a, b, c] = abc.map(|v| f64::from(v as f32));
    let d = 1.0 - a - b - c;
    move |rd_px: f64| {
        let rd = rd_px / n;
        let mut ru = rd;
        let mut step = 0;
        let converged = loop {
            let f = ru * (a * ru * ru * ru + b * ru * ru + c * ru + d) - rd;
            if (-NEWTON_EPS..NEWTON_EPS).contains(&f) {
                break ru >= 0.0;
            }
            if step > 5 {
                break false;
            }
            ru -= f / (4.0 * a * ru * ru * ru + 3.0 * b * ru * ru + 2.0 * c * ru + d);
            step += 1;
        };
        (if converged { ru } else { rd } * n / scale, converged)
    }
}

/// Both directions of a radial map about `centre`, the inverse iterated to convergence (as
/// Lensfun's and Hugin's Newton iterations do where the map is increasing).
fn both_ways(model: &DistortionModel, width: u32, height: u32, centre: DVec2, distort: &dyn Fn(f64) -> f64) -> (Stats, Stats, bool) {
    let forward = fit::forward(model, width, height, centre, distort);
    let limit = 1.5 * fit::max_undistorted_radius(model, width, height, centre);
    let inverse = fit::inverse(model, width, height, centre, &fit::exact_inverse(distort, limit));
    (forward, inverse, fit::increasing(distort, limit / 1.5))
}

fn gcd(a: u32, b: u32) -> u32 {
    if b == 0 {
        a.max(1)
    } else {
        gcd(b, a % b)
    }
}

pub(super) fn lensfun(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    let n = lensfun_norm(width, height);
    let s = fit::samples(model, width, height);
    // Lensfun assumes the distortion centre at the image centre.
    let ic = DVec2::new(f64::from(width.max(1) - 1) / 2.0, f64::from(height.max(1) - 1) / 2.0);
    let (abc, scale) = fit_ptlens(model, width, height, ic, &s, n).ok_or_else(|| fit_failed("ptlens"))?;
    let k = fit::fit_even_polynomial(&s, n, 2).ok_or_else(|| fit_failed("poly5"))?;
    let (fw, _, monotonic) = both_ways(model, width, height, ic, &ptlens(abc, n, scale));
    // The reverse as Lensfun computes it (six Newton steps at most), not to convergence: on a
    // strong curve (a fisheye's) its Newton does not converge over part of the image.
    let newton = lensfun_newton(abc, n, scale);
    let inv = fit::inverse(model, width, height, ic, &|rd| Some(newton(rd).0));
    let converges = fit::radii(model, width, height, ic).into_iter().all(|rd| newton(rd).1);
    let res = Residual::new(fw, inv, false);
    let p5 = fit::forward(model, width, height, ic, &fit::even_polynomial(k.clone(), n));
    let focal = opts.focal_mm.unwrap_or(0.0);
    let g = gcd(width, height);
    let fold = match (monotonic, converges) {
        (true, true) => "",
        (false, _) => "\n         WARNING: the fitted polynomial is not increasing over the image: Lensfun's reverse (distorting) Newton fails there.",
        (true, false) => "\n         WARNING: Lensfun's reverse Newton (six steps) does not converge over part of the image: its reverse map is wrong there (the inverse above is what it gives).",
    };
    // Database version 1: what released Lensfun (0.3.x) reads; later versions read it too.
    let xml = format!(
        "<lensdatabase version=\"1\">\n    <!-- straighten: ptlens, least-squares fit of the {} model over the image (r = 1 at Lensfun's {n:.3} px,\n         centre at the image centre; the estimated centre is ({:.1}, {:.1}); ptlens's corrected frame is straighten's scaled by {scale:.6}).\n         forward (lfModifier correcting an image, ApplySubpixelGeometryDistortion): max {} px, RMS {} px;\n         inverse (lfModifier with reverse = true: Lensfun's Newton, at most six steps from r_u = r_d): max {} px, RMS {} px; poly5 forward: max {} px.{fold}\n         Pass: a camera or crop factor of 1, focal {focal} mm, a {width}x{height} image (lensfunpy: Database(paths=[this file]), Modifier(lens, 1, {width}, {height})). -->\n    <lens>\n        <maker>Unknown</maker>\n        <model>straighten estimate</model>\n        <mount>Generic</mount>\n        <cropfactor>1</cropfactor>\n        <aspect-ratio>{}:{}</aspect-ratio>\n        <calibration>\n            <distortion model=\"ptlens\" focal=\"{focal}\" a=\"{:.8}\" b=\"{:.8}\" c=\"{:.8}\" />\n            <!-- <distortion model=\"poly5\" focal=\"{focal}\" k1=\"{:.8}\" k2=\"{:.8}\" /> -->\n        </calibration>\n    </lens>\n</lensdatabase>\n",
        model.kind,
        model.cx,
        model.cy,
        px(res.max_px),
        px(res.rms_px),
        px(res.inverse_max_px),
        px(res.inverse_rms_px),
        px(p5.max),
        width / g,
        height / g,
        abc[0],
        abc[1],
        abc[2],
        k[0],
        k[1]
    );
    let summary = format!("Lensfun ptlens fit (database version 1): {}", res.describe());
    Ok(Exported::single("_lensfun.xml", xml.into_bytes(), res, summary))
}

pub(super) fn hugin(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    let n = panotools_norm(width, height);
    let s = fit::samples(model, width, height);
    // Hugin's d, e: shift of the distortion centre from the image centre, in pixels.
    let ic = DVec2::new(f64::from(width.max(1) - 1) / 2.0, f64::from(height.max(1) - 1) / 2.0);
    let c = DVec2::new(model.cx, model.cy);
    let (abc, scale) = fit_ptlens(model, width, height, c, &s, n).ok_or_else(|| fit_failed("Hugin"))?;
    let (d, e) = (c.x - ic.x, c.y - ic.y);
    let (fw, inv, monotonic) = both_ways(model, width, height, c, &ptlens(abc, n, scale));
    let res = Residual::new(fw, inv, false);
    // The output: a rectilinear view of the input's camera at the framing straighten uses. An
    // output pixel o from the output's centre looks along tan φ = o / F_out; the input's ideal
    // (PanoTools) radius is F·tan φ, ours that over the PanoTools scale s, and straighten's
    // output pixel is ours over the plan's scale S: so F_out = F / (S·s).
    let plan = RemapPlan::new(model, width, height, &opts.correct)?;
    let (ow, oh) = plan.out_size;
    let f = default_focal(width, height, opts);
    let f_out = f / (plan.scale * scale);
    let v_in = 2.0 * (f64::from(width) / (2.0 * f)).atan().to_degrees();
    let v_out = 2.0 * (f64::from(ow) / (2.0 * f_out)).atan().to_degrees();
    let out_mid = DVec2::new(f64::from(ow.max(1) - 1) / 2.0, f64::from(oh.max(1) - 1) / 2.0);
    let shift = out_mid - plan.out_centre;
    let image = opts.image.clone().unwrap_or_else(|| "image.png".into());
    let image = image.replace('"', "");
    let fold = if monotonic {
        String::new()
    } else {
        "# WARNING: the fitted polynomial is not increasing over the image: PanoTools leaves the pixels past its turning point empty.\n".into()
    };
    let pto = format!(
        "# hugin project file, written by straighten\n#hugin_ptoversion 2\n\
         # straighten: PanoTools lens a, b, c (r = 1 at half the shorter side) and centre shift d, e (pixels), least-squares fit of the {} model over the image.\n\
         #   forward (nona, Hugin's remapping): max {} px, RMS {} px; inverse (iterated to convergence): max {} px, RMS {} px\n\
         # Output: {ow}x{oh}, rectilinear, the view straighten's corrected image has (framing {}), except that nona keeps the\n\
         # distortion centre at the output's centre: nona's output is straighten's shifted by ({:.3}, {:.3}) px.\n\
         # The PanoTools frame is straighten's undistorted frame scaled by {scale:.6}; field of view from a focal of {f:.1} px.\n\
         # Render: nona -o corrected THIS.pto{}\n{fold}\
         p f0 w{ow} h{oh} v{v_out:.10} k0 E0 R0 n\"TIFF_m c:LZW\"\n\
         m i5\n\
         i w{width} h{height} f0 v{v_in:.10} Ra0 Rb0 Rc0 Rd0 Re0 Eev0 Er1 Eb1 r0 p0 y0 TrX0 TrY0 TrZ0 Tpy0 Tpp0 j0 a{:.10} b{:.10} c{:.10} d{d:.6} e{e:.6} g0 t0 Va1 Vb0 Vc0 Vd0 Vx0 Vy0 Vm5 n\"{image}\"\n",
        model.kind,
        px(res.max_px),
        px(res.rms_px),
        px(res.inverse_max_px),
        px(res.inverse_rms_px),
        format!("{:?}", opts.correct.framing).to_lowercase(),
        shift.x,
        shift.y,
        if opts.image.is_some() { String::new() } else { " IMAGE (the project names image.png: give nona the photo)".into() },
        abc[0],
        abc[1],
        abc[2],
    );
    let summary = format!(
        "Hugin project (PanoTools a, b, c, d, e fit): {}; nona's output is straighten's shifted by ({:.2}, {:.2}) px",
        res.describe(),
        shift.x,
        shift.y
    );
    let warning = (!res.within_tolerance() || !monotonic).then(|| format!("{summary}: beyond {TOLERANCE_PX} px, see the file's comment"));
    Ok(Exported { files: vec![ExportFile { suffix: ".pto".into(), bytes: pto.into_bytes(), note: summary.clone(), warning }], residual: res, summary })
}
