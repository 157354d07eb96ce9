//! Atomic writes: every file of an input is written to a temporary file in its target directory
//! and renamed into place, so a reader never sees half a file; the last file renamed is the
//! input's completion marker. Temporary files carry the writer's process id, so that a later run
//! removes those of a process that was killed. No output ever replaces an input of the batch.

use std::collections::HashSet;
use std::io::Write;
use std::path::{Path, PathBuf};

use super::error::Cause;

/// The prefix of our temporary files.
const TEMP_PREFIX: &str = ".straighten-";

/// A file written to a temporary name, to be renamed into place by [`commit`].
pub struct Staged {
    temp: tempfile::NamedTempFile,
    target: PathBuf,
}

/// Write `bytes` to a temporary file next to `target`.
pub fn stage(target: &Path, bytes: &[u8]) -> Result<Staged, Cause> {
    let dir = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|source| Cause::CreateDir { dir: dir.to_path_buf(), source })?;
    let prefix = format!("{TEMP_PREFIX}{}-", std::process::id());
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    // Like any new file: 0666 less the umask (tempfile's default is 0600).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut temp = builder.tempfile_in(dir).map_err(|source| Cause::TempFile { dir: dir.to_path_buf(), source })?;
    temp.write_all(bytes).and_then(|_| temp.as_file().sync_all()).map_err(|source| Cause::WriteFile { path: target.to_path_buf(), source })?;
    Ok(Staged { temp, target: target.to_path_buf() })
}

/// Rename every staged file into place, in order. Without `force`, an existing file is never
/// replaced, and if a rename fails the files of this image already renamed are removed again, so
/// an image has all its outputs or none. The temporaries are deleted in any case. `resumable`:
/// the command takes `--skip-existing` (said in the advice of an existing file).
pub fn commit(files: Vec<Staged>, force: bool, resumable: bool) -> Result<Vec<PathBuf>, Cause> {
    if !force {
        for f in &files {
            if f.target.exists() {
                return Err(Cause::Exists { path: f.target.clone(), resumable });
            }
        }
    }
    let mut done: Vec<PathBuf> = Vec::new();
    for f in files {
        let target = f.target.clone();
        let r = if force { f.temp.persist(&target).map(|_| ()) } else { f.temp.persist_noclobber(&target).map(|_| ()) };
        if let Err(e) = r {
            if !force {
                for d in &done {
                    let _ = std::fs::remove_file(d);
                }
            }
            return Err(Cause::WriteFile { path: target, source: e.error });
        }
        done.push(target);
    }
    Ok(done)
}

/// A file's identity (device and inode), following links.
fn identity(path: &Path) -> Option<(u64, u64)> {
    use std::os::unix::fs::MetadataExt;
    std::fs::metadata(path).ok().map(|m| (m.dev(), m.ino()))
}

/// The inputs of a batch, which no output may replace (by their path or through a link).
#[derive(Clone, Debug, Default)]
pub struct Protected {
    files: HashSet<(u64, u64)>,
}

impl Protected {
    /// The files at `paths` (those that exist).
    pub fn new<'a>(paths: impl IntoIterator<Item = &'a Path>) -> Self {
        Protected { files: paths.into_iter().filter_map(identity).collect() }
    }

    /// Refuse an output that is one of the inputs.
    pub fn check(&self, output: &Path) -> Result<(), Cause> {
        match identity(output) {
            Some(id) if self.files.contains(&id) => Err(Cause::WouldOverwriteInput { path: output.to_path_buf() }),
            _ => Ok(()),
        }
    }
}

/// Whether process `pid` is running.
fn alive(pid: i32) -> bool {
    // SAFETY: kill with signal 0 only checks that the process exists.
    let r = unsafe { libc::kill(pid, 0) };
    r == 0 || std::io::Error::last_os_error().raw_os_error() == Some(libc::EPERM)
}

/// Remove from `dirs` the temporary files of straighten processes that are gone (killed while
/// writing). Those of running processes (another instance on the same folder) are left.
pub fn remove_stale_temporaries<'a>(dirs: impl IntoIterator<Item = &'a Path>) {
    let mut seen = HashSet::new();
    for dir in dirs {
        if !seen.insert(dir.to_path_buf()) {
            continue;
        }
        let Ok(entries) = std::fs::read_dir(dir) else { continue };
        for e in entries.filter_map(|e| e.ok()) {
            let name = e.file_name();
            let Some(rest) = name.to_str().and_then(|n| n.strip_prefix(TEMP_PREFIX)).filter(|n| n.ends_with(".tmp")) else { continue };
            let Some(pid) = rest.split_once('-').and_then(|(p, _)| p.parse::<i32>().ok()) else { continue };
            if pid > 0 && pid != std::process::id() as i32 && !alive(pid) && e.file_type().is_ok_and(|t| t.is_file()) {
                let _ = std::fs::remove_file(e.path());
            }
        }
    }
}
