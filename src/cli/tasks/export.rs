//! `straighten export`: a saved model converted for other tools, written through the
//! scheduler's writer (all files or none, never over an existing one without `--force`).

use std::path::{Path, PathBuf};
use std::process::ExitCode;

use straighten::summary::parse_model;
use straighten::CorrectParams;

use super::super::error::{CliError, Failure, Usage};
use super::super::names::{parent_or_dot, Planned};
use super::super::report::Log;
use super::super::scheduler::{write, WriteJob};
use super::super::stop;
use super::super::write::{remove_stale_temporaries, Protected};
use super::{internal, ExportSpec, Exports};

/// What `export` was asked.
pub struct ExportTask<'a> {
    /// The model file.
    pub model: &'a Path,
    /// Formats and focal lengths.
    pub exports: &'a ExportSpec,
    /// `-o`.
    pub output_dir: Option<&'a Path>,
    /// `--force`.
    pub force: bool,
    /// The framing the STMaps refer to.
    pub correct: CorrectParams,
    /// What an interruption leaves: set once the files are about to be written.
    pub interrupted: std::sync::OnceLock<&'static str>,
}

impl ExportTask<'_> {
    /// Run and return the exit status.
    pub fn run(&self, log: &Log) -> ExitCode {
        // A panic is a bug; it is reported as one, like a failed input of a batch.
        let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| self.try_run(log)));
        match r.unwrap_or_else(|p| Err(internal(p.as_ref()))) {
            // SIGINT or SIGTERM: 130 or 143, as a batch; what was said is in the message.
            Ok(_) | Err(_) if stop::requested().is_some_and(|s| s != stop::CLOSED_PIPE) => {
                let signal = stop::requested().unwrap_or(libc::SIGINT);
                log.error(&format!("interrupted ({}): {}", stop::name(signal), self.interrupted.get().copied().unwrap_or("nothing written")));
                ExitCode::from(128 + signal as u8)
            }
            Ok(lines) => {
                // The files written and their residuals: information, silenced by -q.
                for l in lines.iter().filter(|_| !log.quiet) {
                    log.out(l);
                }
                ExitCode::SUCCESS
            }
            Err(e) => {
                log.error(&e.to_string());
                ExitCode::from(e.exit_code())
            }
        }
    }

    fn try_run(&self, log: &Log) -> Result<Vec<String>, CliError> {
        let path = self.model.to_path_buf();
        // Bounded, and only a regular file (a FIFO would block, /dev/zero never end).
        let text = straighten::io::read_text_file(&path).map_err(|e| Usage::ModelUnreadable {
            path: path.clone(),
            reason: match e {
                straighten::Error::Io { source, .. } => straighten::io::io_reason(&source),
                other => other.to_string(),
            },
        })?;
        let m = parse_model(&text).map_err(|cause| Usage::Model { path: path.clone(), cause })?;
        let Some((w, h)) = m.size else { return Err(Usage::NoSize { path }.into()) };
        let exports = Exports::new(self.exports, self.correct, log)?;
        let dir: PathBuf = self.output_dir.map_or_else(|| parent_or_dot(&path), Path::to_path_buf);
        let stem = path.file_stem().map_or_else(|| "model".into(), |s| s.to_os_string());
        let p = Planned { input: path.clone(), dir, stem, format: image::ImageFormat::Png, ext: "png".into() };
        let fail = |cause| CliError::Failed(Failure { path: path.clone(), cause });
        let (files, notes) = exports.files(&m.model, w, h, &p).map_err(fail)?;
        let names: Vec<String> = files.iter().map(|f| crate::cli::report::shown_path(&f.path)).collect();
        // What an export killed with SIGKILL left (only apply and correct cleaned up after one).
        remove_stale_temporaries([p.dir.as_path()]);
        // A signal while the files were made: none is written.
        if stop::requested().is_some() {
            return Ok(Vec::new());
        }
        let _ = self.interrupted.set("the files were written in full");
        write(
            &WriteJob { files, force: self.force, resumable: false, message: String::new(), json: String::new(), timings: None },
            &Protected::new([path.as_path()]),
        )
        .map_err(fail)?;
        Ok(names.iter().zip(notes.iter().chain(std::iter::repeat(&String::new()))).map(|(n, note)| format!("{n}: {note}")).collect())
    }
}
