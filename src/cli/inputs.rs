//! Turning the command line's inputs (files, directories, `--files-from`, `--shard`) into a
//! deterministic list of image files.

use std::io::BufRead;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use super::error::{Cause, Failure, Usage};

/// `--shard K/N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1-based index of this shard.
    pub k: usize,
    /// Number of shards.
    pub n: usize,
}

impl FromStr for Shard {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (k, n) = s.split_once('/').ok_or_else(|| format!("expected K/N, got {s:?}"))?;
        let k: usize = k.trim().parse().map_err(|_| format!("K in {s:?} is not a number"))?;
        let n: usize = n.trim().parse().map_err(|_| format!("N in {s:?} is not a number"))?;
        if n == 0 || k == 0 || k > n {
            return Err(format!("need 1 <= K <= N, got {k}/{n}"));
        }
        Ok(Shard { k, n })
    }
}

/// `--output-size WxH`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Size {
    /// Width.
    pub width: u32,
    /// Height.
    pub height: u32,
}

impl FromStr for Size {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (w, h) = s.split_once(['x', 'X']).ok_or_else(|| format!("expected WxH, got {s:?}"))?;
        let width: u32 = w.trim().parse().map_err(|_| format!("width in {s:?} is not a number"))?;
        let height: u32 = h.trim().parse().map_err(|_| format!("height in {s:?} is not a number"))?;
        if width == 0 || height == 0 || width > 65_535 || height > 65_535 {
            return Err(format!("size must be between 1x1 and 65535x65535, got {width}x{height}"));
        }
        Ok(Size { width, height })
    }
}

/// What the command line names as input.
#[derive(Clone, Debug, Default)]
pub struct InputSpec {
    /// Image files or directories.
    pub inputs: Vec<PathBuf>,
    /// Descend into subdirectories.
    pub recursive: bool,
    /// A file of more paths, one per line (`-`: standard input).
    pub files_from: Option<PathBuf>,
    /// Keep only this slice of the list.
    pub shard: Option<Shard>,
}

/// File extensions taken from directories.
pub const IMAGE_EXTENSIONS: &[&str] =
    &["png", "jpg", "jpeg", "tif", "tiff", "webp", "bmp", "gif", "tga", "pnm", "pbm", "pgm", "ppm", "qoi", "exr", "hdr", "ico", "dds", "ff", "avif"];

fn is_image(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str()))
}

/// One input: the file and, for files found in a directory, the path relative to it (kept under
/// `--output-dir` so that names do not collide).
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Input {
    /// The file.
    pub path: PathBuf,
    /// Relative directory under the output directory.
    pub relative_dir: PathBuf,
}

fn walk(dir: &Path, rel: &Path, recursive: bool, out: &mut Vec<Input>, errors: &mut Vec<Failure>) {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => {
            errors.push(Failure { path: dir.to_path_buf(), cause: Cause::ListDirectory(e) });
            return;
        }
    };
    let mut paths: Vec<PathBuf> = entries.filter_map(|e| e.ok().map(|e| e.path())).collect();
    paths.sort();
    for p in paths {
        if p.is_dir() {
            if recursive {
                let name = p.file_name().map(PathBuf::from).unwrap_or_default();
                walk(&p, &rel.join(name), true, out, errors);
            }
        } else if is_image(&p) {
            out.push(Input { path: p, relative_dir: rel.to_path_buf() });
        }
    }
}

/// Expand files, directories and `--files-from`, then keep this shard. Directories that cannot
/// be read or hold no image are returned as failures, to be reported with the inputs.
pub fn expand(args: &InputSpec) -> Result<(Vec<Input>, Vec<Failure>), Usage> {
    let mut listed: Vec<PathBuf> = args.inputs.clone();
    if let Some(list) = &args.files_from {
        let reader: Box<dyn BufRead> = if list.as_os_str() == "-" {
            Box::new(std::io::BufReader::new(std::io::stdin()))
        } else {
            let f = std::fs::File::open(list).map_err(|source| Usage::List { path: list.clone(), source })?;
            Box::new(std::io::BufReader::new(f))
        };
        for line in reader.lines() {
            let line = line.map_err(|source| Usage::List { path: list.clone(), source })?;
            let t = line.trim_end_matches(['\r', '\n']);
            if !t.trim().is_empty() {
                listed.push(PathBuf::from(t));
            }
        }
    }
    if listed.is_empty() {
        return Err(Usage::NoInputs);
    }
    let mut out = Vec::new();
    let mut errors = Vec::new();
    for p in listed {
        if p.is_dir() {
            let before = out.len();
            walk(&p, Path::new(""), args.recursive, &mut out, &mut errors);
            if out.len() == before {
                errors.push(Failure { path: p, cause: Cause::NoImages { recursive: args.recursive } });
            }
        } else {
            out.push(Input { path: p, relative_dir: PathBuf::new() });
        }
    }
    if let Some(s) = args.shard {
        out = out.into_iter().enumerate().filter(|(i, _)| i % s.n == s.k - 1).map(|(_, x)| x).collect();
    }
    Ok((out, errors))
}
