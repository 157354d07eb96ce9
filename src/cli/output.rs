//! Encoding the corrected image in the input's format, with its metadata. (Output names are in
//! `names.rs`, atomic writes in `write.rs`.)

use image::{DynamicImage, ImageFormat};

/// The image in a colour type `format` can store: JPEG 8-bit without alpha, WebP and BMP 8-bit,
/// PNG and TIFF as they are (float images as 16-bit PNG).
fn storable(img: &DynamicImage, format: ImageFormat) -> DynamicImage {
    use DynamicImage as D;
    match format {
        ImageFormat::Jpeg => match img {
            D::ImageLuma8(_) | D::ImageRgb8(_) => img.clone(),
            D::ImageLuma16(_) | D::ImageLumaA8(_) | D::ImageLumaA16(_) => D::ImageLuma8(img.to_luma8()),
            _ => D::ImageRgb8(img.to_rgb8()),
        },
        ImageFormat::WebP | ImageFormat::Bmp => match img {
            D::ImageRgba16(_) | D::ImageLumaA16(_) | D::ImageLumaA8(_) | D::ImageRgba32F(_) => D::ImageRgba8(img.to_rgba8()),
            D::ImageLuma8(_) if format == ImageFormat::WebP => D::ImageRgb8(img.to_rgb8()),
            D::ImageLuma8(_) | D::ImageRgb8(_) | D::ImageRgba8(_) => img.clone(),
            _ => D::ImageRgb8(img.to_rgb8()),
        },
        _ => match img {
            D::ImageRgb32F(_) => D::ImageRgb16(img.to_rgb16()),
            D::ImageRgba32F(_) => D::ImageRgba16(img.to_rgba16()),
            _ => img.clone(),
        },
    }
}

/// Encode an image in `format` (JPEG at `quality`), with the ICC profile and EXIF block where
/// the format holds them (PNG, JPEG, WebP: both; TIFF: the profile).
pub fn encode(img: &DynamicImage, format: ImageFormat, quality: u8, meta: &straighten::io::Metadata) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let img = storable(img, format);
    let mut bytes = Vec::new();
    let (w, h, color) = (img.width(), img.height(), img.color().into());
    let data = img.as_bytes();
    let fail = |e: image::ImageError| format!("cannot encode the corrected image: {e}");
    macro_rules! with_meta {
        ($enc:expr, $icc:expr, $exif:expr) => {{
            let mut enc = $enc;
            if $icc {
                if let Some(p) = &meta.icc {
                    let _ = enc.set_icc_profile(p.clone());
                }
            }
            if $exif {
                if let Some(x) = &meta.exif {
                    let _ = enc.set_exif_metadata(x.clone());
                }
            }
            enc.write_image(data, w, h, color).map_err(fail)?;
        }};
    }
    match format {
        ImageFormat::Png => with_meta!(image::codecs::png::PngEncoder::new(&mut bytes), true, true),
        ImageFormat::Jpeg => with_meta!(image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality), true, true),
        ImageFormat::WebP => with_meta!(image::codecs::webp::WebPEncoder::new_lossless(&mut bytes), true, true),
        ImageFormat::Tiff => with_meta!(image::codecs::tiff::TiffEncoder::new(std::io::Cursor::new(&mut bytes)), true, false),
        other => img.write_to(&mut std::io::Cursor::new(&mut bytes), other).map_err(fail)?,
    }
    Ok(bytes)
}
