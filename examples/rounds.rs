//! Diagnose one estimate: the edges, the first Hough call and every round of Alg. 5 (the model
//! its minimisation reached, E before and after, the points its Hough call found), then the
//! final model and its uncertainty, with the gate off so that a refused estimate shows too.
//!
//! `cargo run --release --example rounds -- IMAGE [--fixed-centre] [--subpixel] [--no-trim] [--p-max P] [--dump FILE]`
//!
//! `--p-max P` ends the first call's range at P instead of 3 (its v_i printed for every slice:
//! how the line evidence runs beyond the paper's range).
//!
//! `--dump FILE` writes the final lines as JSON (`[{"x": [...], "y": [...]}, ...]`, the points
//! as found in the image), to score them against an independent truth (`tests/realcam`).

use straighten::params::CentreStrategy;
use straighten::{Corrector, EstimateParams};

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let dump = args.iter().position(|a| a == "--dump").and_then(|i| args.get(i + 1)).cloned();
    let Some(path) = args.iter().enumerate().find(|(i, a)| !a.starts_with("--") && (*i == 0 || (args[i - 1] != "--dump" && args[i - 1] != "--p-max"))).map(|(_, a)| a) else {
        return Err("usage: rounds IMAGE [--fixed-centre] [--subpixel] [--no-trim] [--p-max P] [--dump FILE]".into());
    };
    let mut params = EstimateParams::default();
    params.max_uncertainty_px = Some(f64::INFINITY);
    if args.iter().any(|a| a == "--fixed-centre") {
        params.solver.centre = CentreStrategy::Fixed;
    }
    if args.iter().any(|a| a == "--no-trim") {
        params.solver.trim = false;
    }
    if let Some(v) = args.iter().position(|a| a == "--p-max").and_then(|i| args.get(i + 1)).and_then(|v| v.parse().ok()) {
        params.hough.p_max = v;
    }
    if args.iter().any(|a| a == "--subpixel") {
        params.edges.subpixel = true;
    }
    let corrector = Corrector::new()?;
    let img = straighten::image::open(path)?;
    let est = corrector.estimate(&img, &params)?;
    let r = &est.report;
    println!("{path}: {}x{}, canny {} points, {} after cleaning", est.width, est.height, r.canny_points, r.edge_points);
    println!("first Hough: p {:.2}, {} lines, {} points (pincushion searched: {})", r.first_p, r.first_lines, r.first_points, r.pincushion_searched);
    let scores: Vec<String> = r.slice_scores.iter().map(|v| format!("{v:.0}")).collect();
    println!("v_i of the slices: {}", scores.join(" "));
    for (i, d) in r.round_details.iter().enumerate() {
        let m = &d.model;
        let (p1, p2) = m.normalized(est.width, est.height);
        println!(
            "round {:2}: p1 {p1:8.4} p2 {p2:8.4} centre ({:8.2}, {:8.2})  E {:10.2} -> {:10.2}  steps {:2}  points {}",
            i + 1,
            m.cx,
            m.cy,
            d.energy_before,
            d.energy_after,
            d.accepted,
            d.points
        );
    }
    let (p1, p2) = est.normalized();
    let m = &est.model;
    println!("final: k1 {:e} k2 {:e} centre ({:.2}, {:.2}) p1 {p1:.4} p2 {p2:.4}, {} lines, {} points, E/n {:.3}", m.k1, m.k2, m.cx, m.cy, est.lines.len(), est.point_count(), est.error);
    match est.uncertainty {
        Some(u) => println!("uncertainty: centre {:.2} px, edge {:.2} px, the centre's share at the edge {:.2} px", u.centre_px, u.edge_px, u.centre_field_px),
        None => println!("uncertainty: undefined"),
    }
    if let Some(file) = dump {
        let lines: Vec<_> = est
            .lines
            .iter()
            .map(|l| {
                let x: Vec<f64> = l.original.iter().map(|p| p.x).collect();
                let y: Vec<f64> = l.original.iter().map(|p| p.y).collect();
                serde_json::json!({ "x": x, "y": y })
            })
            .collect();
        std::fs::write(&file, serde_json::to_string(&lines)?)?;
        println!("lines written to {file}");
    }
    Ok(())
}
