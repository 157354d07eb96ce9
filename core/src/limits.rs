//! The safety limits: every size that a model, a parameter or a file decides is bounded where it
//! is allocated, with the library's own error, so that no caller (the CLI, the Python package, a
//! host application) can be made to allocate without bound. The CLI only turns these errors into
//! its messages.

use crate::error::{Error, Result};
use crate::model::DistortionModel;

/// The most pixels of an image that is estimated, corrected or decoded, and of a corrected output:
/// 160 megapixels, above the 151 MP (14204 × 10652) of the largest medium-format backs. Stage 1
/// needs about 20 bytes a pixel and a float correction 16, so an image at this bound takes about
/// 3 GiB: 2²⁸ (268 MP) aborted under an 8 GB address-space limit in the image crate's
/// conversions, which cannot fail softly.
pub const MAX_PIXELS: u64 = 160_000_000;

/// The largest undistorted radius (pixels) that the inverse table of a correction (Alg. 8) may
/// reach at the image's furthest corner: 2²² = 4,194,304, a thousand times the diagonal of a
/// 24-megapixel image; past it the table (one entry a pixel of radius) is no useful correction.
pub const MAX_CORRECTED_RADIUS: f64 = (1u64 << 22) as f64;

/// The largest image file read: 2 GiB (the decoded image is bounded too, by [`MAX_PIXELS`] and
/// `straighten::io::MAX_DECODED_BYTES`).
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// The largest text file read (a model file, a list of files): 16 MiB.
pub const MAX_TEXT_FILE_BYTES: u64 = 16 << 20;

/// Refuse an image (or an output) of `width` × `height` over [`MAX_PIXELS`].
pub fn check_pixels(width: u64, height: u64) -> Result<()> {
    let pixels = width.saturating_mul(height);
    if pixels > MAX_PIXELS {
        return Err(Error::ImageTooLarge { width, height, pixels, max: MAX_PIXELS });
    }
    Ok(())
}

/// Refuse a model whose correction of a `width` × `height` image would move the furthest point
/// of its domain past [`MAX_CORRECTED_RADIUS`] (or to a radius that is not finite): its inverse
/// table would be larger than any useful correction. Checked before anything is allocated.
pub fn check_correction(model: &DistortionModel, width: u32, height: u32) -> Result<()> {
    let radius = model.radial(model.r_max(width, height));
    if radius.is_finite() && radius.abs() <= MAX_CORRECTED_RADIUS {
        return Ok(());
    }
    Err(Error::CorrectionTooLarge { kind: model.kind.name(), k1: model.k1, k2: model.k2, width, height, radius, max: MAX_CORRECTED_RADIUS })
}

/// `n` copies of `value`, or [`Error::OutOfMemory`] where the allocator cannot give them (a
/// failed allocation would abort the process: under `ulimit -v`, or with other large images in
/// flight). For the large buffers whose size an image decides.
pub fn try_filled<T: Clone>(what: &'static str, n: usize, value: T) -> Result<Vec<T>> {
    let mut v = Vec::new();
    v.try_reserve_exact(n).map_err(|_| Error::OutOfMemory { what, bytes: (n as u64).saturating_mul(std::mem::size_of::<T>() as u64) })?;
    v.resize(n, value);
    Ok(v)
}
