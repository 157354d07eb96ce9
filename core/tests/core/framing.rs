//! The framing rule for every framing and output aspect ratio: `--output-size` with another
//! aspect ratio scales the input-size view to cover the output and crops it, so `authors` and
//! `same` never show empty bands that the same-size output does not have; `fill` has no empty
//! pixel and `fit` shows every input pixel at any size.

use glam::DVec2;
use straighten::model::{DistortionModel, ModelKind};
use straighten::{CorrectParams, Framing, RemapPlan};

/// The share of output pixels with no source inside the input.
fn empty_share(model: &DistortionModel, w: u32, h: u32, framing: Framing, out: (u32, u32)) -> f64 {
    let plan = RemapPlan::new(model, w, h, &{ let mut p = CorrectParams::default(); p.framing = framing; p.output_size = Some(out); p }).unwrap();
    let (iw, ih) = (f64::from(w - 1), f64::from(h - 1));
    let mut empty = 0usize;
    for y in 0..out.1 {
        for x in 0..out.0 {
            // The rule puts a frame edge exactly on the input's edge: allow the inverse table's
            // interpolation error there (8e-6 px on the example).
            let e = 1e-4;
            let inside = plan.source(DVec2::new(f64::from(x), f64::from(y))).is_some_and(|s| s.x >= -e && s.y >= -e && s.x <= iw + e && s.y <= ih + e);
            empty += usize::from(!inside);
        }
    }
    empty as f64 / f64::from(out.0 * out.1)
}

/// Is every input pixel (its boundary) inside the output?
fn shows_every_input_pixel(model: &DistortionModel, w: u32, h: u32, out: (u32, u32)) -> bool {
    let plan = RemapPlan::new(model, w, h, &{ let mut p = CorrectParams::default(); p.framing = Framing::Fit; p.output_size = Some(out); p }).unwrap();
    let (iw, ih) = (f64::from(w - 1), f64::from(h - 1));
    let (ow, oh) = (f64::from(out.0 - 1), f64::from(out.1 - 1));
    (0..=200).all(|i| {
        let f = f64::from(i) / 200.0;
        [DVec2::new(f * iw, 0.0), DVec2::new(f * iw, ih), DVec2::new(0.0, f * ih), DVec2::new(iw, f * ih)].iter().all(|p| {
            let (x, y) = model.undistort(p.x, p.y);
            let o = plan.out_centre + (DVec2::new(x, y) - plan.centre) / plan.scale;
            o.x >= -1e-6 && o.y >= -1e-6 && o.x <= ow + 1e-6 && o.y <= oh + 1e-6
        })
    })
}

fn models() -> Vec<(DistortionModel, u32, u32)> {
    vec![
        // The example's model (README).
        (DistortionModel { kind: ModelKind::Division, k1: -1.5004e-6, k2: -1.3122e-12, cx: 523.578, cy: 349.483, circle: None }, 1072, 712),
        (DistortionModel::from_normalized(ModelKind::Division, 0.4, 0.06, 330.0, 230.0, 640, 480), 640, 480),
        (DistortionModel::from_normalized(ModelKind::Polynomial, 0.3, 0.05, 310.0, 250.0, 640, 480), 640, 480),
    ]
}

/// The rectangle of the undistorted frame an output shows: (min, max) corners.
fn view(model: &DistortionModel, w: u32, h: u32, framing: Framing, out: (u32, u32)) -> (DVec2, DVec2) {
    let plan = RemapPlan::new(model, w, h, &{ let mut p = CorrectParams::default(); p.framing = framing; p.output_size = Some(out); p }).unwrap();
    let t = |u: DVec2| plan.centre + (u - plan.out_centre) * plan.scale;
    (t(DVec2::ZERO), t(DVec2::new(f64::from(out.0 - 1), f64::from(out.1 - 1))))
}

#[test]
fn another_aspect_ratio_adds_no_empty_bands() {
    for (m, w, h) in models() {
        for framing in [Framing::Authors, Framing::Same] {
            // What an output shows depends only on the part of the undistorted frame it covers:
            // another size must show a part of what the input's size shows (a crop), never more.
            let (lo, hi) = view(&m, w, h, framing, (w, h));
            // 800x600 on the example left 3.1 % empty under `authors`.
            for out in [(800, 600), (600, 800), (w * 2, h / 2), (w / 2, h), (w, h), (w * 3, h * 3)] {
                let (a, b) = view(&m, w, h, framing, out);
                let tol = 1e-9 * f64::from(w + h);
                assert!(
                    a.x >= lo.x - tol && a.y >= lo.y - tol && b.x <= hi.x + tol && b.y <= hi.y + tol,
                    "{m:?} {framing:?} {out:?}: shows {a}..{b}, beyond {lo}..{hi}"
                );
                // And it covers the input's view on one side at least (a crop, not a zoom in).
                assert!((a.x - lo.x).abs() < 1e-6 * f64::from(w) || (a.y - lo.y).abs() < 1e-6 * f64::from(h), "{m:?} {framing:?} {out:?}");
                if empty_share(&m, w, h, framing, (w, h)) == 0.0 {
                    assert_eq!(empty_share(&m, w, h, framing, out), 0.0, "{m:?} {framing:?} {out:?}");
                }
            }
        }
        for out in [(800, 600), (600, 800), (w * 2, h / 2)] {
            assert_eq!(empty_share(&m, w, h, Framing::Fill, out), 0.0, "{m:?} fill {out:?}");
            assert!(shows_every_input_pixel(&m, w, h, out), "{m:?} fit {out:?}");
        }
    }
}

#[test]
fn the_example_under_authors_framing_has_no_empty_pixel_at_any_aspect() {
    let (m, w, h) = models()[0];
    for out in [(1072, 712), (800, 600), (600, 800), (1920, 1080), (300, 300)] {
        assert_eq!(empty_share(&m, w, h, Framing::Authors, out), 0.0, "{out:?}");
    }
}

/// A circular fisheye's model, defined over its image circle (it folds the black corners):
/// `fill` has no output pixel whose source lies outside the circle, `fit` shows the whole
/// circle, and `authors` and `same` are planned (the points they keep on the frame are taken on
/// the circle, not in the surround).
#[test]
fn a_model_over_an_image_circle_is_framed_by_the_circle() {
    let (w, h) = (640u32, 600u32);
    let circle = straighten::ImageCircle { x: 322.0, y: 297.0, r: 260.0 };
    let m = DistortionModel::from_normalized_within(ModelKind::Division, 2.0, 0.2, 325.0, 300.0, w, h, Some(circle));
    assert!(m.is_invertible(w, h) && !m.within(None).is_invertible(w, h), "the model folds the frame but not the circle: {m:?}");
    let centre = DVec2::new(circle.x, circle.y);
    for framing in [Framing::Authors, Framing::Same, Framing::Fit, Framing::Fill] {
        let plan = RemapPlan::new(&m, w, h, &{ let mut p = CorrectParams::default(); p.framing = framing; p }).unwrap_or_else(|e| panic!("{framing:?}: {e}"));
        assert!(plan.scale.is_finite() && plan.scale > 0.0, "{framing:?}: scale {}", plan.scale);
        let sources: Vec<Option<DVec2>> =
            (0..h).step_by(3).flat_map(|y| (0..w).step_by(3).map(move |x| DVec2::new(f64::from(x), f64::from(y)))).map(|u| plan.source(u)).collect();
        let in_circle = |s: &Option<DVec2>| s.is_some_and(|s| (s - centre).length() <= circle.r + 1e-3);
        match framing {
            Framing::Fill => assert!(sources.iter().all(in_circle), "fill: an output pixel without a source in the circle"),
            Framing::Fit => {
                // Every point of the rim is on the output.
                let (ow, oh) = (f64::from(w - 1), f64::from(h - 1));
                for k in 0..360 {
                    let a = f64::from(k).to_radians();
                    let p = centre + circle.r * DVec2::new(a.cos(), a.sin());
                    let (x, y) = m.undistort(p.x, p.y);
                    let o = plan.out_centre + (DVec2::new(x, y) - plan.centre) / plan.scale;
                    assert!(o.x >= -1e-6 && o.y >= -1e-6 && o.x <= ow + 1e-6 && o.y <= oh + 1e-6, "fit: rim point {k}° at {o}");
                }
            }
            _ => assert!(sources.iter().any(in_circle), "{framing:?} shows nothing of the picture"),
        }
    }
}

/// The chroma plan of a 4:2:0 video frame is the luma plan in chroma pixels: the source of
/// chroma sample `u` is the luma source of `2u + ½`, halved after taking off ½, to the inverse
/// table's interpolation (read at every other entry); odd sides are refused.
#[test]
fn the_chroma_plan_is_the_luma_plan_at_half_resolution() {
    for (model, w, h) in models() {
        for framing in [Framing::Authors, Framing::Same, Framing::Fit, Framing::Fill] {
            let luma = RemapPlan::new(&model, w, h, &{ let mut p = CorrectParams::default(); p.framing = framing; p }).unwrap();
            let chroma = luma.chroma_420().unwrap();
            assert_eq!((chroma.in_size, chroma.out_size), ((w / 2, h / 2), (w / 2, h / 2)));
            let mut worst = 0.0f64;
            for y in (0..h / 2).step_by(7) {
                for x in (0..w / 2).step_by(5) {
                    let u = DVec2::new(f64::from(x), f64::from(y));
                    match (chroma.source(u), luma.source(u * 2.0 + DVec2::splat(0.5))) {
                        (Some(c), Some(l)) => worst = worst.max((c - (l - DVec2::splat(0.5)) / 2.0).length()),
                        (None, None) => {}
                        // At the table's end one may reach a little further than the other.
                        _ => assert!(u.distance(chroma.out_centre) * chroma.scale * 2.0 > luma.lut.ratio.len() as f64 - 4.0),
                    }
                }
            }
            assert!(worst < 0.01, "{framing:?}: chroma source {worst} px from the luma plan's");
        }
    }
    let odd = RemapPlan::new(&models()[0].0, 1071, 712, &CorrectParams::default()).unwrap();
    assert!(odd.chroma_420().is_err());
}

/// `--interpolation nearest` copies the input pixel at ⌊s + ½⌋ of every output pixel's source,
/// unmapped pixels 0, and the `--export ffmpeg` maps name that same pixel for every mapped output
/// pixel (and none where nearest leaves a pixel empty), so that ffmpeg's `remap` with them gives
/// `apply --interpolation nearest`'s pixels; and its picks are within √2/2 px (plus the f32 map's
/// error) of the exact source.
#[test]
fn nearest_copies_the_pixels_the_ffmpeg_maps_name() {
    use straighten::correct::{remap_native, SourceMap};
    use straighten::export::{export, ExportFormat, ExportOptions};
    use straighten::Interpolation;
    for (model, w, h) in models() {
        // Every pixel holds its own index, in two 16-bit channels: what is copied says from where.
        let data: Vec<u16> = (0..h).flat_map(|y| (0..w).flat_map(move |x| [x as u16, y as u16])).collect();
        for framing in [Framing::Authors, Framing::Same, Framing::Fit] {
            let mut correct = CorrectParams::default();
            correct.framing = framing;
            correct.interpolation = Interpolation::Nearest;
            let plan = RemapPlan::new(&model, w, h, &correct).unwrap();
            let map = SourceMap::new(&plan).unwrap();
            let out = remap_native(&plan, &map, &data, 2).unwrap();
            let mut opts = ExportOptions::default();
            opts.correct = correct;
            let e = export(&model, w, h, ExportFormat::Ffmpeg, &opts).unwrap();
            let pgm = |suffix: &str| -> Vec<u16> {
                let f = e.files.iter().find(|f| f.suffix == suffix).unwrap();
                let header = format!("P5\n{} {}\n65535\n", plan.out_size.0, plan.out_size.1);
                assert!(f.bytes.starts_with(header.as_bytes()), "{suffix}: header");
                f.bytes[header.len()..].chunks(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect()
            };
            let (xmap, ymap) = (pgm("_ffmpeg_xmap.pgm"), pgm("_ffmpeg_ymap.pgm"));
            assert_eq!(xmap.len(), map.source.len());
            let (mut mapped, mut worst) = (0usize, 0.0f64);
            for (i, sp) in map.source.iter().enumerate() {
                let got = [out[2 * i], out[2 * i + 1]];
                if sp[0].is_nan() {
                    assert_eq!(got, [0, 0], "{framing:?}: an unmapped pixel is 0");
                    assert_eq!((xmap[i], ymap[i]), (u16::MAX, u16::MAX), "{framing:?}: unmapped in the maps too");
                    continue;
                }
                mapped += 1;
                assert_eq!(got, [xmap[i], ymap[i]], "{framing:?}: output pixel {i}");
                let u = DVec2::new((i % map.width) as f64, (i / map.width) as f64);
                let exact = plan.source(u).unwrap();
                worst = worst.max(exact.distance(DVec2::new(f64::from(got[0]), f64::from(got[1]))));
            }
            assert!(mapped * 20 > map.source.len(), "{framing:?}: {mapped} of {} mapped", map.source.len());
            assert!(worst <= 0.5f64.sqrt() + 1e-3, "{framing:?}: a pick {worst} px from its source");
        }
    }
}
