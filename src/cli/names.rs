//! Output names: where the outputs of each input go (`<stem>_corrected.<ext>`, `<stem>.json`, the
//! diagnostics and the exports), and in which format the corrected image is written.

use std::collections::HashSet;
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
    /// Stem of the output names (the input's stem, made unique).
    pub stem: String,
    /// Format of the corrected image.
    pub format: ImageFormat,
    /// Extension of the corrected image.
    pub ext: String,
}

impl Planned {
    /// `<stem>_corrected.<ext>`.
    pub fn corrected(&self) -> PathBuf {
        self.dir.join(format!("{}_corrected.{}", self.stem, self.ext))
    }
    /// `<stem>.json`.
    pub fn json(&self) -> PathBuf {
        self.dir.join(format!("{}.json", self.stem))
    }
    /// `<stem>_edges.png`.
    pub fn edges(&self) -> PathBuf {
        self.dir.join(format!("{}_edges.png", self.stem))
    }
    /// `<stem>_lines.png`.
    pub fn lines(&self) -> PathBuf {
        self.dir.join(format!("{}_lines.png", self.stem))
    }
    /// `<stem><suffix>`, for an export.
    pub fn with_suffix(&self, suffix: &str) -> PathBuf {
        self.dir.join(format!("{}{suffix}", self.stem))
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
            let base = inp.path.file_stem().map(|s| s.to_string_lossy().into_owned()).unwrap_or_else(|| "image".into());
            let (format, ext) = output_format(&inp.path);
            let mut stem = base.clone();
            let mut n = 1;
            while !used.insert(dir.join(&stem)) {
                n += 1;
                stem = format!("{base}-{n}");
            }
            Planned { input: inp.path.clone(), dir, stem, format, ext }
        })
        .collect()
}
