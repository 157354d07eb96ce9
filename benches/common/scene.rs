//! The scaling scene of the benches (`benches/pipeline.rs`'s `scaling` group and
//! `benches/pixel_scaling.sh`, through `examples/scaling_scene.rs`): a checkerboard of 24 cells
//! across the longer side, bent by a division model (p1 = 0.8, p2 = 0.1, the centre off the
//! image's), at any size.

use image::{DynamicImage, GrayImage, Luma};
use straighten::model::{DistortionModel, ModelKind};

/// The sizes of the scaling benches, in megapixels.
pub const MEGAPIXELS: [f64; 5] = [0.25, 1.0, 4.0, 12.0, 24.0];

/// Width and height of a 3:2 picture of about `mp` megapixels.
pub fn size(mp: f64) -> (u32, u32) {
    let w = (mp * 1e6 * 1.5).sqrt().round() as u32;
    (w, (f64::from(w) / 1.5).round() as u32)
}

/// The scene at `width`×`height`, grey.
pub fn scene(width: u32, height: u32) -> DynamicImage {
    let m = DistortionModel::from_normalized(ModelKind::Division, 0.8, 0.1, 0.52 * f64::from(width), 0.47 * f64::from(height), width, height);
    let cell = f64::from(width.max(height)) / 24.0;
    DynamicImage::ImageLuma8(GrayImage::from_fn(width, height, |x, y| {
        let (u, v) = m.undistort(f64::from(x), f64::from(y));
        let (i, j) = ((u / cell).floor() as i64, (v / cell).floor() as i64);
        Luma([if (i + j).rem_euclid(2) == 0 { 50 } else { 205 }])
    }))
}
