//! Turning the command line's inputs (files, directories, `--files-from`) into a deterministic
//! list of image files, each file once; `--shard` keeps a slice of it. A directory scan follows
//! no directory link (a link to `.` would loop) and passes over straighten's own outputs.

use std::collections::{HashMap, HashSet};
use std::io::{BufRead, Read};
use std::path::{Path, PathBuf};
use std::str::FromStr;

use super::error::{Cause, Failure, Usage};

/// `--shard K/N`.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct Shard {
    /// 1-based index of this shard, in 1..=N.
    pub k: usize,
    /// Number of shards.
    pub n: usize,
}

impl FromStr for Shard {
    type Err = String;
    /// K in 0..=N, taken modulo N: `0/N` is `N/N`, so that both a 1-based count (`seq N`) and a
    /// 0-based one (`seq 0 N-1`, a scheduler's index) name every slice once.
    fn from_str(s: &str) -> Result<Self, String> {
        let (k, n) = s.split_once('/').ok_or_else(|| format!("expected K/N, got {s:?}"))?;
        let k: usize = k.trim().parse().map_err(|_| format!("K in {s:?} is not a number"))?;
        let n: usize = n.trim().parse().map_err(|_| format!("N in {s:?} is not a number"))?;
        if n == 0 || k > n {
            return Err(format!("need N >= 1 and 0 <= K <= N (0/N is N/N), got {k}/{n}"));
        }
        Ok(Shard { k: if k == 0 { n } else { k }, n })
    }
}

/// The shard a job scheduler gives this process (`--shard auto`, `--shard auto/N`): a Slurm job
/// array's task (`SLURM_ARRAY_TASK_ID` counted from `SLURM_ARRAY_TASK_MIN` in steps of
/// `SLURM_ARRAY_TASK_STEP`, of `SLURM_ARRAY_TASK_COUNT` or N), or a Kubernetes Indexed Job's
/// 0-based `JOB_COMPLETION_INDEX` (of N, which Kubernetes does not export). `env` reads the
/// environment.
pub fn scheduler_shard(count: Option<usize>, env: impl Fn(&str) -> Option<String>) -> Result<Shard, Usage> {
    let num = |name: &'static str| -> Result<Option<usize>, Usage> {
        match env(name) {
            None => Ok(None),
            Some(v) => v.trim().parse().map(Some).map_err(|_| Usage::ShardAuto { reason: format!("{name} = {v:?} is not a whole number") }),
        }
    };
    let (index, n) = if let Some(id) = num("SLURM_ARRAY_TASK_ID")? {
        let min = num("SLURM_ARRAY_TASK_MIN")?.unwrap_or(0);
        let step = num("SLURM_ARRAY_TASK_STEP")?.unwrap_or(1).max(1);
        let n = count
            .or(num("SLURM_ARRAY_TASK_COUNT")?)
            .ok_or_else(|| Usage::ShardAuto { reason: "SLURM_ARRAY_TASK_COUNT is not set: pass --shard auto/N".into() })?;
        let index =
            id.checked_sub(min).ok_or_else(|| Usage::ShardAuto { reason: format!("SLURM_ARRAY_TASK_ID {id} is below SLURM_ARRAY_TASK_MIN {min}") })? / step;
        (index, n)
    } else if let Some(index) = num("JOB_COMPLETION_INDEX")? {
        let n = count.ok_or_else(|| Usage::ShardAuto { reason: "JOB_COMPLETION_INDEX gives no count: pass --shard auto/N".into() })?;
        (index, n)
    } else {
        return Err(Usage::ShardAuto { reason: "neither SLURM_ARRAY_TASK_ID nor JOB_COMPLETION_INDEX is set".into() });
    };
    if n == 0 || index >= n {
        return Err(Usage::ShardAuto { reason: format!("task {index} (counted from 0) of {n}: need an index below the count") });
    }
    Ok(Shard { k: index + 1, n })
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

/// An image, or a video clip (`super::video`), by its extension: what a directory scan takes.
fn is_image(p: &Path) -> bool {
    p.extension().and_then(|e| e.to_str()).is_some_and(|e| IMAGE_EXTENSIONS.contains(&e.to_ascii_lowercase().as_str())) || super::video::is_video(p)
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

/// The suffixes of straighten's own outputs that a directory scan could take for inputs.
const OWN_SUFFIXES: &[&str] = &["_corrected", "_edges", "_lines", "_stmap_undistort", "_stmap_redistort", "_ffmpeg_xmap", "_ffmpeg_ymap"];

/// Whether `stem` names one of our outputs of an image whose stem is in `stems` (`a_corrected`
/// for `a`, `a-2_edges` for the second `a`, `a_joint_stmap_undistort` for a joint estimate).
fn is_own_output(stem: &str, stems: &HashSet<String>) -> bool {
    OWN_SUFFIXES.iter().filter_map(|s| stem.strip_suffix(s)).any(|base| {
        let base = base.strip_suffix("_joint").unwrap_or(base);
        let unsuffixed = base.rsplit_once('-').filter(|(_, n)| !n.is_empty() && n.bytes().all(|b| b.is_ascii_digit())).map(|(b, _)| b);
        stems.contains(base) || unsuffixed.is_some_and(|b| stems.contains(b))
    })
}

fn stem_of(p: &Path) -> String {
    p.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_default()
}

/// What a directory scan lists: images, not our own outputs, recursively or not, never inside
/// the output directory (`skip`, canonical): `correct -r . -o fixed` run again must not take
/// `fixed/a_corrected.png` for an input.
struct Scan<'a> {
    recursive: bool,
    skip: Option<&'a Path>,
}

fn walk(dir: &Path, rel: &Path, scan: &Scan<'_>, out: &mut Vec<Input>, errors: &mut Vec<Failure>) {
    let entries = match std::fs::read_dir(dir) {
        Ok(e) => e,
        Err(e) => {
            errors.push(Failure { path: dir.to_path_buf(), cause: Cause::ListDirectory(e) });
            return;
        }
    };
    // Directory links are not followed (like `find`): a link to `.` would loop for ever.
    let mut entries: Vec<(PathBuf, bool)> = entries.filter_map(|e| e.ok()).map(|e| (e.path(), e.file_type().is_ok_and(|t| t.is_dir()))).collect();
    entries.sort();
    let stems: HashSet<String> = entries.iter().filter(|(p, d)| !d && is_image(p)).map(|(p, _)| stem_of(p)).collect();
    for (p, is_dir) in entries {
        if is_dir {
            let is_output = scan.skip.is_some_and(|s| p.canonicalize().is_ok_and(|c| c == s));
            if scan.recursive && !is_output {
                let name = p.file_name().map(PathBuf::from).unwrap_or_default();
                walk(&p, &rel.join(name), scan, out, errors);
            }
        } else if is_image(&p) && !p.is_dir() && !is_own_output(&stem_of(&p), &stems) {
            out.push(Input { path: p, relative_dir: rel.to_path_buf() });
        }
    }
}

/// The inputs, listed.
#[derive(Debug, Default)]
pub struct Listed {
    /// The files, each once, in order.
    pub inputs: Vec<Input>,
    /// Directories that cannot be read or hold no image.
    pub failures: Vec<Failure>,
    /// Files given again by another name (or found twice), and the name first given.
    pub duplicates: Vec<(PathBuf, PathBuf)>,
}

/// The longest line of a `--files-from` list: a path of PATH_MAX bytes.
const MAX_LIST_LINE: usize = 4096;

/// The paths of a `--files-from` list (`-`: standard input), one a line, as bytes (a name need
/// not be UTF-8); blank lines skipped. A line longer than [`MAX_LIST_LINE`] bytes (`/dev/zero`)
/// is an error naming its number, not a line read without end.
fn read_list(list: &Path) -> Result<Vec<PathBuf>, Usage> {
    use std::os::unix::ffi::OsStrExt;
    let err = |source| Usage::List { path: list.to_path_buf(), source };
    let mut reader: Box<dyn BufRead> = if list.as_os_str() == "-" {
        Box::new(std::io::BufReader::new(std::io::stdin()))
    } else {
        Box::new(std::io::BufReader::new(std::fs::File::open(list).map_err(err)?))
    };
    let mut paths = Vec::new();
    let mut line = Vec::new();
    for number in 1.. {
        line.clear();
        let n = (&mut reader).take(MAX_LIST_LINE as u64 + 1).read_until(b'\n', &mut line).map_err(err)?;
        if n == 0 {
            break;
        }
        if line.len() > MAX_LIST_LINE && line.last() != Some(&b'\n') {
            let message = format!("line {number} is longer than {MAX_LIST_LINE} bytes (not a list of file names)");
            return Err(err(std::io::Error::new(std::io::ErrorKind::InvalidData, message)));
        }
        while matches!(line.last(), Some(b'\n' | b'\r')) {
            line.pop();
        }
        if !line.iter().all(u8::is_ascii_whitespace) {
            paths.push(PathBuf::from(std::ffi::OsStr::from_bytes(&line)));
        }
    }
    Ok(paths)
}

/// Expand files, directories and `--files-from` (not yet sharded: the names of the outputs are
/// made from the whole list, so that a shard writes the names an unsharded run would). A
/// recursive scan does not enter `output_dir`.
pub fn expand(args: &InputSpec, output_dir: Option<&Path>) -> Result<Listed, Usage> {
    let skip = output_dir.and_then(|d| d.canonicalize().ok());
    let scan = Scan { recursive: args.recursive, skip: skip.as_deref() };
    let mut listed: Vec<PathBuf> = args.inputs.clone();
    if let Some(list) = &args.files_from {
        listed.extend(super::stop::while_listing(|| read_list(list))?);
    }
    if listed.is_empty() {
        return Err(Usage::NoInputs);
    }
    let mut found = Vec::new();
    let mut failures = Vec::new();
    for p in listed {
        if p.is_dir() {
            let before = found.len();
            walk(&p, Path::new(""), &scan, &mut found, &mut failures);
            if found.len() == before {
                failures.push(Failure { path: p, cause: Cause::NoImages { recursive: args.recursive } });
            }
        } else {
            found.push(Input { path: p, relative_dir: PathBuf::new() });
        }
    }
    // Each file once, by its identity (two names, a link, a hard link).
    let mut first: HashMap<(u64, u64), PathBuf> = HashMap::new();
    let mut inputs = Vec::with_capacity(found.len());
    let mut duplicates = Vec::new();
    for i in found {
        use std::os::unix::fs::MetadataExt;
        match std::fs::metadata(&i.path).ok().filter(|m| m.is_file()).map(|m| (m.dev(), m.ino())) {
            Some(id) => match first.get(&id) {
                Some(f) => duplicates.push((i.path, f.clone())),
                None => {
                    first.insert(id, i.path.clone());
                    inputs.push(i);
                }
            },
            None => inputs.push(i),
        }
    }
    Ok(Listed { inputs, failures, duplicates })
}

/// The `shard`'s slice of `items` (every N-th from the K-th), or all of them.
pub fn keep_shard<T>(items: Vec<T>, shard: Option<Shard>) -> Vec<T> {
    match shard {
        Some(s) => items.into_iter().enumerate().filter(|(i, _)| i % s.n == s.k - 1).map(|(_, x)| x).collect(),
        None => items,
    }
}
