//! Writes the benches' scaling scene (`benches/common/scene.rs`) at each size as PNG files, for
//! `benches/pixel_scaling.sh`: `scene_<MP>mp.png` (grey) for 0.25–24 megapixels and
//! `scene_24mp_rgb.png` (the largest as RGB).
//!
//!     cargo run --release --example scaling_scene -- DIR

#[path = "../benches/common/scene.rs"]
mod scene;

use std::path::PathBuf;
use std::process::ExitCode;

use image::DynamicImage;

fn main() -> ExitCode {
    let Some(dir) = std::env::args_os().nth(1).map(PathBuf::from) else {
        eprintln!("usage: scaling_scene DIR");
        return ExitCode::from(2);
    };
    let write = |img: &DynamicImage, name: String| -> Result<(), String> {
        let path = dir.join(name);
        img.save(&path).map_err(|e| format!("{}: {e}", path.display()))?;
        println!("{} {}x{}", path.display(), img.width(), img.height());
        Ok(())
    };
    for mp in scene::MEGAPIXELS {
        let (w, h) = scene::size(mp);
        let img = scene::scene(w, h);
        let mut written = write(&img, format!("scene_{mp}mp.png"));
        if written.is_ok() && mp == scene::MEGAPIXELS[scene::MEGAPIXELS.len() - 1] {
            written = write(&DynamicImage::ImageRgb8(img.to_rgb8()), format!("scene_{mp}mp_rgb.png"));
        }
        if let Err(e) = written {
            eprintln!("scaling_scene: {e}");
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
