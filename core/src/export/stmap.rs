//! STMaps: 32-bit float EXR maps of source coordinates (Nuke's convention), exact.

use glam::DVec2;

use super::{ExportFile, ExportOptions, Exported, Residual};
use crate::correct::RemapPlan;
use crate::error::Result;
use crate::model::DistortionModel;

pub(super) fn stmap(model: &DistortionModel, width: u32, height: u32, opts: &ExportOptions) -> Result<Exported> {
    let plan = RemapPlan::new(model, width, height, &opts.correct)?;
    let (ow, oh) = plan.out_size;
    // Nuke's convention: s = (x + 0.5) / width, t = 1 − (y + 0.5) / height (origin bottom left).
    let st = |p: DVec2, w: u32, h: u32| [((p.x + 0.5) / f64::from(w)) as f32, (1.0 - (p.y + 0.5) / f64::from(h)) as f32];
    let mut undistort = image::Rgb32FImage::new(ow, oh);
    for (x, y, px) in undistort.enumerate_pixels_mut() {
        let s = plan.source(DVec2::new(f64::from(x), f64::from(y)));
        *px = match s {
            Some(p) => {
                let [a, b] = st(p, width, height);
                image::Rgb([a, b, 0.0])
            }
            None => image::Rgb([-1.0, -1.0, 0.0]),
        };
    }
    // Redistort: for each pixel of the original (distorted) frame, where it is in the corrected
    // image; -1 outside the model's image circle (a fisheye's black surround), where the model
    // is not defined.
    let mut redistort = image::Rgb32FImage::new(width, height);
    for (x, y, px) in redistort.enumerate_pixels_mut() {
        if !model.in_domain(f64::from(x), f64::from(y), 0.0) {
            *px = image::Rgb([-1.0, -1.0, 0.0]);
            continue;
        }
        let (ux, uy) = model.undistort(f64::from(x), f64::from(y));
        let out = plan.out_centre + (DVec2::new(ux, uy) - plan.centre) / plan.scale;
        let [a, b] = st(out, ow, oh);
        *px = image::Rgb([a, b, 0.0]);
    }
    let enc = |img: &image::Rgb32FImage| encode_exr(img);
    let framing = format!("{:?}", opts.correct.framing).to_lowercase();
    let file = |suffix: &str, bytes: Vec<u8>, what: String| ExportFile { suffix: suffix.into(), bytes, note: what, warning: None };
    Ok(Exported {
        files: vec![
            file(
                "_stmap_undistort.exr",
                enc(&undistort)?,
                format!("STMap undistort ({ow}x{oh}, {framing} framing), exact: the source (s, t) of every corrected pixel, -1 where there is none"),
            ),
            file(
                "_stmap_redistort.exr",
                enc(&redistort)?,
                format!(
                    "STMap redistort ({width}x{height}), exact: where every input pixel lands in the {ow}x{oh} corrected image{}",
                    if model.circle.is_some() { ", -1 outside the image circle" } else { "" }
                ),
            ),
        ],
        residual: Residual { max_px: 0.0, rms_px: 0.0, inverse_max_px: 0.0, inverse_rms_px: 0.0, exact: true },
        summary: "STMaps (undistort, redistort), exact".into(),
    })
}

/// A 32-bit float RGB EXR of `img`, the same bytes for the same pixels: RLE-compressed 64×64
/// tiles (what image's encoder writes, read by every EXR reader), compressed on several threads
/// but written in increasing order (image's encoder leaves the order unspecified, and the file
/// then holds the tiles in the order the threads finished them).
fn encode_exr(img: &image::Rgb32FImage) -> Result<Vec<u8>> {
    use exr::prelude::{Blocks, Compression, Encoding, Image, LineOrder, SpecificChannels, Vec2, WritableImage};
    let (w, h) = (img.width() as usize, img.height() as usize);
    let encoding = Encoding { compression: Compression::RLE, blocks: Blocks::Tiles(Vec2(64, 64)), line_order: LineOrder::Increasing };
    let channels = SpecificChannels::rgb(|p: Vec2<usize>| {
        let px = img.get_pixel(p.x() as u32, p.y() as u32);
        (px[0], px[1], px[2])
    });
    let mut v = Vec::new();
    Image::from_encoded_channels((w, h), encoding, channels)
        .write()
        .to_buffered(std::io::Cursor::new(&mut v))
        .map_err(|e| image::ImageError::Encoding(image::error::EncodingError::new(image::ImageFormat::OpenExr.into(), e)))?;
    Ok(v)
}
