//! Every code block of the README is checked: Rust blocks are verbatim excerpts of `examples/`
//! files (which `cargo test` compiles), the JSON block parses with the keys the CLI writes, and
//! every `straighten` command line names a real subcommand with real options.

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
