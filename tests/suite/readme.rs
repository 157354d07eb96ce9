//! Every code block of the README is checked: Rust blocks are verbatim excerpts of `examples/`
//! files (which `cargo test` compiles), the JSON block parses with the keys the CLI writes,
//! every `straighten` command line names a real subcommand with real options, and the figures it
//! quotes from the tool on the example are what the tool prints.

use std::process::Command;

const README: &str = include_str!("../../README.md");
const BIN: &str = env!("CARGO_BIN_EXE_straighten");

/// (info string, body) of every fenced block.
fn blocks() -> Vec<(String, String)> {
    let mut out = Vec::new();
    let mut open: Option<(String, String)> = None;
    for line in README.lines() {
        match (&mut open, line.strip_prefix("```")) {
            (None, Some(info)) => open = Some((info.trim().to_string(), String::new())),
            (Some(_), Some(_)) => out.push(open.take().unwrap_or_default()),
            (Some((_, body)), None) => {
                body.push_str(line);
                body.push('\n');
            }
            (None, None) => {}
        }
    }
    assert!(open.is_none(), "an unclosed code block in the README");
    out
}

fn examples() -> Vec<(String, String)> {
    let dir = concat!(env!("CARGO_MANIFEST_DIR"), "/examples");
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| {
            let p = e.unwrap().path();
            (p.extension()? == "rs").then(|| (p.display().to_string(), std::fs::read_to_string(&p).unwrap()))
        })
        .collect()
}

/// The lines of `body` with the indentation common to all of them removed.
fn dedent(body: &str) -> Vec<String> {
    let indent = body.lines().filter(|l| !l.trim().is_empty()).map(|l| l.len() - l.trim_start().len()).min().unwrap_or(0);
    body.lines().map(|l| l.get(indent..).unwrap_or("").trim_end().to_string()).collect()
}

#[test]
fn every_block_says_its_language() {
    for (info, body) in blocks() {
        assert!(!info.is_empty(), "a README code block without a language (```text, ```sh, ```rust, ```json):\n{body}");
        assert!(["rust", "sh", "json", "text", "python"].contains(&info.as_str()), "unknown block language {info:?}");
    }
}

#[test]
fn rust_blocks_are_compiled_examples() {
    let examples = examples();
    let rust: Vec<String> = blocks().into_iter().filter(|(i, _)| i == "rust").map(|(_, b)| b).collect();
    assert!(!rust.is_empty(), "the README has a library example");
    for body in rust {
        let want = dedent(&body);
        let found = examples.iter().any(|(_, text)| {
            let lines = dedent(text);
            lines.windows(want.len()).any(|w| w.iter().zip(&want).all(|(a, b)| a.trim_start() == b.trim_start()))
        });
        assert!(found, "this README block is not an excerpt of an examples/*.rs file (so nothing compiles it):\n{body}");
    }
}

#[test]
fn the_json_block_parses_with_the_model_keys() {
    for (_, body) in blocks().into_iter().filter(|(i, _)| i == "json") {
        let v: serde_json::Value = serde_json::from_str(&body).unwrap_or_else(|e| panic!("README JSON block: {e}\n{body}"));
        let m = &v["model"];
        for k in ["type", "k1", "k2", "cx", "cy", "p1", "p2"] {
            assert!(!m[k].is_null(), "model key {k}");
        }
        for k in ["input", "width", "height", "lines", "points", "error", "hough_p", "rounds"] {
            assert!(!v[k].is_null(), "key {k}");
        }
        // The model it shows is one `apply` and `export` accept.
        let parsed = straighten::summary::parse_model(&body).unwrap();
        assert_eq!(parsed.size, Some((1072, 712)));
    }
}

#[test]
fn every_command_line_names_real_options() {
    let help = |sub: &str| {
        let o = Command::new(BIN).args([sub, "--help"]).output().unwrap();
        assert!(o.status.success(), "straighten {sub} --help: {}", String::from_utf8_lossy(&o.stderr));
        String::from_utf8_lossy(&o.stdout).into_owned()
    };
    let mut checked = 0;
    for (_, body) in blocks().into_iter().filter(|(i, _)| i == "sh" || i == "text") {
        for line in body.lines() {
            let words: Vec<&str> = line.split_whitespace().collect();
            let Some(at) = words.iter().position(|w| *w == "straighten") else { continue };
            let Some(sub) = words.get(at + 1).filter(|w| ["correct", "estimate", "apply", "export"].contains(w)) else { continue };
            let text = help(sub);
            for word in &words[at + 2..] {
                let flag = word.trim_matches(['[', ']']).split('=').next().unwrap_or("");
                if !flag.starts_with("--") {
                    continue;
                }
                assert!(text.contains(flag), "README: `{line}`: {sub} has no option {flag}");
            }
            checked += 1;
        }
    }
    for line in README.lines().filter(|l| l.contains("cargo run --release -- ")) {
        let rest = line.split("cargo run --release -- ").nth(1).unwrap_or("");
        let sub = rest.split_whitespace().next().unwrap_or("");
        assert!(["correct", "estimate", "apply", "export"].contains(&sub), "README: `{line}`");
        help(sub);
        checked += 1;
    }
    assert!(checked >= 5, "{checked} command lines checked");
}

/// The tolerance a figure as printed stands for: half a unit of its last digit ("7.2" ±0.05,
/// "-1.5055e-6" ±0.5e-10, "5051" ±0.5).
fn half_unit(shown: &str) -> f64 {
    let (mantissa, exponent) = match shown.split_once(['e', 'E']) {
        Some((m, e)) => (m, e.parse::<i32>().unwrap_or_else(|_| panic!("README figure {shown:?}"))),
        None => (shown, 0),
    };
    let decimals = mantissa.split_once('.').map_or(0, |(_, d)| d.len() as i32);
    0.5 * 10f64.powi(exponent - decimals)
}

/// Whether `actual` rounds to the figure `shown`.
fn shows(shown: &str, actual: f64) -> bool {
    let v: f64 = shown.parse().unwrap_or_else(|_| panic!("README figure {shown:?}"));
    (v - actual).abs() <= half_unit(shown) * (1.0 + 1e-9) + 1e-15
}

/// The numbers of a piece of text in order: tokens that start with a digit or a minus and a
/// digit (so `p1` in "p1 8.17" is a name, not a figure).
fn figures(text: &str) -> Vec<String> {
    text.split(|c: char| c.is_whitespace() || "(),;:|`=".contains(c))
        .map(|t| t.trim_end_matches('.'))
        .filter(|t| t.chars().next().is_some_and(|c| c.is_ascii_digit()) || (t.starts_with('-') && t.chars().nth(1).is_some_and(|c| c.is_ascii_digit())))
        .filter(|t| t.parse::<f64>().is_ok())
        .map(str::to_string)
        .collect()
}

/// `straighten estimate --json` on the example, on the native CPU paths (what `auto` takes on a
/// CPU adapter, and the same on every machine), as a JSON value.
fn estimate_example(extra: &[&str]) -> serde_json::Value {
    let root = env!("CARGO_MANIFEST_DIR");
    let o = Command::new(BIN)
        .current_dir(root)
        .args(["--voter", "cpu", "--gradient", "cpu", "--remap", "cpu", "estimate", "--json", "-q"])
        .args(extra)
        .arg("examples/building.png")
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    serde_json::from_slice(&o.stdout).unwrap()
}

/// The number at `path` of an estimate's JSON.
fn num(v: &serde_json::Value, path: &[&str]) -> f64 {
    path.iter().fold(v, |v, k| &v[*k]).as_f64().unwrap_or_else(|| panic!("{path:?} in {v}"))
}

/// What the README states of a run, in its order: lines, points, centre, p1, p2, error.
fn run_figures(e: &serde_json::Value) -> [f64; 7] {
    [num(e, &["lines"]), num(e, &["points"]), num(e, &["model", "cx"]), num(e, &["model", "cy"]), num(e, &["model", "p1"]), num(e, &["model", "p2"]), num(e, &["error"])]
}

/// Issue 20, item 18: every figure the README quotes from the tool on the example is what the
/// tool prints now, to the digits shown: the JSON block, the reference table's straighten rows,
/// the pixel-centre runs, and the export table's forward and inverse residuals.
#[test]
fn the_readmes_figures_of_the_example_are_what_the_tool_prints() {
    let division = estimate_example(&[]);
    let polynomial = estimate_example(&["--model", "polynomial"]);

    // The JSON block: every number it shows, by key.
    let (_, block) = blocks().into_iter().find(|(i, _)| i == "json").expect("a JSON block");
    let mut checked = 0;
    for (key, path) in [
        ("k1", &["model", "k1"][..]),
        ("k2", &["model", "k2"]),
        ("cx", &["model", "cx"]),
        ("cy", &["model", "cy"]),
        ("p1", &["model", "p1"]),
        ("p2", &["model", "p2"]),
        ("width", &["width"]),
        ("height", &["height"]),
        ("lines", &["lines"]),
        ("points", &["points"]),
        ("error", &["error"]),
        ("centre_px", &["uncertainty", "centre_px"]),
        ("edge_px", &["uncertainty", "edge_px"]),
        ("field_px", &["uncertainty", "field_px"]),
        ("correction_px", &["uncertainty", "correction_px"]),
        ("hough_p", &["hough_p"]),
        ("rounds", &["rounds"]),
    ] {
        let at = block.find(&format!("\"{key}\":")).unwrap_or_else(|| panic!("README JSON block: no {key}"));
        let shown: String = block[at + key.len() + 3..].chars().take_while(|c| !matches!(c, ',' | '}' | '\n')).collect();
        assert!(shows(shown.trim(), num(&division, path)), "README JSON block: {key} {shown}, the tool prints {}", num(&division, path));
        checked += 1;
    }

    // The reference table: lines, points, centre, p1, p2, error of each straighten row.
    for (row, est) in [("| division, straighten |", &division), ("| polynomial, straighten |", &polynomial)] {
        let line = README.lines().find(|l| l.starts_with(row)).unwrap_or_else(|| panic!("README: no row {row}"));
        let shown = figures(&line[row.len()..]);
        let actual = run_figures(est);
        assert_eq!(shown.len(), actual.len(), "README: {line}");
        for (s, a) in shown.iter().zip(actual) {
            assert!(shows(s, a), "README: {line}: {s}, the tool prints {a}");
            checked += 1;
        }
    }

    // The same runs with the points at pixel centres.
    let centres = [estimate_example(&["--no-subpixel-refinement"]), estimate_example(&["--no-subpixel-refinement", "--model", "polynomial"])];
    let text = README.split("the same runs give").nth(1).and_then(|t| t.split("(polynomial)").next()).expect("README: the pixel-centre runs");
    let shown = figures(text);
    let actual: Vec<f64> = centres.iter().flat_map(run_figures).collect();
    assert_eq!(shown.len(), actual.len(), "README: the pixel-centre runs: {text}");
    for (s, a) in shown.iter().zip(&actual) {
        assert!(shows(s, *a), "README: the pixel-centre runs: {s}, the tool prints {a}");
        checked += 1;
    }

    // The export table: "forward max (RMS)" and "inverse max (RMS)" as `export` states them.
    let dir = tempfile::tempdir().unwrap();
    let model = dir.path().join("building.json");
    std::fs::write(&model, division.to_string()).unwrap();
    for (format, row) in [("colmap", "| `colmap` |"), ("opencv", "| `opencv` |"), ("opencv-fisheye", "| `opencv-fisheye` |"), ("lensfun", "| `lensfun` |"), ("hugin", "| `hugin` |")] {
        let o = Command::new(BIN).arg("export").args(["--to", format, "-o"]).arg(dir.path()).arg("--force").arg(&model).output().unwrap();
        assert!(o.status.success(), "export {format}: {}", String::from_utf8_lossy(&o.stderr));
        let said = String::from_utf8_lossy(&o.stdout).into_owned() + &String::from_utf8_lossy(&o.stderr);
        let after = |word: &str| -> f64 {
            let rest = said.split(word).nth(1).unwrap_or_else(|| panic!("export {format} says no {word:?}: {said}"));
            rest.trim_start().split(|c: char| !(c.is_ascii_digit() || c == '.')).next().and_then(|t| t.parse().ok()).unwrap_or_else(|| panic!("{said}"))
        };
        let actual = [after("forward max"), after_rms(&said, "forward"), after("inverse max"), after_rms(&said, "inverse")];
        let line = README.lines().find(|l| l.starts_with(row)).unwrap_or_else(|| panic!("README: no row {row}"));
        let cells: Vec<&str> = line.split('|').map(str::trim).collect();
        // | format | file | exact / fitted | forward | inverse | pass |
        let shown: Vec<String> = figures(cells[4]).into_iter().take(2).chain(figures(cells[5]).into_iter().take(2)).collect();
        assert_eq!(shown.len(), 4, "README: {line}");
        for (s, a) in shown.iter().zip(actual) {
            assert!(shows(s, a), "README: {row} {s}, export says {a}: {said}");
            checked += 1;
        }
    }
    assert!(checked > 40, "{checked} figures checked");
}

/// The RMS that follows "`which` max ... px, RMS" in an export's message.
fn after_rms(said: &str, which: &str) -> f64 {
    let rest = said.split(&format!("{which} max")).nth(1).and_then(|r| r.split("RMS").nth(1)).unwrap_or_else(|| panic!("no {which} RMS: {said}"));
    rest.trim_start().split(|c: char| !(c.is_ascii_digit() || c == '.')).next().and_then(|t| t.parse().ok()).unwrap_or_else(|| panic!("{said}"))
}
