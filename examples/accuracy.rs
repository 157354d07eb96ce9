//! The accuracy benchmark with ground truth (issue 9; `docs/accuracy.md`): renders every scene
//! of `tests/accuracy/catalogue.rs` through its true distortion, estimates it with the library,
//! and scores the estimate (straightness of the true lines, centre error, field error).
//!
//! ```sh
//! cargo run --release --example accuracy -- [--only NAMES] [--model true|division|polynomial|both]
//!     [--max-pixels N] [--csv FILE] [--json FILE] [--save DIR] [--list]
//! ```
//!
//! * `--only`: comma-separated scene names, categories or parts of names (default: all);
//! * `--model`: the family to estimate with: the scene's true one (default), one for all, or both;
//! * `--max-pixels`: skip the scenes with more pixels (e.g. 2000000 for a quick run);
//! * `--csv`, `--json`: every figure of every estimate, to compare runs;
//! * `--save DIR`: also write each rendered image and its true model (`NAME.png`, `NAME.json`);
//! * `--list`: list the scenes and stop.

#[path = "../tests/accuracy/mod.rs"]
mod accuracy;

use std::error::Error;
use std::path::PathBuf;
use std::time::Instant;

use straighten::{Corrector, EstimateParams, ModelKind};

use accuracy::{catalogue, report};

struct Args {
    only: Option<String>,
    model: String,
    max_pixels: Option<u64>,
    csv: Option<PathBuf>,
    json: Option<PathBuf>,
    save: Option<PathBuf>,
    list: bool,
    max_uncertainty: Option<f64>,
    subpixel: Option<bool>,
}

fn parse() -> Result<Args, String> {
    let mut a = Args { only: None, model: "true".into(), max_pixels: None, csv: None, json: None, save: None, list: false, max_uncertainty: None, subpixel: None };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        let mut value = || it.next().ok_or_else(|| format!("{flag} needs a value"));
        match flag.as_str() {
            "--only" => a.only = Some(value()?),
            "--model" => a.model = value()?,
            "--max-pixels" => a.max_pixels = Some(value()?.parse().map_err(|e| format!("--max-pixels: {e}"))?),
            "--csv" => a.csv = Some(value()?.into()),
            "--json" => a.json = Some(value()?.into()),
            "--save" => a.save = Some(value()?.into()),
            "--list" => a.list = true,
            "--max-uncertainty" => a.max_uncertainty = Some(value()?.parse().map_err(|e| format!("--max-uncertainty: {e}"))?),
            "--subpixel" => a.subpixel = Some(true),
            "--no-subpixel" => a.subpixel = Some(false),
            "-h" | "--help" => {
                return Err(
                    "usage: accuracy [--only NAMES] [--model true|division|polynomial|both] [--max-pixels N] [--csv FILE] [--json FILE] [--save DIR] [--list] [--max-uncertainty PX] [--subpixel | --no-subpixel]"
                        .into(),
                )
            }
            other => return Err(format!("unknown argument {other} (see --help)")),
        }
    }
    if !["true", "division", "polynomial", "both"].contains(&a.model.as_str()) {
        return Err(format!("--model {}: expected true, division, polynomial or both", a.model));
    }
    Ok(a)
}

fn main() -> Result<(), Box<dyn Error>> {
    let args = parse()?;
    let mut specs = catalogue::all();
    if let Some(only) = &args.only {
        specs = catalogue::select(specs, only);
    }
    if let Some(max) = args.max_pixels {
        specs.retain(|s| u64::from(s.width) * u64::from(s.height) <= max);
    }
    if specs.is_empty() {
        return Err("no scene selected (see --list)".into());
    }
    if args.list {
        for s in &specs {
            println!(
                "{:<28} {:<12} {}x{} {} p1 {} offset {:?}{}",
                s.name,
                s.category.name(),
                s.width,
                s.height,
                s.kind,
                s.p1,
                s.offset,
                if s.circle.is_some() { " fisheye" } else { "" }
            );
        }
        return Ok(());
    }
    if let Some(dir) = &args.save {
        std::fs::create_dir_all(dir).map_err(|e| format!("{}: {e}", dir.display()))?;
    }
    let corrector = Corrector::new()?;
    let adapter = corrector.describe();
    println!("adapter: {adapter}; {} scenes", specs.len());
    let mut params = EstimateParams::default();
    params.max_uncertainty_px = args.max_uncertainty.or(EstimateParams::default().max_uncertainty_px);
    if let Some(on) = args.subpixel {
        params.edges.subpixel = on;
    }
    let start = Instant::now();
    let mut records = Vec::new();
    let mut render_s = 0.0;
    for spec in &specs {
        let rendered = accuracy::render(spec);
        render_s += rendered.render_s;
        if let Some(dir) = &args.save {
            let png = dir.join(format!("{}.png", spec.name));
            rendered.image.save(&png).map_err(|e| format!("{}: {e}", png.display()))?;
            let model = dir.join(format!("{}.json", spec.name));
            std::fs::write(&model, serde_json::to_string_pretty(&rendered.truth.model)?).map_err(|e| format!("{}: {e}", model.display()))?;
        }
        let kinds: Vec<ModelKind> = match args.model.as_str() {
            "division" => vec![ModelKind::Division],
            "polynomial" => vec![ModelKind::Polynomial],
            "both" => vec![ModelKind::Division, ModelKind::Polynomial],
            _ => vec![spec.kind],
        };
        for kind in kinds {
            let r = accuracy::run(&|img, p| corrector.estimate(img, p), &rendered, kind, &params);
            println!("{}", report::line(&r));
            records.push(r);
        }
    }
    let seconds = start.elapsed().as_secs_f64();
    let summaries = report::summaries(&records);
    println!("\n{}", report::table(&summaries));
    // With one family per scene the name says it all; otherwise name the family estimated.
    let label = |r: &accuracy::Record| if args.model == "true" { r.name.to_string() } else { format!("{} ({})", r.name, r.estimated_kind) };
    let grotesque: Vec<String> = records.iter().filter(|r| r.grotesque).map(label).collect();
    let refused: Vec<String> = records.iter().filter(|r| r.refused.is_some()).map(label).collect();
    println!("grotesque ({}): {}", grotesque.len(), grotesque.join(", "));
    println!("refused ({}): {}", refused.len(), refused.join(", "));
    let estimate_s: f64 = records.iter().map(|r| r.estimate_s).sum();
    println!("{} estimates in {seconds:.1} s (rendering {render_s:.1} s, estimating {estimate_s:.1} s)", records.len());
    if let Some(path) = &args.csv {
        std::fs::write(path, report::csv(&records)).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    if let Some(path) = &args.json {
        let run = report::Run { adapter, seconds, summaries, records: &records };
        std::fs::write(path, serde_json::to_string_pretty(&run)?).map_err(|e| format!("{}: {e}", path.display()))?;
    }
    Ok(())
}
