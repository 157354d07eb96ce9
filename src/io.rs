//! Reading images robustly: every failure says what is wrong in words ("truncated PNG",
//! "not a JPEG file", "empty file"), the EXIF orientation is applied, and the ICC profile and
//! EXIF block are kept for the output.

use std::path::Path;

use image::{DynamicImage, ImageReader};

use crate::error::{Error, Result};

/// What an image carries besides its pixels, copied to the corrected image where the output
/// format can hold it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Metadata {
    /// ICC colour profile.
    pub icc: Option<Vec<u8>>,
    /// EXIF block, with its orientation reset to "no transform" (the pixels are upright).
    pub exif: Option<Vec<u8>>,
}

/// A decoded image.
#[derive(Clone, Debug)]
pub struct Decoded {
    /// Pixels, upright (the EXIF orientation applied).
    pub image: DynamicImage,
    /// ICC profile and EXIF block.
    pub metadata: Metadata,
}

fn decode_error(reason: impl Into<String>) -> Error {
    Error::Decode { reason: reason.into() }
}

/// Read and decode an image file. See [`decode_bytes`].
pub fn decode_file(path: &Path) -> Result<Decoded> {
    let meta = std::fs::metadata(path).map_err(|e| decode_error(io_reason(&e)))?;
    if meta.is_dir() {
        return Err(decode_error("is a directory"));
    }
    let bytes = std::fs::read(path).map_err(|e| decode_error(io_reason(&e)))?;
    let ext = path.extension().and_then(|e| e.to_str());
    decode_bytes(&bytes, ext)
}

/// Decode an image from memory. The format is found from the content; `extension` (without the
/// dot) is used for formats without a signature (TGA) and to say what a file pretended to be.
pub fn decode_bytes(bytes: &[u8], extension: Option<&str>) -> Result<Decoded> {
    if bytes.is_empty() {
        return Err(decode_error("empty file (0 bytes)"));
    }
    let mut reader = ImageReader::new(std::io::Cursor::new(bytes)).with_guessed_format().map_err(|e| decode_error(io_reason(&e)))?;
    if reader.format().is_none() {
        if let Some(ext) = extension {
            match image::ImageFormat::from_extension(ext) {
                Some(f @ image::ImageFormat::Tga) => reader.set_format(f),
                Some(_) => return Err(decode_error(format!("not a {} file (its content is not an image this program can read)", ext.to_uppercase()))),
                None => {}
            }
        }
    }
    let Some(format) = reader.format() else {
        return Err(decode_error("not an image this program can read (unrecognised format)"));
    };
    let name = format!("{format:?}").to_uppercase();
    if format == image::ImageFormat::Jpeg && !jpeg_is_complete(bytes) {
        return Err(decode_error("truncated JPEG (no end-of-image marker after the last scan)"));
    }
    let mut decoder = reader.into_decoder().map_err(|e| decode_error(image_reason(&name, &e)))?;
    let icc = image::ImageDecoder::icc_profile(&mut decoder).ok().flatten();
    let mut exif = image::ImageDecoder::exif_metadata(&mut decoder).ok().flatten();
    let orientation = exif.as_mut().and_then(|e| image::metadata::Orientation::remove_from_exif_chunk(e)).unwrap_or(image::metadata::Orientation::NoTransforms);
    let mut img = DynamicImage::from_decoder(decoder).map_err(|e| decode_error(image_reason(&name, &e)))?;
    img.apply_orientation(orientation);
    Ok(Decoded { image: img, metadata: Metadata { icc, exif } })
}

/// A JPEG ends its last scan (SOS, FF DA) with an end-of-image marker (FF D9); a file cut short
/// does not, although decoders fill the missing part with grey without complaint. (Entropy-coded
/// data never holds FF D9; an embedded thumbnail's markers come before the main scan.)
pub fn jpeg_is_complete(bytes: &[u8]) -> bool {
    let find_last = |m: [u8; 2]| bytes.windows(2).rposition(|w| w == m);
    match (find_last([0xFF, 0xDA]), find_last([0xFF, 0xD9])) {
        (Some(sos), Some(eoi)) => eoi > sos,
        (None, _) => true, // no scan at all: the decoder says what is wrong
        (Some(_), None) => false,
    }
}

/// A file error in words.
pub fn io_reason(e: &std::io::Error) -> String {
    match e.kind() {
        std::io::ErrorKind::NotFound => "no such file".into(),
        std::io::ErrorKind::PermissionDenied => "permission denied".into(),
        std::io::ErrorKind::IsADirectory => "is a directory".into(),
        _ => e.to_string(),
    }
}

fn image_reason(format: &str, e: &image::ImageError) -> String {
    use image::ImageError as E;
    let text = e.to_string();
    let truncated = matches!(e, E::IoError(io) if io.kind() == std::io::ErrorKind::UnexpectedEof)
        || ["end of file", "EOF", "unexpected end", "No more data", "fill whole buffer"].iter().any(|s| text.contains(s));
    if truncated {
        return format!("truncated {format} (unexpected end of file)");
    }
    match e {
        E::Unsupported(u) => format!("unsupported {format} ({u})"),
        E::Limits(l) => format!("image too large to decode ({l})"),
        E::Decoding(d) => format!("corrupt {format} ({d})"),
        _ => format!("cannot decode {format} ({text})"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn jpeg_completeness() {
        assert!(jpeg_is_complete(&[0xFF, 0xD8, 0xFF, 0xDA, 1, 2, 0xFF, 0x00, 0xFF, 0xD9]));
        assert!(!jpeg_is_complete(&[0xFF, 0xD8, 0xFF, 0xDA, 1, 2, 0xFF, 0x00]));
        // A thumbnail's end marker before the main scan does not count.
        assert!(!jpeg_is_complete(&[0xFF, 0xD8, 0xFF, 0xD9, 0xFF, 0xDA, 1, 2]));
        assert!(jpeg_is_complete(&[0xFF, 0xD8, 0xFF, 0xDA, 1, 0xFF, 0xD9, 0, 0, 0]));
    }

    #[test]
    fn failures_are_named() {
        let reason = |r: Result<Decoded>| match r {
            Err(Error::Decode { reason }) => reason,
            other => panic!("{other:?}"),
        };
        assert_eq!(reason(decode_bytes(b"", Some("png"))), "empty file (0 bytes)");
        assert!(reason(decode_bytes(b"hello", Some("png"))).starts_with("not a PNG file"));
        assert!(reason(decode_bytes(b"hello", None)).contains("unrecognised format"));
    }
}
