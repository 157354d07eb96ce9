//! What the command line prints: one-line errors, per-image lines or a progress bar on stderr,
//! JSON lines on stdout in input order, and the summary line. Every line goes through [`Log`],
//! so that tests can capture what a run prints; control characters (in file names) are escaped
//! as `ls` does, and a closed stdout asks the batch to stop instead of failing.

use std::collections::BTreeMap;
use std::io::{IsTerminal, Write};

use straighten::summary::FailureSummary;

use super::error::Cause;
use super::stop;

/// A path as messages and the JSON show it: as it is where it is UTF-8, each byte that is not
/// as `\xNN` (Rust's `display` shows them all as U+FFFD, so `x\xe9.png` and `x\xe8.png` looked
/// the same).
pub fn shown_path(p: &std::path::Path) -> String {
    use std::os::unix::ffi::OsStrExt;
    let bytes = p.as_os_str().as_bytes();
    if let Ok(s) = std::str::from_utf8(bytes) {
        return s.to_string();
    }
    let mut out = String::with_capacity(bytes.len() + 8);
    for chunk in bytes.utf8_chunks() {
        out.push_str(chunk.valid());
        for b in chunk.invalid() {
            out.push_str(&format!("\\x{b:02x}"));
        }
    }
    out
}

/// `s` with its control characters escaped (`\n`, `\t`, `\x1b`, …), so that a file name can
/// neither break a message over lines nor send escape codes to the terminal.
pub fn escaped(s: &str) -> std::borrow::Cow<'_, str> {
    if !s.chars().any(char::is_control) {
        return s.into();
    }
    let mut out = String::with_capacity(s.len() + 8);
    for c in s.chars() {
        match c {
            '\n' => out.push_str("\\n"),
            '\t' => out.push_str("\\t"),
            '\r' => out.push_str("\\r"),
            c if c.is_control() && (c as u32) < 0x100 => out.push_str(&format!("\\x{:02x}", c as u32)),
            c if c.is_control() => out.push_str(&format!("\\u{{{:x}}}", c as u32)),
            c => out.push(c),
        }
    }
    out.into()
}

/// A JSON line safe for a terminal: serde escapes the C0 controls; DEL and the C1 controls
/// (which a terminal may take for escape codes) become `\u007f`, `\u009b`, … (still JSON).
pub fn json_safe(s: &str) -> std::borrow::Cow<'_, str> {
    let risky = |c: char| c == '\u{7f}' || ('\u{80}'..='\u{9f}').contains(&c);
    if !s.chars().any(risky) {
        return s.into();
    }
    s.chars().map(|c| if risky(c) { format!("\\u{:04x}", c as u32) } else { c.to_string() }).collect::<String>().into()
}

/// Where the lines go: the process's standard streams, or (in tests) a buffer.
#[derive(Clone, Debug)]
enum Sink {
    Std,
    #[cfg(test)]
    Capture(std::sync::Arc<std::sync::Mutex<Captured>>),
}

/// What a captured run printed.
#[cfg(test)]
#[derive(Clone, Debug, Default)]
pub struct Captured {
    /// Standard output.
    pub out: String,
    /// Standard error.
    pub err: String,
}

/// Whether standard output is a pipe whose reader has gone (poll reports an error on it), found
/// before anything is written to it.
fn stdout_closed() -> bool {
    let mut fd = libc::pollfd { fd: 1, events: libc::POLLOUT, revents: 0 };
    // SAFETY: one valid pollfd, no wait.
    let n = unsafe { libc::poll(&mut fd, 1, 0) };
    n == 1 && fd.revents & libc::POLLERR != 0
}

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
    sink: Sink,
}

impl Log {
    /// From the global options.
    pub fn new(verbose: u8, quiet: bool, timings: bool) -> Self {
        Log { verbose, quiet, timings, tty: std::io::stderr().is_terminal(), sink: Sink::Std }
    }

    /// A log that keeps what it prints, for tests.
    #[cfg(test)]
    pub fn captured() -> (Self, std::sync::Arc<std::sync::Mutex<Captured>>) {
        let c = std::sync::Arc::new(std::sync::Mutex::new(Captured::default()));
        (Log { verbose: 0, quiet: false, timings: false, tty: false, sink: Sink::Capture(c.clone()) }, c)
    }

    /// One line of text on standard output.
    pub fn out(&self, line: &str) {
        self.stdout(&escaped(line));
    }

    /// One JSON line on standard output.
    pub fn json(&self, line: &str) {
        self.stdout(&json_safe(line));
    }

    fn stdout(&self, line: &str) {
        match &self.sink {
            Sink::Std => {
                if stop::requested() == Some(stop::CLOSED_PIPE) {
                    return;
                }
                let mut out = std::io::stdout().lock();
                let r = writeln!(out, "{line}").and_then(|_| out.flush());
                if r.is_err_and(|e| e.kind() == std::io::ErrorKind::BrokenPipe) {
                    // Nobody reads any more: stop the batch quietly, as a pipeline expects.
                    stop::request(stop::CLOSED_PIPE);
                }
            }
            #[cfg(test)]
            Sink::Capture(c) => {
                if let Ok(mut c) = c.lock() {
                    c.out.push_str(line);
                    c.out.push('\n');
                }
            }
        }
    }

    /// `straighten: line` on standard error; nothing once standard output is a closed pipe (a
    /// pipeline's reader that has gone, as `| head -1`: quiet, as a process killed by SIGPIPE).
    fn err(&self, line: &str) {
        match &self.sink {
            Sink::Std => {
                if stop::requested() == Some(stop::CLOSED_PIPE) || stdout_closed() {
                    stop::request(stop::CLOSED_PIPE);
                    return;
                }
                let _ = writeln!(std::io::stderr(), "straighten: {}", escaped(line));
            }
            #[cfg(test)]
            Sink::Capture(c) => {
                if let Ok(mut c) = c.lock() {
                    c.err.push_str("straighten: ");
                    c.err.push_str(&escaped(line));
                    c.err.push('\n');
                }
            }
        }
    }

    /// `straighten: message`, always.
    pub fn error(&self, msg: &str) {
        self.err(msg);
    }

    /// A message unless `--quiet`.
    pub fn info(&self, msg: &str) {
        if !self.quiet {
            self.err(msg);
        }
    }

    /// A message with `-v`.
    pub fn verbose(&self, msg: &str) {
        if self.verbose > 0 && !self.quiet {
            self.err(msg);
        }
    }
}

/// How one input ended.
pub enum Outcome {
    /// Done; the line to log and the JSON to print.
    Done { message: String, json: String, timings: Option<String> },
    /// Skipped (`--skip-existing`, a file given twice); the reason and the JSON to print.
    Skipped { reason: String, json: String },
    /// Failed; the reason and the JSON to print.
    Failed { reason: String, json: String },
}

/// The JSON line of a skipped input.
#[derive(serde::Serialize)]
struct SkipSummary<'a> {
    input: &'a str,
    skipped: bool,
    reason: &'a str,
}

impl Outcome {
    /// Input `name` skipped for `reason` (`out/a.json exists`).
    pub fn skipped(name: &str, reason: String) -> Self {
        let json = serde_json::to_string(&SkipSummary { input: name, skipped: true, reason: &reason }).unwrap_or_default();
        Outcome::Skipped { reason, json }
    }

    /// The failure of input `name` for `cause`: its message and its JSON line.
    pub fn failed(name: &str, cause: &Cause) -> Self {
        let reason = cause.to_string();
        let json = serde_json::to_string(&FailureSummary { input: name.to_string(), failed: true, reason: reason.clone() }).unwrap_or_default();
        Outcome::Failed { reason, json }
    }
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
        match o {
            Outcome::Done { message, json, timings } => {
                self.done += 1;
                if self.json {
                    self.log.json(&json);
                }
                if let Some(t) = timings {
                    self.print(&format!("{name}: {t}"));
                }
                if self.results_on_stdout && !self.json {
                    self.log.out(&format!("{name}: {message}"));
                } else if self.bar.is_none() && !self.log.quiet {
                    self.print(&format!("{name}: {message}"));
                }
            }
            Outcome::Skipped { reason, json } => {
                self.skipped += 1;
                if self.json {
                    self.log.json(&json);
                }
                if self.bar.is_none() && !self.log.quiet {
                    self.print(&format!("{name}: skipped, {reason}"));
                }
            }
            Outcome::Failed { reason, json } => {
                self.failed += 1;
                if self.json {
                    self.log.json(&json);
                }
                self.print(&format!("{name}: {reason}"));
            }
        }
        if let Some(b) = &self.bar {
            b.inc(1);
        }
    }

    fn print(&self, line: &str) {
        match &self.bar {
            Some(b) => b.suspend(|| self.log.error(line)),
            None => self.log.error(line),
        }
    }

    /// Outcomes held back, waiting for an earlier input.
    pub fn pending(&self) -> usize {
        self.pending.len()
    }

    /// Finish: print what was held back (after a stop, earlier inputs may never come), clear the
    /// bar and print `N corrected, M failed` (with `verb` for the first).
    pub fn finish(mut self, verb: &str) -> (usize, usize) {
        while let Some((_, (name, o))) = self.pending.pop_first() {
            self.emit(&name, o);
        }
        if let Some(b) = &self.bar {
            b.finish_and_clear();
        }
        if !self.log.quiet || self.failed > 0 {
            let mut parts = vec![format!("{} {verb}", self.done)];
            if self.skipped > 0 {
                parts.push(format!("{} skipped", self.skipped));
            }
            parts.push(format!("{} failed", self.failed));
            self.log.error(&parts.join(", "));
        }
        (self.done, self.failed)
    }
}
