//! Maps and command lines for ffmpeg's `remap` and `lenscorrection` filters (issue 21).
//!
//! `remap` takes two 16-bit grey maps the size of the output: the source column and row of each
//! output pixel, picked by nearest neighbour (ffmpeg 5–7 has no other interpolation for it), the
//! pixels `--interpolation nearest` picks; a value outside the input is painted with the filter's
//! `fill` colour. The maps are exact up to that rounding (at most √2/2 px). `lenscorrection` holds a polynomial in the radius normalised
//! by half the diagonal, r_src = r_tgt (1 + k1 ρ² + k2 ρ⁴), the output the input's size with the
//! scale 1 at the centre (`--framing same` only); it interpolates bilinearly. Its fit is given
//! with its residual, or refused with the reason.

use glam::DVec2;

use super::{fit, ExportFile, ExportOptions, Exported, Residual, TOLERANCE_PX};
use crate::correct::{nearest, RemapPlan, SourceMap};
use crate::error::{Error, Result};
use crate::model::DistortionModel;
use crate::params::Framing;

/// A map value that no input pixel has: `remap` fills it.
const UNMAPPED: u16 = u16::MAX;

/// ffmpeg's bound on lenscorrection's k1 and k2.
const LENSCORRECTION_K_MAX: f64 = 1.0;

pub(super) fn ffmpeg(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    if width >= u32::from(UNMAPPED) || height >= u32::from(UNMAPPED) {
        return Err(Error::InvalidModel { reason: format!("ffmpeg's 16-bit maps hold sides below {UNMAPPED} px; this image is {width}x{height}") });
    }
    let plan = RemapPlan::new(model, width, height, &opts.correct)?;
    let (ow, oh) = plan.out_size;
    // The pixels picked as `--interpolation nearest` picks them: from the correction's own source
    // map (f32, the kernel's arithmetic) and `correct::nearest`, so that ffmpeg's frames are
    // straighten's nearest `apply` pixel for pixel (an f64 source would round the other way on
    // the few pixels within 1e-4 px of a half). The residual: the distance from the exact source.
    let map = SourceMap::new(&plan)?;
    let mut xmap = Vec::with_capacity(map.source.len());
    let mut ymap = Vec::with_capacity(map.source.len());
    let (mut worst, mut sum2, mut n) = (0.0f64, 0.0f64, 0usize);
    for (i, sp) in map.source.iter().enumerate() {
        if sp[0].is_nan() {
            xmap.push(UNMAPPED);
            ymap.push(UNMAPPED);
            continue;
        }
        let (x, y) = nearest(*sp);
        let u = DVec2::new((i % map.width) as f64, (i / map.width) as f64);
        if let Some(p) = plan.source(u) {
            let e = p.distance(DVec2::new(x as f64, y as f64));
            worst = worst.max(e);
            sum2 += e * e;
            n += 1;
        }
        xmap.push(x as u16);
        ymap.push(y as u16);
    }
    let rms = if n > 0 { (sum2 / n as f64).sqrt() } else { 0.0 };
    let stem = opts.stem.as_deref().unwrap_or("image");
    let input = opts.image.as_deref().unwrap_or("INPUT");
    let lens = lenscorrection(model, width, height, opts);
    let framing = opts.correct.framing.name();
    let mut text = String::new();
    text.push_str(&format!(
        "# straighten's model for ffmpeg: {} k1 {:e} k2 {:e} centre ({}, {}) on {width}x{height}, {framing} framing, output {ow}x{oh}\n",
        model.kind.name(),
        model.k1,
        model.k2,
        model.cx,
        model.cy
    ));
    text.push_str(&format!(
        "# remap: {stem}_ffmpeg_xmap.pgm and {stem}_ffmpeg_ymap.pgm, 16-bit, the source column and row of every output pixel\n\
         # (nearest neighbour: the filter has no other; {:.3} px from the exact source at most, RMS {:.3} px); {UNMAPPED} where no input pixel is.\n\
         # The pixels of `straighten apply --interpolation nearest` with the same model and framing.\n\
         # For a video, add -c:a copy to keep the audio, and codec options as wanted.\n",
        worst, rms
    ));
    text.push_str(&format!(
        "ffmpeg -i {} -i {} -i {} -filter_complex '[0:v][1:v][2:v]remap=fill=black[out]' -map '[out]' {}\n",
        quote(input),
        quote(&format!("{stem}_ffmpeg_xmap.pgm")),
        quote(&format!("{stem}_ffmpeg_ymap.pgm")),
        quote(&format!("{stem}_remapped.png"))
    ));
    match &lens {
        Ok(l) => {
            text.push_str(&format!(
                "# lenscorrection (bilinear): r_src = r_tgt (1 + k1 rho^2 + k2 rho^4), rho = r_tgt / half the diagonal; fitted, \
                 max {:.3} px, RMS {:.3} px from the model over the output's radii\n",
                l.max, l.rms
            ));
            text.push_str(&format!(
                "ffmpeg -i {} -vf 'lenscorrection=cx={:.9}:cy={:.9}:k1={:.9}:k2={:.9}:i=bilinear' {}\n",
                quote(input),
                l.cx,
                l.cy,
                l.k1,
                l.k2,
                quote(&format!("{stem}_lenscorrection.png"))
            ));
        }
        Err(reason) => text.push_str(&format!("# lenscorrection cannot hold this model: {reason}\n")),
    }
    let residual = Residual { max_px: worst, rms_px: rms, inverse_max_px: worst, inverse_rms_px: rms, exact: false };
    let lens_note = match &lens {
        Ok(l) => format!("lenscorrection fit max {:.3} px", l.max),
        Err(reason) => format!("no lenscorrection: {reason}"),
    };
    let file = |suffix: &str, bytes: Vec<u8>, note: String| ExportFile { suffix: suffix.into(), bytes, note, warning: None };
    let warning = match &lens {
        Ok(l) if l.max > TOLERANCE_PX => Some(format!("ffmpeg's lenscorrection fit is {:.3} px from the model (the remap maps are exact)", l.max)),
        _ => None,
    };
    let summary = format!("ffmpeg remap maps ({ow}x{oh}, {framing} framing, nearest, max {worst:.3} px) and commands; {lens_note}");
    Ok(Exported {
        files: vec![
            file("_ffmpeg_xmap.pgm", pgm16(ow, oh, &xmap), format!("ffmpeg remap x map ({ow}x{oh}, 16-bit): the source column of every output pixel")),
            file("_ffmpeg_ymap.pgm", pgm16(ow, oh, &ymap), format!("ffmpeg remap y map ({ow}x{oh}, 16-bit): the source row of every output pixel")),
            ExportFile { suffix: "_ffmpeg.txt".into(), bytes: text.into_bytes(), note: summary.clone(), warning },
        ],
        residual,
        summary,
    })
}

/// A binary 16-bit PGM (big-endian samples, maxval 65535).
fn pgm16(w: u32, h: u32, v: &[u16]) -> Vec<u8> {
    let mut out = format!("P5\n{w} {h}\n65535\n").into_bytes();
    out.reserve(v.len() * 2);
    for s in v {
        out.extend_from_slice(&s.to_be_bytes());
    }
    out
}

/// A shell word: as is when it is plain, in single quotes otherwise.
fn quote(s: &str) -> String {
    if !s.is_empty() && s.chars().all(|c| c.is_ascii_alphanumeric() || "._-/+=:,@%".contains(c)) {
        s.to_string()
    } else {
        format!("'{}'", s.replace('\'', "'\\''"))
    }
}

/// lenscorrection's parameters for the model and how far they are from it.
struct Lens {
    cx: f64,
    cy: f64,
    k1: f64,
    k2: f64,
    max: f64,
    rms: f64,
}

/// The least-squares fit of lenscorrection's polynomial to the model's inverse over the radii of
/// the output (the input's size, scale 1 at the centre), or why it cannot hold it.
fn lenscorrection(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> std::result::Result<Lens, String> {
    if opts.correct.framing != Framing::Same || opts.correct.output_size.is_some_and(|s| s != (width, height)) {
        return Err(format!(
            "it keeps the input's size and the scale 1 at the centre; export with --framing same (not {}) and no --output-size",
            opts.correct.framing.name()
        ));
    }
    if model.circle.is_some() {
        return Err("it has no image circle: pixels outside the model's domain would be resampled".into());
    }
    let (w, h) = (f64::from(width), f64::from(height));
    let norm = w.hypot(h) / 2.0;
    let corners = [(0.0, 0.0), (w - 1.0, 0.0), (0.0, h - 1.0), (w - 1.0, h - 1.0)];
    let reach = corners.iter().map(|&(x, y)| (x - model.cx).hypot(y - model.cy)).fold(0.0, f64::max);
    let r1 = model.r_max(width, height);
    // (r_tgt, r_src): the output radius and the input radius it samples.
    let mut samples = Vec::with_capacity(400);
    for i in 1..=400 {
        let ru = reach * f64::from(i) / 400.0;
        let Some(rd) = model.inverse_radial(ru, ru, 0.0, r1) else {
            return Err(format!("the model does not reach the output's corners ({reach:.1} px from the centre)"));
        };
        samples.push((ru, rd));
    }
    let k = fit::fit_even_polynomial(&samples, norm, 2).ok_or("the fit is singular")?;
    let (k1, k2) = (k[0], k[1]);
    if !(k1.abs() <= LENSCORRECTION_K_MAX && k2.abs() <= LENSCORRECTION_K_MAX) {
        return Err(format!("its k1 {k1:.4}, k2 {k2:.4} are outside ffmpeg's [-1, 1]"));
    }
    let poly = fit::even_polynomial(k.clone(), norm);
    let errs: Vec<f64> = samples.iter().map(|&(ru, rd)| (poly(ru) - rd).abs()).collect();
    let max = errs.iter().copied().fold(0.0, f64::max);
    let rms = (errs.iter().map(|e| e * e).sum::<f64>() / errs.len() as f64).sqrt();
    Ok(Lens { cx: model.cx / w, cy: model.cy / h, k1, k2, max, rms })
}
