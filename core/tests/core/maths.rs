//! Model maths against closed forms and brute force: normalisation (eq. 12–15), invertibility
//! (Alg. 6), the inverse table (§2.4), the solver (Alg. 7).

use crate::common::Rng;
use glam::DVec2;
use straighten::lines::LinePoints;
use straighten::model::{max_corner_distance, DistortionModel, ModelKind};
use straighten::params::SolverParams;
use straighten::solver;

const KINDS: [ModelKind; 2] = [ModelKind::Division, ModelKind::Polynomial];

#[test]
fn normalised_parameters_round_trip() {
    let mut rng = Rng::new(1);
    for _ in 0..2000 {
        let kind = KINDS[(rng.next_u64() % 2) as usize];
        let (w, h) = (rng.range(16.0, 6000.0) as u32, rng.range(16.0, 4000.0) as u32);
        let cx = rng.range(-0.2, 1.2) * f64::from(w);
        let cy = rng.range(-0.2, 1.2) * f64::from(h);
        let p1 = rng.range(-0.6, 4.0);
        let p2 = rng.range(-0.3, 1.0);
        let m = DistortionModel::from_normalized(kind, p1, p2, cx, cy, w, h);
        let (q1, q2) = m.normalized(w, h);
        assert!((q1 - p1).abs() < 1e-9 * (1.0 + p1.abs()), "{kind:?} p1 {p1} -> {q1}");
        assert!((q2 - p2).abs() < 1e-9 * (1.0 + p2.abs()), "{kind:?} p2 {p2} -> {q2}");
    }
}

#[test]
fn normalisation_matches_its_definition() {
    // p1 is the relative correction at the furthest corner, p2 at half that distance (eq. 12, 14).
    let (w, h) = (1072, 712);
    let m = DistortionModel { kind: ModelKind::Division, k1: -1.5e-6, k2: -1.2e-12, cx: 523.3, cy: 349.2, circle: None };
    let r1 = max_corner_distance(m.cx, m.cy, w, h);
    assert!((r1 - (1071.0f64 - 523.3).hypot(711.0 - 349.2)).abs() < 1e-9);
    let (p1, p2) = m.normalized(w, h);
    assert!((p1 - (m.radial(r1) / r1 - 1.0)).abs() < 1e-12);
    assert!((p2 - (m.radial(r1 / 2.0) / (r1 / 2.0) - 1.0)).abs() < 1e-12);
    let poly = DistortionModel { kind: ModelKind::Polynomial, k1: 8e-7, k2: 8.8e-12, cx: 527.7, cy: 347.8, circle: None };
    let (p1, p2) = poly.normalized(w, h);
    let r1 = poly.r_max(w, h);
    assert!((p1 - (poly.radial(r1) / r1 - 1.0)).abs() < 1e-12);
    assert!((p2 - (poly.radial(r1 / 2.0) / (r1 / 2.0) - 1.0)).abs() < 1e-12);
    // The one-parameter models of the Hough slices have p1 = p.
    for kind in KINDS {
        for p in [0.0, 0.1, 1.0, 2.7] {
            let m = DistortionModel::one_parameter(kind, p, 500.0, 300.0, max_corner_distance(500.0, 300.0, w, h));
            assert!((m.normalized(w, h).0 - p).abs() < 1e-12, "{kind:?} {p}");
        }
    }
}

/// r̂ increasing on [0, r1] (and, for division, the denominator positive), by dense sampling.
fn brute_force_invertible(m: &DistortionModel, r1: f64) -> Option<bool> {
    let n = 200_000;
    let mut prev = 0.0;
    let mut margin = f64::INFINITY;
    for i in 1..=n {
        let r = r1 * i as f64 / n as f64;
        let u = r * r;
        if m.kind == ModelKind::Division {
            let d = m.poly(u);
            margin = margin.min(d.abs());
            if d <= 0.0 {
                return Some(false);
            }
        }
        let v = m.radial(r);
        let dv = m.radial_derivative(r);
        margin = margin.min(dv.abs());
        if v <= prev || dv <= 0.0 {
            return if margin < 1e-6 { None } else { Some(false) };
        }
        prev = v;
    }
    if margin < 1e-6 {
        None
    } else {
        Some(true)
    }
}

#[test]
fn invertibility_agrees_with_brute_force() {
    let mut rng = Rng::new(2);
    let (w, h) = (800, 600);
    let mut seen = [0usize; 2];
    for _ in 0..3000 {
        let kind = KINDS[(rng.next_u64() % 2) as usize];
        let cx = rng.range(0.0, 800.0);
        let cy = rng.range(0.0, 600.0);
        let r1 = max_corner_distance(cx, cy, w, h);
        let k1 = rng.range(-3.0, 3.0) / (r1 * r1);
        let k2 = rng.range(-3.0, 3.0) / (r1 * r1 * r1 * r1);
        let m = DistortionModel { kind, k1, k2, cx, cy, circle: None };
        let Some(truth) = brute_force_invertible(&m, r1) else { continue };
        assert_eq!(m.is_invertible(w, h), truth, "{m:?}");
        seen[truth as usize] += 1;
    }
    assert!(seen[0] > 300 && seen[1] > 300, "both outcomes exercised: {seen:?}");
}

#[test]
fn inverse_table_matches_direct_newton() {
    let mut rng = Rng::new(3);
    let (w, h) = (1072, 712);
    let mut tested = 0;
    while tested < 40 {
        let kind = KINDS[(rng.next_u64() % 2) as usize];
        let p1 = rng.range(-0.4, 6.0);
        let p2 = rng.range(-0.2, 0.4);
        let m = DistortionModel::from_normalized(kind, p1, p2, rng.range(450.0, 620.0), rng.range(300.0, 420.0), w, h);
        let Ok(lut) = m.inverse_lut(w, h) else { continue };
        tested += 1;
        let r1 = m.r_max(w, h);
        // Exact at the samples.
        let rh_max = m.radial(r1);
        let inverse = |t: f64| if t <= rh_max { m.inverse_radial(t, t, 0.0, r1) } else { m.inverse_radial(t, r1, r1, 2.0 * r1) };
        assert!(lut.ratio.len() >= rh_max.floor() as usize + 2, "the table covers the furthest corner");
        for (i, &ratio) in lut.ratio.iter().enumerate().skip(1) {
            let Some(r) = inverse(i as f64) else {
                assert_eq!(i, lut.ratio.len() - 1, "only the last entry may be extrapolated");
                continue;
            };
            assert!((ratio - r / i as f64).abs() < 1e-9, "{m:?} at {i}");
            assert!((m.radial(ratio * i as f64) - i as f64).abs() < 1e-6);
        }
        // Interpolated in between (linearly, as Alg. 8): the source radius is within 0.05 px.
        for _ in 0..200 {
            let rh = rng.range(0.5, (lut.ratio.len() - 2) as f64);
            let via_lut = lut.ratio_at(rh).unwrap() * rh;
            let direct = inverse(rh).unwrap();
            assert!((via_lut - direct).abs() < 0.05, "{m:?}: r̂ {rh}: {via_lut} vs {direct}");
        }
    }
}

/// Points on straight lines seen through `truth`, as a Hough call would deliver them.
fn distorted_lines(truth: &DistortionModel, w: u32, h: u32) -> Vec<LinePoints> {
    let r1 = truth.r_max(w, h);
    let mut lines = Vec::new();
    for k in 0..12 {
        let horizontal = k % 2 == 0;
        let offset = 60.0 + (k / 2) as f64 * 90.0;
        let mut lp = LinePoints::default();
        for i in 0..200 {
            let t = -200.0 + i as f64 * 6.0;
            let (ux, uy) = if horizontal { (t, offset) } else { (offset + 40.0, t) };
            let (dx, dy) = (ux - truth.cx, uy - truth.cy);
            let rh = dx.hypot(dy);
            let Some(r) = truth.inverse_radial(rh, rh, 0.0, r1) else { continue };
            let p = DVec2::new(truth.cx + dx * r / rh, truth.cy + dy * r / rh);
            if p.x >= 0.0 && p.y >= 0.0 && p.x < f64::from(w) && p.y < f64::from(h) {
                lp.original.push(p);
                lp.corrected.push(p);
            }
        }
        if lp.len() > 10 {
            lines.push(lp);
        }
    }
    lines
}

#[test]
fn newton_recovers_a_model_from_exact_lines() {
    let (w, h) = (640, 480);
    for kind in KINDS {
        let truth = DistortionModel::from_normalized(kind, 0.6, 0.1, 335.0, 228.0, w, h);
        let lines = distorted_lines(&truth, w, h);
        let start = DistortionModel::one_parameter(kind, 0.5, 319.5, 239.5, max_corner_distance(319.5, 239.5, w, h));
        let e0 = solver::energy(&lines, &start);
        let m = solver::minimise(&start, &lines, w, h, solver::Unknowns::DistortionAndCentre, &SolverParams::default());
        assert!(m.energy <= e0, "never worse than the start");
        assert!(m.energy < 1e-4 * e0, "{kind:?}: E {} from {e0}", m.energy);
        assert!((m.model.cx - truth.cx).hypot(m.model.cy - truth.cy) < 2.0, "{kind:?}: centre {:?}", m.model);
        let (p1, p2) = m.model.normalized(w, h);
        assert!((p1 - 0.6).abs() < 0.02 && (p2 - 0.1).abs() < 0.01, "{kind:?}: p {p1} {p2}");
        // With the centre fixed, only p1, p2 move.
        let m = solver::minimise(&start, &lines, w, h, solver::Unknowns::Distortion, &SolverParams::default());
        assert_eq!((m.model.cx, m.model.cy), (start.cx, start.cy));
        assert!(m.energy < e0);
    }
}

/// The image domain of a circular fisheye (not in the paper, whose domain is the frame): r₁ is
/// the distance to the furthest point of the circle when it is nearer than the furthest corner,
/// p1 is the relative correction there, and invertibility is asked over the circle only.
#[test]
fn a_model_over_an_image_circle_normalises_and_inverts_there() {
    use straighten::model::domain_radius;
    use straighten::ImageCircle;
    let (w, h) = (1440u32, 1376u32);
    let circle = ImageCircle { x: 725.0, y: 702.0, r: 533.0 };
    // Closed form: |c − c_circle| + r, or the corner when that is nearer.
    assert!((domain_radius(727.0, 700.0, w, h, Some(circle)) - (8f64.sqrt() + 533.0)).abs() < 1e-12);
    assert_eq!(domain_radius(727.0, 700.0, w, h, None), straighten::model::max_corner_distance(727.0, 700.0, w, h));
    let huge = ImageCircle { r: 5000.0, ..circle };
    assert_eq!(domain_radius(727.0, 700.0, w, h, Some(huge)), straighten::model::max_corner_distance(727.0, 700.0, w, h));
    for (p1, p2) in [(2.0, 0.16), (0.5, 0.1), (1.2, 0.3)] {
        let m = DistortionModel::from_normalized_within(ModelKind::Division, p1, p2, 727.0, 700.0, w, h, Some(circle));
        let (q1, q2) = m.normalized(w, h);
        assert!((q1 - p1).abs() < 1e-9 && (q2 - p2).abs() < 1e-9, "({p1}, {p2}) -> ({q1}, {q2})");
        // p1 is L(r₁) − 1 at the circle's furthest point (eq. 14 with r₁ there).
        let r1 = m.r_max(w, h);
        assert!((1.0 / m.poly(r1 * r1) - 1.0 - p1).abs() < 1e-9);
    }
    // p1 = 2 at the rim: the pole lies between the circle and the corners.
    let m = DistortionModel::from_normalized_within(ModelKind::Division, 2.0, 0.16, 727.0, 700.0, w, h, Some(circle));
    assert!(m.is_invertible(w, h), "over the circle");
    assert!(!m.within(None).is_invertible(w, h), "not over the frame");
    assert_eq!(brute_force_invertible(&m, m.r_max(w, h)), Some(true));
    assert_eq!(brute_force_invertible(&m, m.within(None).r_max(w, h)), Some(false));
}

/// The model file keeps the circle (JSON of an estimate and a bare model), and a bad circle is
/// refused.
#[test]
fn model_files_keep_the_image_circle() {
    use straighten::summary::{parse_model, ModelSummary};
    let circle = straighten::ImageCircle { x: 725.0, y: 702.0, r: 533.0 };
    let m = DistortionModel::from_normalized_within(ModelKind::Division, 2.0, 0.16, 727.0, 700.0, 1440, 1376, Some(circle));
    let json = serde_json::json!({"width": 1440, "height": 1376, "model": ModelSummary::new(&m, 1440, 1376)}).to_string();
    let summary = serde_json::to_string(&ModelSummary::new(&m, 1440, 1376)).unwrap();
    assert!(summary.ends_with(r#","circle":{"x":725.0,"y":702.0,"r":533.0}}"#), "{summary}");
    assert_eq!(parse_model(&json).unwrap().model, m);
    assert_eq!(parse_model(&serde_json::to_string(&m).unwrap()).unwrap().model, m);
    // Without one, the JSON is as before (no "circle" key).
    assert!(!serde_json::to_string(&m.within(None)).unwrap().contains("circle"));
    for bad in [r#""circle":{"x":1,"y":2,"r":0}"#, r#""circle":{"x":1,"y":2,"r":-5}"#, r#""circle":{"x":1,"y":2}"#, r#""circle":"round""#] {
        let text = format!(r#"{{"type":"division","k1":-1e-6,"k2":0,"cx":10,"cy":20,{bad}}}"#);
        assert!(parse_model(&text).is_err(), "{text} was accepted");
    }
}

/// The covariance of (k1, k2, cx, cy) that the uncertainty carries (issue 17: so that a user, or
/// the real-camera scorer, can propagate it to any corrected position) is the one its figures
/// come from: symmetric, positive on its diagonal, the centre's part within `centre_px`, and
/// propagated by brute force to the farthest corner, after the best scale and shift over the
/// 9×9 grid and at the input's scale, it gives `edge_px` again. With the centre fixed its rows
/// are zero.
#[test]
fn the_uncertainty_carries_the_covariance_its_figures_come_from() {
    use straighten::frame::ImageArea;
    use straighten::uncertainty::uncertainty;
    let (w, h) = (640u32, 480u32);
    let truth = DistortionModel::from_normalized(ModelKind::Division, 0.6, 0.1, 335.0, 228.0, w, h);
    let mut rng = Rng::new(17);
    let mut lines = distorted_lines(&truth, w, h);
    for l in &mut lines {
        for p in &mut l.original {
            *p += DVec2::new(rng.range(-0.3, 0.3), rng.range(-0.3, 0.3));
        }
        l.corrected = l.original.clone();
    }
    let m = solver::minimise(&truth, &lines, w, h, solver::Unknowns::DistortionAndCentre, &SolverParams::default()).model;
    let u = uncertainty(&m, &lines, w, h, &ImageArea::Whole, solver::Unknowns::DistortionAndCentre).expect("an uncertainty");
    let c = u.covariance;
    for i in 0..4 {
        assert!(c[i][i] > 0.0, "variance {i}: {}", c[i][i]);
        for j in 0..4 {
            assert!((c[i][j] - c[j][i]).abs() <= 1e-9 * (c[i][i] * c[j][j]).sqrt(), "asymmetric at {i},{j}");
        }
    }
    assert!((c[2][2] + c[3][3]).sqrt() <= u.centre_px * (1.0 + 1e-9), "centre {} against {}", (c[2][2] + c[3][3]).sqrt(), u.centre_px);
    // Brute force: each of k1, k2, cx, cy moved by a small share of its own sigma.
    let (wf, hf) = (f64::from(w - 1), f64::from(h - 1));
    let centre = DVec2::new(m.cx, m.cy);
    let corner = [DVec2::ZERO, DVec2::new(wf, 0.0), DVec2::new(0.0, hf), DVec2::new(wf, hf)]
        .into_iter()
        .max_by(|a, b| a.distance_squared(centre).total_cmp(&b.distance_squared(centre)))
        .unwrap_or_default();
    let grid: Vec<DVec2> = (0..9).flat_map(|j| (0..9).map(move |i| DVec2::new(wf * f64::from(i) / 8.0, hf * f64::from(j) / 8.0))).collect();
    let field = |m: &DistortionModel, p: DVec2| DVec2::from(m.undistort(p.x, p.y));
    let base: Vec<DVec2> = grid.iter().map(|&p| field(&m, p)).collect();
    let n = base.len() as f64;
    let mean_b = base.iter().copied().sum::<DVec2>() / n;
    let moved = |k: usize, s: f64| {
        let mut v = m;
        match k {
            0 => v.k1 += s,
            1 => v.k2 += s,
            2 => v.cx += s,
            _ => v.cy += s,
        }
        v
    };
    let aligned: Vec<DVec2> = (0..4)
        .map(|k| {
            let step = 1e-3 * c[k][k].sqrt();
            let (mp, mm) = (moved(k, step), moved(k, -step));
            let d = |p: DVec2| (field(&mp, p) - field(&mm, p)) / (2.0 * step);
            let ds: Vec<DVec2> = grid.iter().map(|&p| d(p)).collect();
            let mean_d = ds.iter().copied().sum::<DVec2>() / n;
            let (num, den) = base.iter().zip(&ds).fold((0.0, 0.0), |(a, b), (&q, &x)| (a + (q - mean_b).dot(x - mean_d), b + (q - mean_b).length_squared()));
            let s = num / den;
            d(corner) - (field(&m, corner) * s + (mean_d - mean_b * s))
        })
        .collect();
    let var: f64 = (0..4).flat_map(|a| (0..4).map(move |b| (a, b))).map(|(a, b)| c[a][b] * aligned[a].dot(aligned[b])).sum();
    let to_input = grid.iter().map(|p| p.distance(centre)).sum::<f64>() / base.iter().map(|q| q.distance(centre)).sum::<f64>();
    let edge = to_input * var.sqrt();
    assert!((edge - u.edge_px).abs() <= 0.02 * u.edge_px, "propagated {edge} against edge_px {}", u.edge_px);
    // The centre fixed: its rows and columns are zero.
    let fixed = uncertainty(&m, &lines, w, h, &ImageArea::Whole, solver::Unknowns::Distortion).expect("an uncertainty");
    assert!(fixed.covariance[0][0] > 0.0 && (0..4).all(|k| fixed.covariance[2][k] == 0.0 && fixed.covariance[k][3] == 0.0), "{:?}", fixed.covariance);
}
