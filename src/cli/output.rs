//! Encoding the corrected image in the input's format, with its metadata. (Output names are in
//! `names.rs`, atomic writes in `write.rs`.)

use image::{DynamicImage, ImageFormat};
use std::path::{Path, PathBuf};

/// The image in a colour type `format` can store: JPEG 8-bit without alpha, WebP and BMP 8-bit,
/// PNG and TIFF as they are (float images as 16-bit PNG); borrowed where it needs no conversion.
fn storable(img: &DynamicImage, format: ImageFormat) -> std::borrow::Cow<'_, DynamicImage> {
    use std::borrow::Cow::{Borrowed, Owned};
    use DynamicImage as D;
    Owned(match format {
        ImageFormat::Jpeg => match img {
            D::ImageLuma8(_) | D::ImageRgb8(_) => return Borrowed(img),
            D::ImageLuma16(_) | D::ImageLumaA8(_) | D::ImageLumaA16(_) => D::ImageLuma8(img.to_luma8()),
            _ => D::ImageRgb8(img.to_rgb8()),
        },
        ImageFormat::WebP | ImageFormat::Bmp => match img {
            D::ImageRgba16(_) | D::ImageLumaA16(_) | D::ImageLumaA8(_) | D::ImageRgba32F(_) => D::ImageRgba8(img.to_rgba8()),
            D::ImageLuma8(_) if format == ImageFormat::WebP => D::ImageRgb8(img.to_rgb8()),
            D::ImageLuma8(_) | D::ImageRgb8(_) | D::ImageRgba8(_) => return Borrowed(img),
            _ => D::ImageRgb8(img.to_rgb8()),
        },
        _ => match img {
            D::ImageRgb32F(_) => D::ImageRgb16(img.to_rgb16()),
            D::ImageRgba32F(_) => D::ImageRgba16(img.to_rgba16()),
            _ => return Borrowed(img),
        },
    })
}

/// Encode an image in `format` (JPEG at `quality`), with the ICC profile and EXIF block where
/// the format holds them (PNG, JPEG, WebP: both; TIFF: the profile, Make, Model and
/// Orientation, compressed losslessly, see [`encode_tiff`]).
pub fn encode(img: &DynamicImage, format: ImageFormat, quality: u8, meta: &straighten::io::Metadata) -> Result<Vec<u8>, String> {
    use image::ImageEncoder;
    let img = storable(img, format);
    let (w, h, color) = (img.width(), img.height(), img.color().into());
    let data = img.as_bytes();
    // The encoders that write into `bytes` get room for half the pixels' bytes first (a
    // photograph's PNG, a JPEG well within it): fewer copies of a growing buffer; what is not
    // written is never touched. (The PNG writer and the TIFF encoder make their own.)
    let mut bytes = Vec::new();
    let room = data.len() / 2 + 4096;
    let fail = |e: image::ImageError| format!("cannot encode the corrected image: {e}");
    macro_rules! with_meta {
        ($enc:expr, $icc:expr, $exif:expr) => {{
            bytes.reserve(room);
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
        // 8- and 16-bit images by the library's own writer (Paeth rows, a Huffman code per block
        // of rows: at 8 bits 0.6–1.0× the png crate's time and a few per cent smaller,
        // benches/README.md, stop 41; at 16 bits 10–12 % smaller, stop 45). What it declines
        // (memory it cannot reserve) by the png crate: fdeflate's fast deflate after the Paeth
        // filter on every row (stop 30).
        ImageFormat::Png => match straighten::io::encode_png(&img, meta) {
            Some(png) => bytes = png,
            None => with_meta!(
                image::codecs::png::PngEncoder::new_with_quality(&mut bytes, image::codecs::png::CompressionType::Fast, image::codecs::png::FilterType::Paeth),
                true,
                true
            ),
        },
        // Grey and RGB by the library's own writer (several times the image crate's encoder's
        // speed, the same quantisation tables; benches/README.md, stop 45); what it declines (a
        // side over 65,535) by the image crate's, which says why it cannot.
        ImageFormat::Jpeg => match straighten::io::encode_jpeg(&img, meta, quality) {
            Some(jpeg) => bytes = jpeg,
            None => with_meta!(image::codecs::jpeg::JpegEncoder::new_with_quality(&mut bytes, quality), true, true),
        },
        ImageFormat::WebP => with_meta!(image::codecs::webp::WebPEncoder::new_lossless(&mut bytes), true, true),
        // The library's own writer (the predictor, and libdeflate at the tiff crate's level 6 on
        // every core: 1 % smaller and several times faster; benches/README.md, stop 45); the
        // tiff crate's encoder for what it declines (a file over 4 GiB).
        ImageFormat::Tiff => match straighten::io::encode_tiff(&img, meta) {
            Some(tiff) => bytes = tiff,
            None => bytes = encode_tiff(&img, meta)?,
        },
        other => {
            bytes.reserve(room);
            img.write_to(&mut std::io::Cursor::new(&mut bytes), other).map_err(fail)?
        }
    }
    Ok(bytes)
}

/// A TIFF, Deflate-compressed with the horizontal predictor (lossless), with the ICC profile, the
/// camera's Make and Model and Orientation 1 (the pixels are upright: the input's orientation was
/// applied). Grey with alpha is stored as RGBA (the TIFF writer has no grey-alpha type).
pub fn encode_tiff(img: &DynamicImage, meta: &straighten::io::Metadata) -> Result<Vec<u8>, String> {
    use tiff::encoder::{colortype, compression::DeflateLevel, Compression, Predictor, TiffEncoder};
    use tiff::tags::Tag;
    use DynamicImage as D;
    let fail = |e: tiff::TiffError| format!("cannot encode the corrected image as TIFF: {e}");
    let mut bytes = Vec::new();
    let mut enc = TiffEncoder::new(std::io::Cursor::new(&mut bytes))
        .map_err(fail)?
        .with_compression(Compression::Deflate(DeflateLevel::Balanced))
        .with_predictor(Predictor::Horizontal);
    macro_rules! write {
        ($ct:ty, $buf:expr) => {{
            let buf = $buf;
            let mut image = enc.new_image::<$ct>(img.width(), img.height()).map_err(fail)?;
            let dir = image.encoder();
            if let Some(p) = &meta.icc {
                dir.write_tag(Tag::IccProfile, p.as_slice()).map_err(fail)?;
            }
            if let Some(m) = &meta.make {
                dir.write_tag(Tag::Make, m.as_str()).map_err(fail)?;
            }
            if let Some(m) = &meta.model {
                dir.write_tag(Tag::Model, m.as_str()).map_err(fail)?;
            }
            dir.write_tag(Tag::Orientation, 1u16).map_err(fail)?;
            image.write_data(&buf).map_err(fail)?;
        }};
    }
    match img {
        D::ImageLuma8(b) => write!(colortype::Gray8, b.as_raw().clone()),
        D::ImageLuma16(b) => write!(colortype::Gray16, b.as_raw().clone()),
        D::ImageRgb8(b) => write!(colortype::RGB8, b.as_raw().clone()),
        D::ImageRgb16(b) => write!(colortype::RGB16, b.as_raw().clone()),
        D::ImageRgba8(b) => write!(colortype::RGBA8, b.as_raw().clone()),
        D::ImageRgba16(b) => write!(colortype::RGBA16, b.as_raw().clone()),
        D::ImageLumaA8(_) => write!(colortype::RGBA8, img.to_rgba8().into_raw()),
        D::ImageLumaA16(_) | D::ImageRgba32F(_) => write!(colortype::RGBA16, img.to_rgba16().into_raw()),
        _ => write!(colortype::RGB16, img.to_rgb16().into_raw()),
    }
    Ok(bytes)
}

/// The photo a model belongs to, as an absolute path for a Hugin project to name: `input` itself
/// when it is an image, or the `"input"` a model file records (relative to the working
/// directory, as it was written, or else to the model file's directory). `None` when it cannot
/// be found.
pub fn image_of(input: &Path) -> Option<String> {
    let is_json = input.extension().is_some_and(|e| e.eq_ignore_ascii_case("json"));
    let image = if is_json {
        let text = std::fs::read_to_string(input).ok()?;
        let value: serde_json::Value = serde_json::from_str(&text).ok()?;
        let named = PathBuf::from(value.get("input")?.as_str()?);
        let beside = input.parent().map(|d| d.join(named.file_name().unwrap_or_default()));
        [Some(named), beside].into_iter().flatten().find(|p| p.is_file())?
    } else {
        input.to_path_buf()
    };
    std::fs::canonicalize(image).ok().map(|p| p.display().to_string())
}
