//! What the command line prints: one-line errors, per-image lines or a progress bar on stderr,
//! JSON lines on stdout in input order, and the summary line.

use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};

/// Verbosity and where messages go.
#[derive(Clone, Debug)]
pub struct Log {
    /// `-v` count.
    pub verbose: u8,
    /// `--quiet`.
    pub quiet: bool,
    /// `--timings`.
    pub timings: bool,
    /// stderr is a terminal.
    pub tty: bool,
}

impl Log {
    /// From the global options.
    pub fn new(verbose: u8, quiet: bool, timings: bool) -> Self {
        Log { verbose, quiet, timings, tty: std::io::stderr().is_terminal() }
    }

    /// `straighten: message`, always.
    pub fn error(&self, msg: &str) {
        eprintln!("straighten: {msg}");
    }

    /// A message unless `--quiet`.
    pub fn info(&self, msg: &str) {
        if !self.quiet {
            eprintln!("straighten: {msg}");
        }
    }

    /// A message with `-v`.
    pub fn verbose(&self, msg: &str) {
        if self.verbose > 0 && !self.quiet {
            eprintln!("straighten: {msg}");
        }
    }
}

/// How one input ended.
pub enum Outcome {
    /// Done; the line to log and the JSON to print.
    Done { message: String, json: String, timings: Option<String> },
    /// Skipped (`--skip-existing`).
    Skipped { message: String },
    /// Failed; the reason and the JSON to print.
    Failed { reason: String, json: String },
}

/// Prints outcomes in input order, whatever order they arrive in, and counts them.
pub struct Collector {
    log: Log,
    json: bool,
    /// Print the per-image line on stdout (the result of `estimate`) rather than stderr.
    pub results_on_stdout: bool,
    next: usize,
    pending: BTreeMap<usize, (String, Outcome)>,
    /// Images done.
    pub done: usize,
    /// Images skipped.
    pub skipped: usize,
    /// Images failed.
    pub failed: usize,
    bar: Option<indicatif::ProgressBar>,
}

impl Collector {
    /// A collector for `total` inputs.
    pub fn new(log: &Log, json: bool, total: usize) -> Self {
        let bar = (log.tty && !log.quiet && log.verbose == 0 && total > 1).then(|| {
            let b = indicatif::ProgressBar::new(total as u64);
            b.set_style(
                indicatif::ProgressStyle::with_template("{bar:40} {pos}/{len} images, {per_sec}, ETA {eta} {msg}")
                    .unwrap_or_else(|_| indicatif::ProgressStyle::default_bar()),
            );
            b
        });
        Collector { log: log.clone(), json, results_on_stdout: false, next: 0, pending: BTreeMap::new(), done: 0, skipped: 0, failed: 0, bar }
    }

    /// Record the outcome of input `index` (named `name`).
    pub fn push(&mut self, index: usize, name: String, outcome: Outcome) {
        self.pending.insert(index, (name, outcome));
        while let Some((name, o)) = self.pending.remove(&self.next) {
            self.emit(&name, o);
            self.next += 1;
        }
    }

    fn emit(&mut self, name: &str, o: Outcome) {
        let mut out = std::io::stdout().lock();
        match o {
            Outcome::Done { message, json, timings } => {
                self.done += 1;
                if self.json {
                    let _ = writeln!(out, "{json}");
                }
                if let Some(t) = timings {
                    self.print(&format!("{name}: {t}"));
                }
                if self.results_on_stdout && !self.json {
                    let _ = writeln!(out, "{name}: {message}");
                } else if self.bar.is_none() && !self.log.quiet {
                    self.print(&format!("{name}: {message}"));
                }
            }
            Outcome::Skipped { message } => {
                self.skipped += 1;
                if self.bar.is_none() && !self.log.quiet {
                    self.print(&format!("{name}: {message}"));
                }
            }
            Outcome::Failed { reason, json } => {
                self.failed += 1;
                if self.json {
                    let _ = writeln!(out, "{json}");
                }
                match &self.bar {
                    Some(b) => b.suspend(|| eprintln!("straighten: {name}: {reason}")),
                    None => eprintln!("straighten: {name}: {reason}"),
                }
            }
        }
        let _ = out.flush();
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }

    fn print(&self, line: &str) {
        match &self.bar {
            Some(b) => b.suspend(|| eprintln!("straighten: {line}")),
            None => eprintln!("straighten: {line}"),
        }
    }

    /// Finish: clear the bar and print `N corrected, M failed` (with `verb` for the first).
    pub fn finish(self, verb: &str) -> (usize, usize) {
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        if !self.log.quiet || self.failed > 0 {
            let mut parts = vec![format!("{} {verb}", self.done)];
            if self.skipped > 0 {
                parts.push(format!("{} skipped", self.skipped));
            }
            parts.push(format!("{} failed", self.failed));
            eprintln!("straighten: {}", parts.join(", "));
        }
        (self.done, self.failed)
    }
}
