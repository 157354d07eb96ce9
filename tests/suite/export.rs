//! Model exchange: every export is checked by mapping points both ways with the target tool's
//! own formula (re-implemented here from its documentation) and comparing the residual with the
//! one the export reports.

use glam::DVec2;
use straighten::export::{export, ExportFormat, ExportOptions};
use straighten::model::{DistortionModel, ModelKind};
use straighten::{CorrectParams, RemapPlan};

const W: u32 = 640;
const H: u32 = 480;

fn text(e: &straighten::export::Exported) -> String {
    String::from_utf8(e.files[0].bytes.clone()).unwrap()
}

/// The numbers after `key` in `s` (e.g. `a=`), or of the data line.
fn numbers(line: &str) -> Vec<f64> {
    line.split(|c: char| c == ',' || c == '[' || c == ']' || c.is_whitespace() || c == '"' || c == '=').filter_map(|t| t.parse::<f64>().ok()).collect()
}

/// Undistort with our model, distort with `back` (a radial map about `centre`), over a grid.
fn measured(model: &DistortionModel, centre: DVec2, back: impl Fn(f64) -> f64) -> f64 {
    let mut max = 0.0f64;
    for j in 0..=40 {
        for i in 0..=60 {
            let pd = DVec2::new(f64::from(W - 1) * f64::from(i) / 60.0, f64::from(H - 1) * f64::from(j) / 40.0);
            let (x, y) = model.undistort(pd.x, pd.y);
            let v = DVec2::new(x, y) - centre;
            let r = v.length();
            let p = if r == 0.0 { centre } else { centre + v * (back(r) / r) };
            max = max.max((p - pd).length());
        }
    }
    max
}

/// Undistort a grid with `inv` (distorted radius to undistorted radius about `centre`) against
/// ours: the inverse residual, in pixels of the undistorted frame.
fn measured_inverse(model: &DistortionModel, centre: DVec2, inv: impl Fn(f64) -> f64) -> f64 {
    let mut max = 0.0f64;
    for j in 0..=40 {
        for i in 0..=60 {
            let pd = DVec2::new(f64::from(W - 1) * f64::from(i) / 60.0, f64::from(H - 1) * f64::from(j) / 40.0);
            let (x, y) = model.undistort(pd.x, pd.y);
            let v = pd - centre;
            let r = v.length();
            let p = if r == 0.0 { centre } else { centre + v * (inv(r) / r) };
            max = max.max((p - DVec2::new(x, y)).length());
        }
    }
    max
}

fn models() -> Vec<DistortionModel> {
    vec![
        DistortionModel::from_normalized(ModelKind::Division, 0.3, 0.05, 331.0, 232.0, W, H),
        DistortionModel::from_normalized(ModelKind::Polynomial, 0.25, 0.05, 310.0, 245.0, W, H),
    ]
}

#[test]
fn colmap_is_exact_for_one_parameter_division_models() {
    let m = DistortionModel { kind: ModelKind::Division, k1: -6e-7, k2: 0.0, cx: 327.25, cy: 236.5, circle: None };
    let e = export(&m, W, H, ExportFormat::Colmap, &ExportOptions { focal_px: Some(700.0), ..Default::default() }).unwrap();
    let t = text(&e);
    let line = t.lines().find(|l| l.starts_with("1 SIMPLE_DIVISION")).expect("a SIMPLE_DIVISION line");
    let v = numbers(line);
    let (f, px, py, k) = (v[3], v[4], v[5], v[6]);
    assert_eq!((v[1], v[2]), (f64::from(W), f64::from(H)));
    // COLMAP: top-left pixel centre at (0.5, 0.5); undistortion x_u = x_d / (1 + k r_d²) in
    // normalised coordinates. Check it against ours at random pixels, both ways.
    let mut rng = crate::common::Rng::new(3);
    for _ in 0..200 {
        let pd = DVec2::new(rng.range(0.0, 639.0), rng.range(0.0, 479.0));
        let xn = (pd + 0.5 - DVec2::new(px, py)) / f;
        let xu = xn / (1.0 + k * xn.length_squared());
        let colmap = xu * f + DVec2::new(px, py) - 0.5;
        let (ux, uy) = m.undistort(pd.x, pd.y);
        assert!((colmap - DVec2::new(ux, uy)).length() < 1e-6, "{pd}");
    }
    assert!(e.residual.exact && e.residual.max_px < 1e-6, "{:?}", e.residual);
}

#[test]
fn pinhole_fits_report_their_true_residual() {
    for m in models() {
        let c = DVec2::new(m.cx, m.cy);
        // COLMAP: the best of SIMPLE_DIVISION (k fitted) and FULL_OPENCV (the rational fit).
        let e = export(&m, W, H, ExportFormat::Colmap, &ExportOptions::default()).unwrap();
        let line = text(&e).lines().find(|l| l.starts_with("1 ")).unwrap().to_string();
        let v = numbers(&line);
        let px = if line.starts_with("1 FULL_OPENCV") { v[5] } else { v[4] };
        assert!((px - 0.5 - m.cx).abs() < 1e-6, "{line}");
        let got = if line.starts_with("1 SIMPLE_DIVISION") {
            let (f, k) = (v[3], v[6]);
            measured(&m, c, |r| {
                let rn = r / f;
                f * (1.0 - (1.0 - 4.0 * k * rn * rn).sqrt()) / (2.0 * k * rn)
            })
        } else {
            assert!(line.starts_with("1 FULL_OPENCV"), "{line}");
            let (f, d) = (v[3], &v[7..]);
            assert_eq!((d.len(), d[2], d[3]), (8, 0.0, 0.0), "{line}");
            measured(&m, c, |r| {
                let p = (r / f).powi(2);
                r * (1.0 + d[0] * p + d[1] * p * p + d[4] * p * p * p) / (1.0 + d[5] * p + d[6] * p * p + d[7] * p * p * p)
            })
        };
        assert!(got <= e.residual.max_px + 1e-3 * (1.0 + got), "{m:?}: {got} vs {:?}", e.residual);
        assert!(got < 0.05, "a mild model fits closely: {got}");

        // OpenCV rational: data = k1 k2 p1 p2 k3 k4 k5 k6.
        let e = export(&m, W, H, ExportFormat::Opencv, &ExportOptions::default()).unwrap();
        let t = text(&e);
        let cam = numbers(t.lines().find(|l| l.trim_start().starts_with("data:")).unwrap());
        let d = numbers(t.lines().filter(|l| l.trim_start().starts_with("data:")).nth(1).unwrap());
        let (fx, cx, cy) = (cam[0], cam[2], cam[5]);
        assert_eq!(d.len(), 8);
        assert_eq!((d[2], d[3]), (0.0, 0.0));
        let got = measured(&m, DVec2::new(cx, cy), |r| {
            let p = (r / fx).powi(2);
            r * (1.0 + d[0] * p + d[1] * p * p + d[4] * p * p * p) / (1.0 + d[5] * p + d[6] * p * p + d[7] * p * p * p)
        });
        assert!(got <= e.residual.max_px + 1e-3 * (1.0 + got), "{got} vs {:?}", e.residual);
        assert!(got < 0.05, "the rational model fits closely: {got}");
        // The inverse as cv2.undistortPoints computes it with the stated iteration count.
        let n: u32 = t.lines().find_map(|l| l.strip_prefix("undistort_points_iterations: ")).unwrap().parse().unwrap();
        assert!(t.contains(&format!("criteria=(cv2.TERM_CRITERIA_COUNT, {n}, 0)")), "{t}");
        let inv = measured_inverse(&m, DVec2::new(cx, cy), |rd| {
            let x0 = rd / fx;
            let mut x = x0;
            for _ in 0..n {
                let p = x * x;
                x = x0 * (1.0 + d[5] * p + d[6] * p * p + d[7] * p * p * p) / (1.0 + d[0] * p + d[1] * p * p + d[4] * p * p * p);
            }
            x * fx
        });
        assert!((inv - e.residual.inverse_max_px).abs() < 1e-3 * (1.0 + inv), "{inv} vs {:?}", e.residual);
        assert!(inv < 0.05, "{inv}");

        // OpenCV fisheye for f = 500 px: θ_d = θ (1 + k1 θ² + … + k4 θ⁸), θ = atan(r_u / f).
        let e = export(&m, W, H, ExportFormat::OpencvFisheye, &ExportOptions { focal_px: Some(500.0), ..Default::default() }).unwrap();
        let t = text(&e);
        let d = numbers(t.lines().filter(|l| l.trim_start().starts_with("data:")).nth(1).unwrap());
        let got = measured(&m, c, |r| {
            let th = (r / 500.0).atan();
            let t2 = th * th;
            500.0 * th * (1.0 + d[0] * t2 + d[1] * t2 * t2 + d[2] * t2.powi(3) + d[3] * t2.powi(4))
        });
        assert!(got <= e.residual.max_px + 1e-3 * (1.0 + got), "{got} vs {:?}", e.residual);
    }
}

#[test]
fn panotools_fits_report_their_true_residual() {
    let ic = DVec2::new(f64::from(W - 1) / 2.0, f64::from(H - 1) / 2.0);
    // PanoTools keeps the radius n fixed: its corrected frame is ours scaled by the s the file
    // states. r = 1 at n: half the shorter side (PanoTools), Lensfun's diagonal-based one.
    let pt = |a: f64, b: f64, c: f64, n: f64, s: f64| {
        move |r: f64| {
            let r = s * r;
            let p = r / n;
            r * (a * p.powi(3) + b * p * p + c * p + 1.0 - a - b - c)
        }
    };
    let scale = |t: &str| t.split("scaled by ").nth(1).and_then(|r| r.split(|c: char| c != '.' && !c.is_ascii_digit()).next()).unwrap().parse::<f64>().unwrap();
    for m in models() {
        // Hugin: a, b, c about the centre shifted by (d, e), on the project's image line.
        let e = export(&m, W, H, ExportFormat::Hugin, &ExportOptions::default()).unwrap();
        assert_eq!(e.files[0].suffix, ".pto");
        let t = text(&e);
        let i_line = t.lines().find(|l| l.starts_with("i ")).expect("an image line");
        let key = |k: char| i_line.split_whitespace().find_map(|tok| tok.strip_prefix(k).and_then(|v| v.parse::<f64>().ok())).unwrap();
        let (a, b, c, d, ee) = (key('a'), key('b'), key('c'), key('d'), key('e'));
        assert_eq!((key('w'), key('h')), (f64::from(W), f64::from(H)));
        assert!(t.lines().any(|l| l.starts_with("p f0 w640 h480 ")), "a rectilinear output of the input's size: {t}");
        let got = measured(&m, ic + DVec2::new(d, ee), pt(a, b, c, f64::from(H) / 2.0, scale(&t)));
        assert!((got - e.residual.max_px).abs() < 1e-2 * (1.0 + got), "{got} vs {:?}", e.residual);
        assert!(got < 1.0, "{got}");
        // Lensfun ptlens: the same polynomial about the image centre, its own normalisation.
        let e = export(&m, W, H, ExportFormat::Lensfun, &ExportOptions { focal_mm: Some(8.0), ..Default::default() }).unwrap();
        let t = text(&e);
        assert!(t.contains("<lensdatabase version=\"1\">") && t.contains("focal=\"8\"") && t.contains("<aspect-ratio>4:3</aspect-ratio>"), "{t}");
        let line = t.lines().find(|l| l.contains("model=\"ptlens\"")).unwrap();
        let v = numbers(line);
        let (a, b, c) = (v[1], v[2], v[3]);
        let n = 0.5 * f64::from(W - 1).hypot(f64::from(H - 1)) / (4.0f64 / 3.0).hypot(1.0);
        let got = measured(&m, ic, pt(a, b, c, n, scale(&t)));
        assert!((got - e.residual.max_px).abs() < 1e-2 * (1.0 + got), "{got} vs {:?}", e.residual);
    }
}

#[test]
fn stmaps_hold_the_exact_source_coordinates() {
    let m = models()[0];
    let params = CorrectParams::default();
    let e = export(&m, W, H, ExportFormat::Stmap, &ExportOptions { correct: params, ..Default::default() }).unwrap();
    assert_eq!(e.files.len(), 2);
    let und = image::load_from_memory(&e.files[0].bytes).unwrap().to_rgb32f();
    let red = image::load_from_memory(&e.files[1].bytes).unwrap().to_rgb32f();
    let plan = RemapPlan::new(&m, W, H, &params).unwrap();
    let to_px = |st: &image::Rgb<f32>| DVec2::new(f64::from(st[0]) * f64::from(W) - 0.5, (1.0 - f64::from(st[1])) * f64::from(H) - 0.5);
    let mut rng = crate::common::Rng::new(5);
    for _ in 0..300 {
        let (x, y) = ((rng.next_u64() % u64::from(W)) as u32, (rng.next_u64() % u64::from(H)) as u32);
        // Undistort map: the source pixel of output (x, y).
        if let Some(src) = plan.source(DVec2::new(f64::from(x), f64::from(y))) {
            assert!((to_px(und.get_pixel(x, y)) - src).length() < 2e-3, "({x}, {y})");
        }
        // Redistort then undistort comes back (within a pixel's interpolation).
        let q = to_px(red.get_pixel(x, y));
        if let Some(back) = plan.source(q) {
            assert!((back - DVec2::new(f64::from(x), f64::from(y))).length() < 0.05, "({x}, {y}) -> {q} -> {back}");
        }
    }
}

#[test]
fn opencv_camera_is_the_exported_yaml_as_numbers() {
    for m in models() {
        for focal in [None, Some(700.0)] {
            let cam = straighten::export::opencv_camera(&m, W, H, focal).unwrap();
            let e = export(&m, W, H, ExportFormat::Opencv, &ExportOptions { focal_px: focal, ..Default::default() }).unwrap();
            let t = text(&e);
            let data: Vec<Vec<f64>> = t.lines().filter(|l| l.trim_start().starts_with("data:")).map(numbers).collect();
            let k: Vec<f64> = cam.camera_matrix.iter().flatten().copied().collect();
            // The YAML prints K with 10 decimals and the coefficients with 13 significant digits.
            for (a, b) in k.iter().zip(&data[0]) {
                assert!((a - b).abs() <= 1e-9, "{k:?} vs {:?}", data[0]);
            }
            assert_eq!(data[1].len(), 8);
            for (a, b) in cam.distortion.iter().zip(&data[1]) {
                assert!((a - b).abs() <= 1e-11 * a.abs().max(1e-300), "{:?} vs {:?}", cam.distortion, data[1]);
            }
            assert_eq!(cam.residual, e.residual);
            assert_eq!(k[0], focal.unwrap_or(1.2 * f64::from(W)));
            assert_eq!((k[2], k[5]), (m.cx, m.cy));
        }
    }
    let m = models()[0];
    for bad in [0.0, -1.0, f64::NAN] {
        assert!(matches!(straighten::export::opencv_camera(&m, W, H, Some(bad)), Err(straighten::Error::InvalidParameter { name: "focal", .. })));
    }
    let wild = DistortionModel { kind: ModelKind::Polynomial, k1: -1e-3, k2: 0.0, cx: 320.0, cy: 240.0, circle: None };
    assert!(matches!(straighten::export::opencv_camera(&wild, W, H, None), Err(straighten::Error::NotInvertible { .. })));
}

/// The example's model (README, `examples/building.png`): strong barrel, corners stretched
/// ninefold.
fn example() -> (DistortionModel, u32, u32) {
    (DistortionModel { kind: ModelKind::Division, k1: -1.5004e-6, k2: -1.3122e-12, cx: 523.578, cy: 349.483, circle: None }, 1072, 712)
}

#[test]
fn colmap_uses_its_best_model_for_a_two_parameter_model() {
    // It was a RADIAL fit, 1391 px off on the example; FULL_OPENCV holds it to a few pixels.
    let (m, w, h) = example();
    let e = export(&m, w, h, ExportFormat::Colmap, &ExportOptions::default()).unwrap();
    let t = text(&e);
    assert!(t.lines().any(|l| l.starts_with("1 FULL_OPENCV ") || l.starts_with("1 SIMPLE_DIVISION ")), "{t}");
    assert!(e.residual.max_px < 5.0, "{:?}", e.residual);
    assert!(t.contains("inverse (cam_from_img"), "{t}");
}

#[test]
fn opencv_states_both_directions_and_the_criteria_to_pass() {
    let (m, w, h) = example();
    let e = export(&m, w, h, ExportFormat::Opencv, &ExportOptions::default()).unwrap();
    let t = text(&e);
    let n: u32 = t.lines().find_map(|l| l.strip_prefix("undistort_points_iterations: ")).unwrap().parse().unwrap();
    // The default 5 iterations are far off on this model: the export asks for more.
    assert!(n > 5, "{t}");
    assert!(t.contains("with the default criteria (5 iterations)") && t.contains(&format!("criteria=(cv2.TERM_CRITERIA_COUNT, {n}, 0)")), "{t}");
    assert!(e.residual.inverse_max_px.is_finite() && e.files[0].note.contains("inverse max"), "{:?}", e.files[0].note);
    // Either within tolerance or said loudly.
    assert_eq!(e.files[0].warning.is_some(), !e.residual.within_tolerance());
}

#[test]
fn fisheye_refuses_what_opencv_cannot_invert() {
    // A 2000x1500 photo with --focal 700: the corner is at θ_d = 1250 / 700 > π/2, which
    // cv2.fisheye clamps.
    let m = DistortionModel::from_normalized(ModelKind::Division, 0.3, 0.05, 1000.0, 750.0, 2000, 1500);
    let err = export(&m, 2000, 1500, ExportFormat::OpencvFisheye, &ExportOptions { focal_px: Some(700.0), ..Default::default() }).unwrap_err().to_string();
    assert!(err.contains("cannot hold") && err.contains("π/2"), "{err}");
    // The example at the default focal: whatever is written inverts everywhere, or is refused.
    let (m, w, h) = example();
    match export(&m, w, h, ExportFormat::OpencvFisheye, &ExportOptions::default()) {
        Ok(e) => assert!(e.residual.inverse_max_px.is_finite(), "{:?}", e.residual),
        Err(e) => assert!(e.to_string().contains("cannot hold"), "{e}"),
    }
}

#[test]
fn each_exported_file_is_printed_with_its_own_note() {
    // `export --to stmap --to colmap` printed every label one file down: STMaps are two files.
    let d = tempfile::Builder::new().prefix("straighten-export-").tempdir().unwrap();
    let (m, w, h) = example();
    let json = serde_json::json!({"width": w, "height": h, "model": {"type": "division", "k1": m.k1, "k2": m.k2, "cx": m.cx, "cy": m.cy}});
    std::fs::write(d.path().join("m.json"), json.to_string()).unwrap();
    let o = std::process::Command::new(env!("CARGO_BIN_EXE_straighten"))
        .current_dir(d.path())
        .args(["export", "--to", "stmap", "--to", "colmap", "--to", "lensfun", "m.json"])
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let out = String::from_utf8_lossy(&o.stdout);
    let lines: Vec<&str> = out.lines().collect();
    assert_eq!(lines.len(), 4, "{out}");
    for (line, (file, label)) in lines.iter().zip([
        ("m_stmap_undistort.exr", "STMap undistort"),
        ("m_stmap_redistort.exr", "STMap redistort"),
        ("m_cameras.txt", "COLMAP"),
        ("m_lensfun.xml", "Lensfun"),
    ]) {
        let (name, note) = line.split_once(": ").unwrap();
        assert!(name.ends_with(file) && note.starts_with(label), "{line:?} should pair {file} with {label}");
    }
}

#[test]
fn stmaps_are_the_same_bytes_every_time() {
    // The EXR's tiles are compressed on several threads; the file must not depend on which
    // finished first (a batch rerun, a cache, a checksum compare the bytes). 640x480 is 80 tiles.
    let m = models()[0];
    let opts = ExportOptions::default();
    let first = export(&m, W, H, ExportFormat::Stmap, &opts).unwrap();
    for _ in 0..6 {
        let again = export(&m, W, H, ExportFormat::Stmap, &opts).unwrap();
        for (a, b) in first.files.iter().zip(&again.files) {
            assert!(a.bytes == b.bytes, "{}: the bytes differ between two writes of the same map", a.suffix);
        }
    }
}

/// A binary 16-bit PGM: (width, height, samples).
fn pgm16(bytes: &[u8]) -> (u32, u32, Vec<u16>) {
    let text = String::from_utf8_lossy(&bytes[..bytes.len().min(32)]).into_owned();
    let mut fields = text.split_ascii_whitespace();
    assert_eq!(fields.next(), Some("P5"));
    let w: u32 = fields.next().unwrap().parse().unwrap();
    let h: u32 = fields.next().unwrap().parse().unwrap();
    assert_eq!(fields.next(), Some("65535"));
    let header = format!("P5\n{w} {h}\n65535\n").len();
    let data = &bytes[header..];
    assert_eq!(data.len(), 2 * (w * h) as usize);
    (w, h, data.chunks(2).map(|c| u16::from_be_bytes([c[0], c[1]])).collect())
}

#[test]
fn ffmpeg_maps_hold_the_nearest_source_and_lenscorrection_its_fit() {
    let mut same = CorrectParams::default();
    same.framing = straighten::params::Framing::Same;
    for model in models() {
        for correct in [CorrectParams::default(), same.clone()] {
            let opts = ExportOptions { correct: correct.clone(), stem: Some("clip".into()), ..Default::default() };
            let e = export(&model, W, H, ExportFormat::Ffmpeg, &opts).unwrap();
            let suffixes: Vec<&str> = e.files.iter().map(|f| f.suffix.as_str()).collect();
            assert_eq!(suffixes, ["_ffmpeg_xmap.pgm", "_ffmpeg_ymap.pgm", "_ffmpeg.txt"]);
            let (w, h, xs) = pgm16(&e.files[0].bytes);
            let (_, _, ys) = pgm16(&e.files[1].bytes);
            assert_eq!((w, h), (W, H));
            let plan = RemapPlan::new(&model, W, H, &correct).unwrap();
            let mut mapped = 0;
            for y in 0..H {
                for x in 0..W {
                    let i = (y * W + x) as usize;
                    let (mx, my) = (xs[i], ys[i]);
                    assert_eq!(mx == u16::MAX, my == u16::MAX);
                    match plan.source(DVec2::new(f64::from(x), f64::from(y))) {
                        Some(s) if mx != u16::MAX => {
                            // The nearest pixel of the correction's f32 source (`--interpolation
                            // nearest`'s pick), within its f32 error of the exact source's.
                            assert!((f64::from(mx) - s.x).abs() <= 0.5 + 2e-3 && (f64::from(my) - s.y).abs() <= 0.5 + 2e-3, "({x}, {y}): {mx}, {my} for {s}");
                            mapped += 1;
                        }
                        // Unmapped: no source, or one outside the input (as the correction's).
                        Some(s) => assert!(s.x < 2e-3 || s.y < 2e-3 || s.x > f64::from(W - 1) - 2e-3 || s.y > f64::from(H - 1) - 2e-3, "({x}, {y}) unmapped, source {s}"),
                        None => assert_eq!(mx, u16::MAX),
                    }
                }
            }
            assert!(mapped > (W * H / 2) as usize);
            let txt = String::from_utf8(e.files[2].bytes.clone()).unwrap();
            assert!(txt.contains("-i clip_ffmpeg_xmap.pgm -i clip_ffmpeg_ymap.pgm"), "{txt}");
            if correct.framing == straighten::params::Framing::Same {
                // lenscorrection: r_src = r_tgt (1 + k1 ρ² + k2 ρ⁴), ρ = r_tgt / half-diagonal,
                // centre (cx·W, cy·H), from ffmpeg's documentation; against our model's inverse.
                let line = txt.lines().find(|l| l.contains("lenscorrection=")).expect("a lenscorrection line");
                let field = |k: &str| -> f64 { line.split(&format!("{k}=")).nth(1).unwrap().split(|c| c == ':' || c == '\'').next().unwrap().parse().unwrap() };
                let (cx, cy, k1, k2) = (field("cx") * f64::from(W), field("cy") * f64::from(H), field("k1"), field("k2"));
                assert!((cx - model.cx).abs() < 1e-6 && (cy - model.cy).abs() < 1e-6);
                let stated: f64 = txt.split("fitted, max ").nth(1).unwrap().split(' ').next().unwrap().parse().unwrap();
                let norm = f64::from(W).hypot(f64::from(H)) / 2.0;
                let mut worst = 0.0f64;
                for y in (0..H).step_by(7) {
                    for x in (0..W).step_by(7) {
                        let t = DVec2::new(f64::from(x), f64::from(y)) - DVec2::new(cx, cy);
                        let rho2 = t.length_squared() / (norm * norm);
                        let theirs = DVec2::new(cx, cy) + t * (1.0 + k1 * rho2 + k2 * rho2 * rho2);
                        let ours = plan.source(DVec2::new(f64::from(x), f64::from(y))).unwrap();
                        worst = worst.max((theirs - ours).length());
                    }
                }
                assert!(worst <= stated + 2e-3 && stated < 0.5, "measured {worst}, stated {stated}");
            } else {
                assert!(txt.contains("lenscorrection cannot hold this model") && txt.contains("--framing same"), "{txt}");
            }
        }
    }
}
