//! Atomic writes: every file of an input is written to a temporary file in its target directory
//! and renamed into place, so a reader never sees half a file; the last file renamed is the
//! input's completion marker. A temporary file is locked (`flock`) by its writer while it is
//! open and carries the writer's process id with the identity of its PID namespace and boot, so
//! that a later run removes those of a process that was killed, and never one that another
//! container or host sharing the folder is writing. No output ever replaces an input of the batch.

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

impl Staged {
    /// The temporary file's path (another process may write it: it stays locked by us).
    pub fn path(&self) -> &Path {
        self.temp.path()
    }
}

/// Write `bytes` to a temporary file next to `target`.
pub fn stage(target: &Path, bytes: &[u8]) -> Result<Staged, Cause> {
    let dir = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|source| Cause::CreateDir { dir: dir.to_path_buf(), source })?;
    let prefix = format!("{TEMP_PREFIX}{}@{}-", std::process::id(), namespace_id());
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    // Like any new file: 0666 less the umask (tempfile's default is 0600).
    #[cfg(unix)]
    {
        use std::os::unix::fs::PermissionsExt;
        builder.permissions(std::fs::Permissions::from_mode(0o666));
    }
    let mut temp = builder.tempfile_in(dir).map_err(|source| Cause::TempFile { dir: dir.to_path_buf(), source })?;
    // Held until the file is renamed or removed: a live writer, in any PID namespace or on any
    // host of a shared volume, is known by its lock.
    lock(temp.as_file());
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
/// This process's PID namespace and boot: `<boot id, 8 hex digits>.<PID namespace inode>`
/// (`0.0` where /proc does not say). Two processes with the same identity see the same PIDs.
fn namespace_id() -> &'static str {
    static ID: std::sync::OnceLock<String> = std::sync::OnceLock::new();
    ID.get_or_init(|| {
        use std::os::unix::fs::MetadataExt;
        let boot = std::fs::read_to_string("/proc/sys/kernel/random/boot_id").ok().map(|b| b.trim().chars().filter(char::is_ascii_hexdigit).take(8).collect::<String>());
        let ns = std::fs::metadata("/proc/self/ns/pid").ok().map(|m| m.ino());
        format!("{}.{}", boot.filter(|b| !b.is_empty()).unwrap_or_else(|| "0".into()), ns.unwrap_or(0))
    })
}

/// Take an exclusive lock on `file` (released when it is closed); false where the file system
/// has no locks.
fn lock(file: &std::fs::File) -> bool {
    use std::os::unix::io::AsRawFd;
    // SAFETY: flock on a file descriptor that `file` owns.
    unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) == 0 }
}

/// Whether a writer holds the lock of the temporary file at `path`.
fn locked(path: &Path) -> bool {
    match std::fs::File::open(path) {
        // Our own lock on this descriptor is released when it is closed, at once.
        Ok(f) => !lock(&f),
        Err(_) => true,
    }
}

/// How long an unlocked temporary file of another PID namespace is left alone: its writer may
/// have created it and not yet locked it.
const FOREIGN_GRACE: std::time::Duration = std::time::Duration::from_secs(10);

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
            let Some((writer, _)) = rest.split_once('-') else { continue };
            // `<pid>@<namespace>`, or `<pid>` (written before the namespace was recorded).
            let (pid, ns) = writer.split_once('@').map_or((writer, None), |(p, n)| (p, Some(n)));
            let Some(pid) = pid.parse::<i32>().ok().filter(|&p| p > 0) else { continue };
            if !e.file_type().is_ok_and(|t| t.is_file()) || (pid == std::process::id() as i32 && ns.is_none_or(|n| n == namespace_id())) {
                continue;
            }
            let path = e.path();
            let stale = match ns {
                // Our namespace: its PID says; the lock is checked too.
                Some(n) if n == namespace_id() => !alive(pid) && !locked(&path),
                // Another container or host: only its lock says, once it has had time to take it.
                Some(_) => !locked(&path) && e.metadata().ok().and_then(|m| m.modified().ok()).and_then(|t| t.elapsed().ok()).is_some_and(|age| age > FOREIGN_GRACE),
                None => !alive(pid) && !locked(&path),
            };
            if stale {
                let _ = std::fs::remove_file(&path);
            }
        }
    }
}
