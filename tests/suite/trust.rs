//! Estimates you can trust (issue 9): the authors' centre guard, the uncertainty against a
//! Monte-Carlo estimate, the gate (refused and accepted, through the CLI), and the rim of a
//! circular fisheye.

use std::path::Path;
use std::process::Command;

use straighten::frame::{self, ImageArea};
use straighten::optimise::authors_guard;
use straighten::solver::{Minimisation, StopReason};
use straighten::uncertainty::INFLATION;
use straighten::{DistortionModel, EstimateParams, GreyImage, ModelKind};

use crate::accuracy::bench;
use crate::common::gpu;

const BIN: &str = env!("CARGO_BIN_EXE_straighten");

fn minimisation(cx: f64, cy: f64, k1: f64) -> Minimisation {
    Minimisation {
        model: DistortionModel { kind: ModelKind::Division, k1, k2: 0.0, cx, cy, circle: None },
        energy: 1.0,
        iterations: 3,
        accepted: 2,
        stop: StopReason::Converged,
    }
}

#[test]
fn the_authors_guard_keeps_the_fixed_centre_when_the_free_one_runs_off() {
    let (w, h) = (1000, 800);
    let fixed = minimisation(499.5, 399.5, -1e-7);
    // Moved by 0.19 W and 0.19 H: kept.
    let near = minimisation(499.5 + 190.0, 399.5 - 152.0, -1e-7);
    let g = authors_guard(fixed, near, w, h);
    assert_eq!(g.model, near.model);
    assert_eq!((g.iterations, g.accepted), (6, 4));
    // Moved by 0.21 W in x, or 0.21 H in y: the fixed-centre result stands.
    for far in [minimisation(499.5 + 210.0, 399.5, -1e-7), minimisation(499.5, 399.5 + 168.0, -1e-7)] {
        let g = authors_guard(fixed, far, w, h);
        assert_eq!(g.model, fixed.model);
        assert_eq!(g.iterations, 6);
    }
    // A free model that folds the image is not taken either.
    let folding = minimisation(499.5, 399.5, 1e-5);
    assert!(!folding.model.is_invertible(w, h));
    assert_eq!(authors_guard(fixed, folding, w, h).model, fixed.model);
}

/// A scene of the accuracy benchmark, rendered, with its truth.
fn scene(name: &str) -> bench::Rendered {
    let spec = bench::catalogue::all().into_iter().find(|s| s.name == name).unwrap_or_else(|| panic!("no scene {name}"));
    bench::render(&spec)
}

#[test]
fn the_uncertainty_matches_a_monte_carlo_estimate() {
    let Some(c) = gpu() else { return };
    // One scene, its noise re-drawn 30 times.
    let spec = bench::catalogue::all().into_iter().find(|s| s.name == "grid-div-mild-640").unwrap_or_else(|| panic!("no scene"));
    let built = spec.build();
    let mut params = EstimateParams::default();
    params.max_uncertainty_px = Some(f64::INFINITY);
    let (mut centres, mut corner, mut sigma_c, mut sigma_e) = (Vec::new(), Vec::new(), Vec::new(), Vec::new());
    for draw in 0..30u64 {
        let render = bench::scene::RenderParams { seed: built.render.seed ^ (draw * 0x9E37_79B9), ..built.render };
        let img = bench::scene::render(&built.scene, &built.truth, &render);
        let e = c.estimate(&img, &params).unwrap_or_else(|err| panic!("draw {draw}: {err}"));
        let u = e.uncertainty.unwrap_or_else(|| panic!("draw {draw}: no uncertainty"));
        let truth = bench::score::Truth { model: built.truth, width: spec.width, height: spec.height, circle: None };
        let s = bench::score::score(built.scene.lines(), &truth, &e.model);
        centres.push((e.model.cx, e.model.cy));
        corner.push(s.corner_error_input);
        sigma_c.push(u.centre_px);
        sigma_e.push(u.edge_px);
    }
    let n = centres.len() as f64;
    let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
    let (mx, my) = (centres.iter().map(|c| c.0).sum::<f64>() / n, centres.iter().map(|c| c.1).sum::<f64>() / n);
    let spread_c = (centres.iter().map(|c| (c.0 - mx).powi(2) + (c.1 - my).powi(2)).sum::<f64>() / (n - 1.0)).sqrt();
    let statistical_c = mean(&sigma_c) / INFLATION;
    let rms_corner = (corner.iter().map(|v| v * v).sum::<f64>() / n).sqrt();
    eprintln!(
        "centre: Monte-Carlo spread {spread_c:.3} px, statistical sigma {statistical_c:.3} px (reported {:.3}); corner error RMS {rms_corner:.3} px, reported sigma_e {:.3}",
        mean(&sigma_c),
        mean(&sigma_e)
    );
    // The statistical part of the covariance predicts the noise's effect on the centre within a
    // factor of three either way, and the reported figures cover the true errors.
    assert!(spread_c <= 3.0 * statistical_c && spread_c >= statistical_c / 3.0, "spread {spread_c} against sigma {statistical_c}");
    assert!(rms_corner <= 3.0 * mean(&sigma_e), "corner error RMS {rms_corner} against sigma_e {}", mean(&sigma_e));
}

fn run(args: &[&str]) -> (i32, String, String) {
    let out = Command::new(BIN).args(args).env("XDG_RUNTIME_DIR", std::env::temp_dir()).output().unwrap_or_else(|e| panic!("{BIN}: {e}"));
    (out.status.code().unwrap_or(-1), String::from_utf8_lossy(&out.stdout).into_owned(), String::from_utf8_lossy(&out.stderr).into_owned())
}

fn files(dir: &Path) -> Vec<String> {
    let mut v: Vec<String> =
        std::fs::read_dir(dir).map(|d| d.filter_map(|e| e.ok()).map(|e| e.file_name().to_string_lossy().into_owned()).collect()).unwrap_or_default();
    v.sort();
    v
}

#[test]
fn the_gate_refuses_a_grotesque_estimate_and_accepts_a_good_one() {
    if gpu().is_none() {
        return;
    }
    let dir = tempfile::tempdir().unwrap_or_else(|e| panic!("{e}"));
    // A sparse scene with curved decoys, whose estimate is grotesque (docs/accuracy.md).
    let sparse = dir.path().join("sparse.png");
    scene("sparse-div-strong-640").image.save(&sparse).unwrap_or_else(|e| panic!("{e}"));
    let out = dir.path().join("out");
    let (code, stdout, stderr) = run(&["correct", sparse.to_str().unwrap_or_default(), "-o", out.to_str().unwrap_or_default(), "--json"]);
    assert_eq!(code, 1, "refused: exit status 1; stderr {stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    assert_eq!(v["failed"], true);
    let reason = v["reason"].as_str().unwrap_or_default();
    assert!(reason.starts_with("unreliable estimate: ") && reason.contains(" uncertainty ") && reason.contains("limit"), "{reason}");
    assert!(files(&out).iter().all(|f| !f.contains("corrected")), "no corrected image: {:?}", files(&out));
    // With the bound disabled the same image is corrected.
    let (code, _, stderr) = run(&["correct", sparse.to_str().unwrap_or_default(), "-o", out.to_str().unwrap_or_default(), "--max-uncertainty", "inf"]);
    assert_eq!(code, 0, "{stderr}");
    assert!(files(&out).contains(&"sparse_corrected.png".to_string()), "{:?}", files(&out));

    // The example is accepted, with its uncertainty in the JSON; a tight bound refuses it.
    let building = concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png");
    let (code, stdout, stderr) = run(&["estimate", building, "--json"]);
    assert_eq!(code, 0, "{stderr}");
    let v: serde_json::Value = serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("{e}: {stdout}"));
    let (sc, se) = (v["uncertainty"]["centre_px"].as_f64().unwrap_or(f64::NAN), v["uncertainty"]["edge_px"].as_f64().unwrap_or(f64::NAN));
    assert!(sc > 0.0 && sc < 10.0 && se > sc && se.is_finite(), "uncertainty {sc} {se}");
    let (code, stdout, _) = run(&["estimate", building, "--json", "--max-uncertainty", "0.5"]);
    assert_eq!(code, 1);
    assert!(stdout.contains("unreliable estimate: centre uncertainty") && stdout.contains("limit 0.5 px"), "{stdout}");
    // A bound that is not a positive number is a usage error.
    assert_eq!(run(&["estimate", building, "--max-uncertainty", "-1"]).0, 2);
}

/// A circular fisheye's frame: black outside a circle, a checkerboard inside, and a black blob on
/// the rim (the flood fill leaks into it; the circle fit must ignore it).
fn fisheye_frame(w: u32, h: u32, cx: f64, cy: f64, r: f64) -> GreyImage {
    let data = (0..h)
        .flat_map(|y| (0..w).map(move |x| (f64::from(x), f64::from(y))))
        .map(|(x, y)| {
            if (x - cx).hypot(y - cy) > r || (x - (cx + r)).hypot(y - cy) < 30.0 {
                0.0
            } else if ((x / 40.0).floor() as i64 + (y / 40.0).floor() as i64).rem_euclid(2) == 0 {
                40.0
            } else {
                200.0
            }
        })
        .collect();
    GreyImage { width: w, height: h, data }
}

#[test]
fn the_rim_of_a_circular_fisheye_is_found_and_its_edges_dropped() {
    let img = fisheye_frame(640, 600, 330.3, 296.8, 270.0);
    let found = frame::find_image_area(&img);
    let ImageArea::Circle { cx, cy, radius } = found else { panic!("no circle found: {found:?}") };
    assert!((cx - 330.3).abs() < 1.0 && (cy - 296.8).abs() < 1.0 && (radius - 270.0).abs() < 1.5, "circle ({cx}, {cy}) r {radius}");
    // A circle wider than the frame's height (clipped top and bottom) is found too.
    let clipped = fisheye_frame(800, 500, 400.0, 250.0, 330.0);
    assert!(matches!(frame::find_image_area(&clipped), ImageArea::Circle { radius, .. } if (radius - 330.0).abs() < 1.5));
    // Letterboxing: a rectangle.
    let mut boxed = fisheye_frame(400, 300, 200.0, 150.0, 1e9);
    for (i, v) in boxed.data.iter_mut().enumerate() {
        let y = i / 400;
        if !(40..260).contains(&y) {
            *v = 0.0;
        }
    }
    let letterbox = frame::find_image_area(&boxed);
    assert_eq!(letterbox, ImageArea::Rectangle { x0: 0.0, y0: 40.0, x1: 399.0, y1: 259.0, rim: [false, true, false, true] });
    // The bands' inner edges are its rim; the picture's left and right are the image's own
    // edges, whose edge points stay.
    assert!(letterbox.near_rim(200.0, 44.0, 8.0) && letterbox.near_rim(200.0, 255.0, 8.0) && letterbox.near_rim(200.0, 20.0, 8.0));
    assert!(!letterbox.near_rim(3.0, 150.0, 8.0) && !letterbox.near_rim(396.0, 150.0, 8.0));
    // Pillarboxing, the same turned: the bands' sides are the rim.
    let mut pillared = fisheye_frame(400, 300, 200.0, 150.0, 1e9);
    for (i, v) in pillared.data.iter_mut().enumerate() {
        if !(50..350).contains(&(i % 400)) {
            *v = 0.0;
        }
    }
    assert_eq!(frame::find_image_area(&pillared), ImageArea::Rectangle { x0: 50.0, y0: 0.0, x1: 349.0, y1: 299.0, rim: [true, false, true, false] });
    // A uniform region that touches the border but is not a circle or a band (a sky over a
    // roofline) is left alone, and so is a photo without a surround.
    let sky = GreyImage {
        width: 300,
        height: 200,
        data: (0..200 * 300).map(|i| if (i / 300) as f64 > 60.0 + 30.0 * ((i % 300) as f64 / 25.0).sin() { 120.0 } else { 230.0 }).collect(),
    };
    assert_eq!(frame::find_image_area(&sky), ImageArea::Whole);
    let photo = GreyImage::from_image(&image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).unwrap_or_else(|e| panic!("{e}")));
    assert_eq!(frame::find_image_area(&photo), ImageArea::Whole);
    // The edge points on and outside the rim go, those inside stay.
    let pt = |x: u32, y: u32| straighten::edges::EdgePoint { eosm: 1.0, ..straighten::edges::EdgePoint::at(x, y, 1.0, 0.0) };
    let area = ImageArea::Circle { cx: 330.3, cy: 296.8, radius: 270.0 };
    let mut points = vec![pt(330, 297), pt(330, 30), pt(330, 20), pt(5, 5), pt(590, 297), pt(605, 297)];
    assert_eq!(frame::drop_rim_points(&mut points, &area, 8.0), 4);
    assert_eq!(points, vec![pt(330, 297), pt(590, 297)]);
}

/// A one-pixel black frame with a dark band along one side (OpenCV's calibration views,
/// `opencv_left/`), JPEG noise in it: the band's boundary is a straight line, which a circle of a
/// radius far larger than the frame also fits; that is no image circle (it was a circle of radius
/// 8231 px centred above the image, outside which every edge point lay: "no edges found" on
/// `left06.jpg`). It is a thin frame: the picture inside it is the area, so that the frame's
/// straight inner edges, which the lens did not bend, are dropped as a rim (kept, they pulled
/// `left01.jpg`'s model towards none). Without the frame on one side, or with the picture's own
/// pattern reaching the border, there is none.
#[test]
fn a_thin_frame_with_a_dark_band_is_found_and_is_no_image_circle() {
    let framed_with = |sides: [bool; 4], band: f32| {
        let mut img = fisheye_frame(640, 480, 320.0, 240.0, 1e9);
        let mut state = 0x2545_f491_4f6c_dd1du64;
        for (i, v) in img.data.iter_mut().enumerate() {
            state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
            let (x, y) = (i % 640, i / 640);
            let [left, top, right, bottom] = sides;
            if (left && x == 0) || (top && y == 0) || (right && x == 639) || (bottom && y == 479) {
                // One pixel in twenty 10-22 grey levels (JPEG's ringing), over the tolerance.
                *v = if (state >> 33) % 20 == 0 { 10.0 + ((state >> 40) % 13) as f32 } else { 0.0 };
            } else if top && y <= 3 {
                *v = band;
            }
        }
        frame::find_image_area(&img)
    };
    // A band within the surround's tolerance (3 grey levels): the flood fill's rectangle, the
    // noisy frame pixels joining the picture at the sides. A band darker than the picture but
    // outside the tolerance (9, as left01's rows 1-3): the fill covers the frame alone, too
    // little for an area, and the thin frame gives it.
    for (band, expected) in [
        (3.0, ImageArea::Rectangle { x0: 0.0, y0: 4.0, x1: 639.0, y1: 479.0, rim: [true; 4] }),
        (9.0, ImageArea::Rectangle { x0: 1.0, y0: 1.0, x1: 638.0, y1: 478.0, rim: [true; 4] }),
    ] {
        let found = framed_with([true; 4], band);
        assert_eq!(found, expected, "band {band}");
        assert!(!found.near_rim(320.0, 240.0, 8.0) && !found.near_rim(320.0, 20.0, 8.0), "the picture is kept: {found:?}");
        assert!(found.near_rim(1.0, 240.0, 8.0) && found.near_rim(638.0, 240.0, 8.0) && found.near_rim(320.0, 478.0, 8.0), "the frame's edges are its rim: {found:?}");
    }
    // A frame on three sides (a rectified stereo camera's, `bumblebee2_left/`): the side without
    // one is the image's own edge, whose edge points stay; the others are a rim.
    let framed = |sides: [bool; 4]| framed_with(sides, 9.0);
    for open in 0..4 {
        let mut sides = [true; 4];
        sides[open] = false;
        let found = framed(sides);
        let inset = |side: usize| if side == open { 0.0 } else { 1.0 };
        let expected = ImageArea::Rectangle { x0: inset(0), y0: inset(1), x1: 639.0 - inset(2), y1: 479.0 - inset(3), rim: sides };
        assert_eq!(found, expected, "no frame on side {open}");
        // A point 3 px inside each side: dropped at a framed side, kept at the open one.
        for (side, (x, y)) in [(4.0, 240.0), (320.0, 4.0), (635.0, 240.0), (320.0, 475.0)].into_iter().enumerate() {
            assert_eq!(found.near_rim(x, y, 8.0), side != open, "side {side}, open {open}: {found:?}");
        }
    }
    // No frame at all, and the picture's own pattern at the border: none.
    assert_eq!(framed([false; 4]), ImageArea::Whole);
    assert_eq!(frame::find_image_area(&fisheye_frame(640, 480, 320.0, 240.0, 1e9)), ImageArea::Whole);
}

/// A noisy black surround (sensor or JPEG noise: specks brighter than the tolerance) still gives
/// its circle: the specks are not the picture, and their edges are not its rim.
#[test]
fn a_noisy_surround_still_gives_its_circle() {
    let mut img = fisheye_frame(640, 600, 330.3, 296.8, 270.0);
    let mut state = 0x9e37_79b9_7f4a_7c15u64;
    let mut specks = 0;
    for (i, v) in img.data.iter_mut().enumerate() {
        state = state.wrapping_mul(6_364_136_223_846_793_005).wrapping_add(1_442_695_040_888_963_407);
        let (x, y) = ((i % 640) as f64, (i / 640) as f64);
        // One surround pixel in twelve, 10–25 grey levels: above the surround's tolerance.
        if (x - 330.3).hypot(y - 296.8) > 272.0 && (state >> 33) % 12 == 0 {
            *v = 10.0 + ((state >> 40) % 16) as f32;
            specks += 1;
        }
    }
    assert!(specks > 10_000, "{specks} specks");
    let found = frame::find_image_area(&img);
    let ImageArea::Circle { cx, cy, radius } = found else { panic!("no circle found: {found:?}") };
    assert!((cx - 330.3).abs() < 1.0 && (cy - 296.8).abs() < 1.0 && (radius - 270.0).abs() < 1.5, "circle ({cx}, {cy}) r {radius}");
}

/// `checker_board.png` (a circular fisheye, black outside its image circle) is straightened:
/// the model is defined over the image circle (p1 at its rim, one-to-one inside it though it
/// folds the black corners), its centre is the circle's to a few pixels, and the gate accepts
/// it. (OpenCV's `findChessboardCornersSB` on the corrected image: docs/accuracy.md.)
#[test]
fn checker_board_png_is_straightened() {
    let Some(c) = gpu() else { return };
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../shared/data/checker_board.png");
    let Ok(img) = image::open(path) else {
        // Under CI a missing input fails the test; elsewhere (a checkout without ../shared) it
        // is skipped, and says so.
        assert!(std::env::var_os("CI").is_none(), "{path} is not here (CI is set: ../shared must be present)");
        eprintln!("{path} is not here: skipped");
        return;
    };
    let ImageArea::Circle { cx, cy, radius } = frame::find_image_area(&GreyImage::from_image(&img)) else { panic!("its image circle is not found") };
    let e = c.estimate(&img, &EstimateParams::default()).unwrap_or_else(|e| panic!("not straightened: {e}"));
    let (w, h) = (img.width(), img.height());
    let (p1, _) = e.normalized();
    eprintln!("{} lines, {} points, {:?}, p1 {p1:.3}, error {:.3}, {:?}", e.lines.len(), e.point_count(), e.model, e.error, e.uncertainty);
    let circle = e.model.circle.expect("the model is defined over the image circle");
    assert_eq!((circle.x, circle.y, circle.r), (cx, cy, radius));
    assert!((e.model.cx - cx).hypot(e.model.cy - cy) < 10.0, "centre ({}, {}) against the circle's ({cx}, {cy})", e.model.cx, e.model.cy);
    assert!(e.model.is_invertible(w, h) && !e.model.within(None).is_invertible(w, h), "one-to-one over the circle, not over the frame: {:?}", e.model);
    assert!((1.0..3.0).contains(&p1), "p1 {p1} at the rim");
    assert!(e.lines.len() >= 20 && e.error < 3.0, "{} lines, error {}", e.lines.len(), e.error);
    let u = e.uncertainty.expect("an uncertainty");
    assert!(u.centre_px < 10.0 && u.edge_px < 40.0, "{u:?}");
    // The correction is planned over the circle under every framing.
    for framing in [straighten::Framing::Authors, straighten::Framing::Same, straighten::Framing::Fit, straighten::Framing::Fill] {
        let plan = straighten::RemapPlan::new(&e.model, w, h, &{ let mut p = straighten::CorrectParams::default(); p.framing = framing; p })
            .unwrap_or_else(|e| panic!("{framing:?}: {e}"));
        assert!(plan.scale.is_finite() && plan.scale > 0.0, "{framing:?}: scale {}", plan.scale);
    }
}

/// Issue 19: a refused estimate kept nothing but its reason. The error now carries the model the
/// gate refused and its uncertainty: the same model as the accepted estimate with the gate off
/// (the gate judges, it does not change the estimate).
#[test]
fn a_refused_estimate_keeps_its_model_and_uncertainty_in_the_error() {
    let Some(c) = gpu() else { return };
    let img = image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).unwrap();
    let accepted = c.estimate(&img, &straighten::EstimateParams::default()).unwrap();
    let mut tight = straighten::EstimateParams::default();
    tight.max_uncertainty_px = Some(0.5);
    match c.estimate(&img, &tight) {
        Err(straighten::Error::Unreliable { test, figure, model, uncertainty, .. }) => {
            assert_eq!(test, "centre uncertainty");
            assert_eq!(*model, accepted.model);
            assert_eq!(uncertainty, accepted.uncertainty);
            assert_eq!(Some(figure), accepted.uncertainty.map(|u| u.centre_px));
        }
        other => panic!("expected a refusal, got {:?}", other.map(|e| e.model)),
    }
}

/// Issue 17, item 4: where the optimised centre is not significantly away from where Alg. 5
/// starts it, and holding it there changes the correction by less than its own σ, the centre the
/// data supports is kept and the report says so. A rendered circular fisheye whose centre the
/// grid's lines leave loose (free: 1.0 px off, field RMS 1.96 px, docs/accuracy.md stop 32), and
/// a sparse scene whose centre is as loose but whose correction would change beyond its σ.
#[test]
fn the_centre_is_held_where_the_lines_do_not_place_it() {
    use straighten::estimate::{centre_significance, estimate_cpu, CENTRE_SIGNIFICANCE};
    let p = EstimateParams::default();
    let free = {
        let mut q = p;
        q.solver.centre_fallback = false;
        q
    };
    let r = scene("fisheye-circle-div-grid-1024");
    let grey = GreyImage::from_image(&r.image);
    let lines = r.built.scene.lines();
    let held = estimate_cpu(&grey, &p).unwrap_or_else(|e| panic!("{e}"));
    let fallback = held.report.centre_fallback.unwrap_or_else(|| panic!("the centre is held: {:?}", held.model));
    assert!(fallback.significance < CENTRE_SIGNIFICANCE && fallback.limit == CENTRE_SIGNIFICANCE, "{fallback:?}");
    let circle = held.model.circle.unwrap_or_else(|| panic!("a circle is found"));
    assert_eq!((held.model.cx, held.model.cy), (circle.x, circle.y), "held at the circle's centre, where Alg. 5 starts");
    let held_score = bench::score::score(lines, &r.truth, &held.model);
    assert!(held_score.field_rms < 0.3, "{held_score:?}");
    let loose = estimate_cpu(&grey, &free).unwrap_or_else(|e| panic!("{e}"));
    assert!(loose.report.centre_fallback.is_none());
    assert_eq!((loose.model.cx, loose.model.cy), (fallback.cx, fallback.cy), "the report keeps the optimised centre");
    assert!(bench::score::score(lines, &r.truth, &loose.model).field_rms > 3.0 * held_score.field_rms);
    // The uncertainty is still over the four unknowns: the centre's σ is not zero.
    assert!(held.uncertainty.is_some_and(|u| u.centre_px > 0.0));

    // As loose a centre, but holding it would change the correction beyond its σ: kept.
    let r = scene("sparse-div-mild-640");
    let grey = GreyImage::from_image(&r.image);
    let e = estimate_cpu(&grey, &p).unwrap_or_else(|e| panic!("{e}"));
    let u = e.uncertainty.unwrap_or_else(|| panic!("an uncertainty"));
    let (cx, cy) = straighten::model::image_centre(r.image.width(), r.image.height());
    assert!(centre_significance(&e.model, &u, glam::DVec2::new(cx, cy)) < CENTRE_SIGNIFICANCE);
    assert!(e.report.centre_fallback.is_none(), "{:?}", e.report.centre_fallback);
    assert_eq!(e.model, estimate_cpu(&grey, &free).unwrap_or_else(|e| panic!("{e}")).model);
    assert!(bench::score::score(r.built.scene.lines(), &r.truth, &e.model).field_rms < 0.3);
}
