//! The GPU half of the pipeline: the device context and one small struct per kernel, each built
//! once from a [`GpuContext`] and reused for every image.

pub mod context;
pub mod edges;
pub mod hough;
pub mod remap;

pub use context::{gpu_visible, BackendChoice, GpuContext};

/// The WGSL sources, included in one place so that one test can validate them all.
pub mod shaders {
    macro_rules! shader {
        ($file:literal) => {
            include_str!(concat!(env!("CARGO_MANIFEST_DIR"), "/shaders/", $file))
        };
    }
    /// Recursive Gaussian, rows and columns.
    pub const GAUSS: &str = shader!("gauss.wgsl");
    /// 3×3 gradient.
    pub const GRADIENT: &str = shader!("gradient.wgsl");
    /// Hough voting.
    pub const HOUGH_VOTE: &str = shader!("hough_vote.wgsl");
    /// Hough candidate cells.
    pub const HOUGH_PEAKS: &str = shader!("hough_peaks.wgsl");
    /// Inverse-table remap, the body (a template: see `gpu::remap::RemapKernels::source`).
    pub const REMAP: &str = shader!("remap.wgsl");
    /// Remap prelude for textures.
    pub const REMAP_TEXTURES: &str = shader!("remap_textures.wgsl");
    /// Remap prelude for packed images in storage buffers.
    pub const REMAP_BUFFERS: &str = shader!("remap_buffers.wgsl");

    /// Every shader by file name, the remap body with each prelude (textures instantiated for
    /// 8-bit images).
    pub fn all() -> Vec<(&'static str, String)> {
        let textures = super::remap::RemapKernels::source(wgpu::TextureFormat::Rgba8Uint, wgpu::TextureFormat::Rgba8Uint).unwrap_or_else(|_| REMAP.to_string());
        vec![
            ("gauss.wgsl", GAUSS.to_string()),
            ("gradient.wgsl", GRADIENT.to_string()),
            ("hough_vote.wgsl", HOUGH_VOTE.to_string()),
            ("hough_peaks.wgsl", HOUGH_PEAKS.to_string()),
            ("remap_textures.wgsl + remap.wgsl", textures),
            ("remap_buffers.wgsl + remap.wgsl", super::remap::RemapKernels::buffer_source()),
        ]
    }
}
