//! Output names: where the outputs of each input go (`<stem>_corrected.<ext>`, `<stem>.json`, the
//! diagnostics and the exports), and in which format the corrected image is written.

use std::collections::HashSet;
use std::ffi::OsString;
use std::path::{Path, PathBuf};

use image::ImageFormat;

use super::inputs::Input;

/// Where the outputs of one input go.
#[derive(Clone, Debug)]
pub struct Planned {
    /// The input.
    pub input: PathBuf,
    /// Directory of the outputs.
    pub dir: PathBuf,
    /// Stem of the output names (the input's stem, made unique; its bytes as they are, UTF-8 or
    /// not, so that two inputs whose names differ only in bytes that are not UTF-8 keep apart).
    pub stem: OsString,
    /// Format of the corrected image.
    pub format: ImageFormat,
    /// Extension of the corrected image.
    pub ext: String,
}

impl Planned {
    /// `<dir>/<stem><tail>`.
    fn named(&self, tail: &str) -> PathBuf {
        let mut name = self.stem.clone();
        name.push(tail);
        self.dir.join(name)
    }
    /// `<stem>_corrected.<ext>`.
    pub fn corrected(&self) -> PathBuf {
        self.named(&format!("_corrected.{}", self.ext))
    }
    /// `<stem>.json`.
    pub fn json(&self) -> PathBuf {
        self.named(".json")
    }
    /// `<stem>_edges.png`.
    pub fn edges(&self) -> PathBuf {
        self.named("_edges.png")
    }
    /// `<stem>_lines.png`.
    pub fn lines(&self) -> PathBuf {
        self.named("_lines.png")
    }
    /// `<stem><suffix>`, for an export.
    pub fn with_suffix(&self, suffix: &str) -> PathBuf {
        self.named(suffix)
    }
}

/// Formats we write; others are written as PNG.
fn output_format(path: &Path) -> (ImageFormat, String) {
    let ext = path.extension().and_then(|e| e.to_str()).map(|e| e.to_ascii_lowercase()).unwrap_or_default();
    match ImageFormat::from_extension(&ext) {
        Some(f @ (ImageFormat::Png | ImageFormat::Jpeg | ImageFormat::Tiff | ImageFormat::WebP | ImageFormat::Bmp)) => (f, ext),
        _ => (ImageFormat::Png, "png".to_string()),
    }
}

/// The directory of a file, `.` for a bare name.
pub fn parent_or_dot(path: &Path) -> PathBuf {
    path.parent().map(Path::to_path_buf).filter(|p| !p.as_os_str().is_empty()).unwrap_or_else(|| PathBuf::from("."))
}

/// Plan the outputs of every input. Names are the input's stem; when two inputs would write the
/// same file, the later one gets `-2`, `-3`, … added to its stem.
pub fn plan(inputs: &[Input], output_dir: Option<&Path>) -> Vec<Planned> {
    let mut used: HashSet<PathBuf> = HashSet::new();
    inputs
        .iter()
        .map(|inp| {
            let dir = match output_dir {
                Some(d) => d.join(&inp.relative_dir),
                None => parent_or_dot(&inp.path),
            };
            let base = inp.path.file_stem().map_or_else(|| OsString::from("image"), |s| s.to_os_string());
            let (format, ext) = output_format(&inp.path);
            let mut stem = base.clone();
            let mut n = 1;
            while !used.insert(dir.join(&stem)) {
                n += 1;
                stem = base.clone();
                stem.push(format!("-{n}"));
            }
            Planned { input: inp.path.clone(), dir, stem, format, ext }
        })
        .collect()
}
