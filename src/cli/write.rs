//! Atomic writes: every file of an input is written to a temporary file in its target directory
//! and renamed into place, so a reader never sees half a file and an interrupted run leaves
//! nothing but complete outputs; no output ever replaces the input it is made from.

use std::io::Write;
use std::path::{Path, PathBuf};

use super::error::Cause;

/// A file written to a temporary name, to be renamed into place by [`commit`].
pub struct Staged {
    temp: tempfile::NamedTempFile,
    target: PathBuf,
}

/// Write `bytes` to a temporary file next to `target`.
pub fn stage(target: &Path, bytes: &[u8]) -> Result<Staged, Cause> {
    let dir = target.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
    std::fs::create_dir_all(dir).map_err(|source| Cause::CreateDir { dir: dir.to_path_buf(), source })?;
    let mut builder = tempfile::Builder::new();
    builder.prefix(".straighten-").suffix(".tmp");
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

/// Rename every staged file into place. Without `force`, an existing file is never replaced, and
/// if a rename fails the files of this image already renamed are removed again, so an image has
/// all its outputs or none. The temporaries are deleted in any case.
pub fn commit(files: Vec<Staged>, force: bool) -> Result<Vec<PathBuf>, Cause> {
    if !force {
        for f in &files {
            if f.target.exists() {
                return Err(Cause::Exists { path: f.target.clone() });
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

/// Refuse an output that is the input (the same path, or the same file through a link).
pub fn refuse_overwriting_input(output: &Path, input: &Path) -> Result<(), Cause> {
    let same = match (std::fs::canonicalize(output), std::fs::canonicalize(input)) {
        (Ok(a), Ok(b)) => a == b,
        _ => output == input,
    };
    if same {
        Err(Cause::WouldOverwriteInput { path: output.to_path_buf() })
    } else {
        Ok(())
    }
}
