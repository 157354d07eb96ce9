//! Reporting: one line per estimate, a table per category, CSV and JSON with every figure.

use std::fmt::Write as _;

use serde::Serialize;

use super::catalogue::Category;
use super::Record;

/// One line for one estimate.
pub fn line(r: &Record) -> String {
    let head = format!("{:<28} {:>9}x{:<5} {:<10} p1 {:>6.3}", r.name, r.width, r.height, r.estimated_kind, r.truth.p1);
    match (&r.refused, &r.estimate, &r.score) {
        (Some(reason), _, _) => format!("{head}  REFUSED ({:.2} s): {reason}", r.estimate_s),
        (None, Some(e), Some(s)) => format!(
            "{head} -> {:>7.3}  centre {:>7} px  field rms {:>7} max {:>7}  corner {:>7}  straight {:>6} (before {:>6})  {:>3} lines  {:.2} s{}",
            e.model.p1,
            num(s.centre_error),
            num(s.field_rms),
            num(s.field_max),
            num(s.corner_error),
            num(s.straightness),
            num(r.straightness_before),
            e.lines,
            r.estimate_s,
            if r.grotesque { "  GROTESQUE" } else { "" }
        ),
        _ => head,
    }
}

/// A figure with three significant digits or so, `inf` or `-`.
pub fn num(v: f64) -> String {
    if v.is_nan() {
        "-".into()
    } else if v.is_infinite() {
        "inf".into()
    } else if v.abs() >= 100.0 {
        format!("{v:.0}")
    } else if v.abs() >= 10.0 {
        format!("{v:.1}")
    } else if v.abs() >= 1.0 {
        format!("{v:.2}")
    } else {
        format!("{v:.3}")
    }
}

/// Median and maximum of the finite-or-infinite figures (NaN when there are none).
pub fn median_max(mut v: Vec<f64>) -> (f64, f64) {
    v.retain(|x| !x.is_nan());
    if v.is_empty() {
        return (f64::NAN, f64::NAN);
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    let median = if n % 2 == 1 { v[n / 2] } else { 0.5 * (v[n / 2 - 1] + v[n / 2]) };
    (median, v[n - 1])
}

/// The figures of a group of estimates.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct Summary {
    pub group: String,
    pub count: usize,
    pub refused: usize,
    pub grotesque: usize,
    /// Median and maximum over the estimates that were not refused.
    pub straightness: (f64, f64),
    pub centre_error: (f64, f64),
    pub field_rms: (f64, f64),
    pub field_max: (f64, f64),
    pub corner_error: (f64, f64),
}

/// Summarise some records.
pub fn summarise(group: &str, records: &[&Record]) -> Summary {
    let scores: Vec<_> = records.iter().filter_map(|r| r.score).collect();
    let pick = |f: fn(&super::Score) -> f64| median_max(scores.iter().map(f).collect());
    Summary {
        group: group.to_string(),
        count: records.len(),
        refused: records.iter().filter(|r| r.refused.is_some()).count(),
        grotesque: records.iter().filter(|r| r.grotesque).count(),
        straightness: pick(|s| s.straightness),
        centre_error: pick(|s| s.centre_error),
        field_rms: pick(|s| s.field_rms),
        field_max: pick(|s| s.field_max),
        corner_error: pick(|s| s.corner_error),
    }
}

/// One summary per category present, then one for all.
pub fn summaries(records: &[Record]) -> Vec<Summary> {
    let mut out = Vec::new();
    for c in Category::ALL {
        let group: Vec<&Record> = records.iter().filter(|r| r.category == c.name()).collect();
        if !group.is_empty() {
            out.push(summarise(c.name(), &group));
        }
    }
    out.push(summarise("all", &records.iter().collect::<Vec<_>>()));
    out
}

/// The per-category table, as Markdown.
pub fn table(summaries: &[Summary]) -> String {
    let mut s = String::new();
    s.push_str("| category | n | refused | grotesque | straightness px (median / max) | centre error px | field RMS px | field max px | corner error px |\n");
    s.push_str("|---|---|---|---|---|---|---|---|---|\n");
    let mm = |p: (f64, f64)| format!("{} / {}", num(p.0), num(p.1));
    for g in summaries {
        let _ = writeln!(
            s,
            "| {} | {} | {} | {} | {} | {} | {} | {} | {} |",
            g.group,
            g.count,
            g.refused,
            g.grotesque,
            mm(g.straightness),
            mm(g.centre_error),
            mm(g.field_rms),
            mm(g.field_max),
            mm(g.corner_error)
        );
    }
    s
}

fn csv_field(v: &str) -> String {
    if v.contains([',', '"', '\n']) {
        format!("\"{}\"", v.replace('"', "\"\""))
    } else {
        v.to_string()
    }
}

fn opt(v: Option<f64>) -> String {
    v.map_or_else(String::new, |v| format!("{v}"))
}

/// Every record as CSV, one row per estimate, with a header.
pub fn csv(records: &[Record]) -> String {
    let mut s = String::from(
        "name,category,width,height,true_kind,true_p1,true_p2,true_cx,true_cy,centre_offset_px,centre_offset_pct,circle_radius,\
         estimated_kind,refused,est_p1,est_p2,est_cx,est_cy,lines,points,error,rounds,straightness,straightness_before,lines_scored,\
         centre_error,field_rms,field_max,field_points,field_scale,corner_x,corner_y,corner_error,corner_error_raw,edge_error,grotesque,render_s,estimate_s,corner_error_input,sigma_centre,sigma_edge,sigma_field,correction\n",
    );
    for r in records {
        let e = r.estimate.as_ref();
        let c = r.score.as_ref();
        let fields = [
            r.name.to_string(),
            r.category.to_string(),
            r.width.to_string(),
            r.height.to_string(),
            r.truth.kind.to_string(),
            r.truth.p1.to_string(),
            r.truth.p2.to_string(),
            r.truth.cx.to_string(),
            r.truth.cy.to_string(),
            r.centre_offset_px.to_string(),
            r.centre_offset_pct.to_string(),
            opt(r.circle_radius),
            r.estimated_kind.to_string(),
            r.refused.clone().unwrap_or_default(),
            opt(e.map(|e| e.model.p1)),
            opt(e.map(|e| e.model.p2)),
            opt(e.map(|e| e.model.cx)),
            opt(e.map(|e| e.model.cy)),
            e.map_or_else(String::new, |e| e.lines.to_string()),
            e.map_or_else(String::new, |e| e.points.to_string()),
            opt(e.map(|e| e.error)),
            e.map_or_else(String::new, |e| e.rounds.to_string()),
            opt(c.map(|c| c.straightness)),
            r.straightness_before.to_string(),
            c.map_or_else(String::new, |c| c.lines_scored.to_string()),
            opt(c.map(|c| c.centre_error)),
            opt(c.map(|c| c.field_rms)),
            opt(c.map(|c| c.field_max)),
            c.map_or_else(String::new, |c| c.field_points.to_string()),
            opt(c.map(|c| c.field_scale)),
            opt(c.map(|c| c.corner[0])),
            opt(c.map(|c| c.corner[1])),
            opt(c.map(|c| c.corner_error)),
            opt(c.map(|c| c.corner_error_raw)),
            opt(c.map(|c| c.edge_error)),
            r.grotesque.to_string(),
            format!("{:.3}", r.render_s),
            format!("{:.3}", r.estimate_s),
            opt(c.map(|c| c.corner_error_input)),
            opt(e.and_then(|e| e.uncertainty).map(|u| u.0)),
            opt(e.and_then(|e| e.uncertainty).map(|u| u.1)),
            opt(e.and_then(|e| e.uncertainty).map(|u| u.2)),
            opt(e.and_then(|e| e.uncertainty).map(|u| u.3)),
        ];
        let row: Vec<String> = fields.iter().map(|f| csv_field(f)).collect();
        s.push_str(&row.join(","));
        s.push('\n');
    }
    s
}

/// The whole run as JSON: where it ran, the summaries and every record (infinite figures are
/// written as null).
#[derive(Serialize)]
pub struct Run<'a> {
    pub adapter: String,
    pub seconds: f64,
    pub summaries: Vec<Summary>,
    pub records: &'a [Record],
}
