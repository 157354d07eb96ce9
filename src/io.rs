//! Reading images robustly: every failure says what is wrong in words ("truncated PNG",
//! "not a JPEG file", "empty file"), the orientation (EXIF, or a TIFF's own Orientation tag) is
//! applied, and the ICC profile, the EXIF block and the camera's make and model are kept for the
//! output.

use std::path::Path;

use image::{DynamicImage, ImageReader};

use crate::error::{Error, Result};

mod deflate;
mod fast_png;
mod jpeg_write;
mod png_write;
mod tiff_write;

/// Seeded inputs for the tests of the codecs.
#[cfg(test)]
mod testing {
    /// A small EXIF block: a little-endian TIFF header with one IFD entry, Orientation = 1.
    pub(crate) const EXIF_ORIENTATION_1: [u8; 26] =
        [0x49, 0x49, 0x2A, 0x00, 0x08, 0x00, 0x00, 0x00, 0x01, 0x00, 0x12, 0x01, 0x03, 0x00, 0x01, 0x00, 0x00, 0x00, 0x01, 0x00, 0x00, 0x00, 0, 0, 0, 0];

    /// SplitMix64: seeded, the same bytes on every machine.
    pub(crate) struct Rng(pub(crate) u64);

    impl Rng {
        pub(crate) fn next(&mut self) -> u64 {
            self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
            let mut z = self.0;
            z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
            z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
            z ^ (z >> 31)
        }

        pub(crate) fn below(&mut self, n: usize) -> usize {
            (self.next() % n as u64) as usize
        }
    }

    /// The Paeth predictor as PNG §9.4 writes it.
    pub(crate) fn paeth_as_specified(a: i32, b: i32, c: i32) -> i32 {
        let p = a + b - c;
        let (pa, pb, pc) = ((p - a).abs(), (p - b).abs(), (p - c).abs());
        if pa <= pb && pa <= pc {
            a
        } else if pb <= pc {
            b
        } else {
            c
        }
    }
}

/// What an image carries besides its pixels, copied to the corrected image where the output
/// format can hold it.
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct Metadata {
    /// ICC colour profile.
    pub icc: Option<Vec<u8>>,
    /// EXIF block, with its orientation reset to "no transform" (the pixels are upright).
    pub exif: Option<Vec<u8>>,
    /// The camera's maker (TIFF/EXIF tag Make, 271), from the EXIF block or a TIFF's own tags.
    pub make: Option<String>,
    /// The camera's model (tag Model, 272).
    pub model: Option<String>,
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

/// What is read of an image file before deciding whether it is an image.
const HEADER_BYTES: usize = 4096;

/// What a non-regular file is, in words.
fn kind_of(t: std::fs::FileType) -> &'static str {
    use std::os::unix::fs::FileTypeExt;
    if t.is_fifo() {
        "a FIFO"
    } else if t.is_socket() {
        "a socket"
    } else if t.is_block_device() || t.is_char_device() {
        "a device"
    } else {
        "not a file"
    }
}

/// One line: runs of white space (a decoder's message may hold newlines) become one space.
pub fn one_line(s: &str) -> String {
    s.split_whitespace().collect::<Vec<_>>().join(" ")
}

/// Open `path` for reading if it is a regular file of at most `max` bytes: a FIFO (which would
/// block), a device (which would never end: `/dev/zero`) or a socket is refused
/// ([`Error::NotRegular`]) without being opened, and a directory is a [`Error::Decode`] "is a
/// directory". Returns the file and its size.
fn open_regular(path: &Path) -> Result<(std::fs::File, u64)> {
    let meta = std::fs::metadata(path).map_err(|e| decode_error(io_reason(&e)))?;
    if meta.is_dir() {
        return Err(decode_error("is a directory"));
    }
    if !meta.is_file() {
        return Err(Error::NotRegular { kind: kind_of(meta.file_type()) });
    }
    let file = std::fs::File::open(path).map_err(|e| decode_error(io_reason(&e)))?;
    Ok((file, meta.len()))
}

/// Read and decode an image file, with the checks that keep a batch (or a server) moving: only
/// regular files are opened, the header is read first (a file that is no image is refused
/// without reading the rest), files over [`crate::limits::MAX_FILE_BYTES`] are refused
/// ([`Error::FileTooLarge`]), the decoded size is bounded ([`decode_bytes`]), and every reason is
/// one line (`truncated` when a JPEG ends in its header). The errors name no file: the caller
/// prefixes its name.
pub fn decode_file(path: &Path) -> Result<Decoded> {
    use std::io::Read;
    let (mut file, len) = open_regular(path)?;
    let ext = path.extension().and_then(|e| e.to_str());
    let mut head = Vec::with_capacity(HEADER_BYTES);
    (&mut file).take(HEADER_BYTES as u64).read_to_end(&mut head).map_err(|e| decode_error(io_reason(&e)))?;
    let tga = ext.is_some_and(|e| image::ImageFormat::from_extension(e) == Some(image::ImageFormat::Tga));
    if !head.is_empty() && image::guess_format(&head).is_err() && !tga {
        // Not an image: the decoder's reason for the header alone is the reason for the file.
        return match decode_bytes(&head, ext) {
            Err(Error::Decode { reason }) => Err(decode_error(one_line(&reason))),
            Err(e) => Err(e),
            Ok(_) => Err(decode_error("not an image this program can read")),
        };
    }
    let max = crate::limits::MAX_FILE_BYTES;
    if len > max {
        return Err(Error::FileTooLarge { bytes: len, max });
    }
    let mut bytes = head;
    // Room for the whole file at once (its length is known), not a doubling buffer's copies.
    bytes.reserve_exact((len as usize).saturating_sub(bytes.len()) + 1);
    // The file may grow while it is read: never past the bound.
    (&mut file).take(max + 1 - bytes.len() as u64).read_to_end(&mut bytes).map_err(|e| decode_error(io_reason(&e)))?;
    if bytes.len() as u64 > max {
        return Err(Error::FileTooLarge { bytes: bytes.len() as u64, max });
    }
    decode_bytes(&bytes, ext).map_err(|e| match e {
        Error::Decode { reason } => {
            let jpeg = bytes.starts_with(&[0xFF, 0xD8]);
            let has_scan = bytes.windows(2).any(|w| w == [0xFF, 0xDA]);
            if jpeg && !has_scan && !reason.starts_with("truncated") {
                decode_error("truncated JPEG (the file ends before the image data)")
            } else {
                decode_error(one_line(&reason))
            }
        }
        other => other,
    })
}

/// Read a text file (a model file, a list of files) of at most
/// [`crate::limits::MAX_TEXT_FILE_BYTES`]: only a regular file is opened, as by [`decode_file`];
/// a read error is an [`Error::Io`] naming the file; the text must be UTF-8.
pub fn read_text_file(path: &Path) -> Result<String> {
    use std::io::Read;
    let io = |source: std::io::Error| Error::Io { path: path.to_path_buf(), source };
    let meta = std::fs::metadata(path).map_err(io)?;
    // A directory gets the system's own error from the read below.
    if !meta.is_file() && !meta.is_dir() {
        return Err(Error::NotRegular { kind: kind_of(meta.file_type()) });
    }
    let max = crate::limits::MAX_TEXT_FILE_BYTES;
    if meta.len() > max {
        return Err(Error::FileTooLarge { bytes: meta.len(), max });
    }
    let mut bytes = Vec::new();
    std::fs::File::open(path).map_err(io)?.take(max + 1).read_to_end(&mut bytes).map_err(io)?;
    if bytes.len() as u64 > max {
        return Err(Error::FileTooLarge { bytes: bytes.len() as u64, max });
    }
    String::from_utf8(bytes).map_err(|_| io(std::io::Error::new(std::io::ErrorKind::InvalidData, "stream did not contain valid UTF-8")))
}

/// The JPEG of an 8-bit grey or RGB image at `quality` (1–100) with `metadata`'s ICC profile and
/// EXIF block, from this crate's own writer: baseline, YCbCr 4:4:4, the quantisation tables the
/// image crate's encoder writes at the same quality, Huffman tables made for the picture; several
/// times faster than the image crate's encoder and a few per cent smaller (benches/README.md,
/// stop 45). `None` for other images and sizes (a side over 65,535, which JPEG cannot hold), for
/// the image crate's encoder to write or refuse, and where memory cannot be reserved.
pub fn encode_jpeg(image: &DynamicImage, metadata: &Metadata, quality: u8) -> Option<Vec<u8>> {
    let channels = match image {
        DynamicImage::ImageLuma8(_) => 1,
        DynamicImage::ImageRgb8(_) => 3,
        _ => return None,
    };
    jpeg_write::encode(image.as_bytes(), image.width(), image.height(), channels, quality, metadata.icc.as_deref(), metadata.exif.as_deref())
}

/// The TIFF of an image with `metadata`'s ICC profile, Make and Model, and Orientation 1, from
/// this crate's own writer: lossless (the horizontal predictor and Deflate, each strip coded as
/// the PNG writer codes its blocks), 8-bit and 16-bit grey, RGB and RGBA as they are, grey with
/// alpha as RGBA and float images as 16-bit (the tiff crate's encoder, which this replaces, has
/// no grey-alpha type); 1 % smaller than that encoder's level 6 and several times faster
/// (benches/README.md, stop 45).
/// `None` for a file over 4 GiB (classic TIFF's offsets) and where memory cannot be reserved.
pub fn encode_tiff(image: &DynamicImage, metadata: &Metadata) -> Option<Vec<u8>> {
    use DynamicImage as D;
    let tags = tiff_write::Tags { icc: metadata.icc.as_deref(), make: metadata.make.as_deref(), model: metadata.model.as_deref() };
    let (w, h) = (image.width(), image.height());
    match image {
        D::ImageLuma8(b) => tiff_write::encode(b.as_raw(), w, h, 1, &tags),
        D::ImageRgb8(b) => tiff_write::encode(b.as_raw(), w, h, 3, &tags),
        D::ImageRgba8(b) => tiff_write::encode(b.as_raw(), w, h, 4, &tags),
        D::ImageLuma16(b) => tiff_write::encode(b.as_raw(), w, h, 1, &tags),
        D::ImageRgb16(b) => tiff_write::encode(b.as_raw(), w, h, 3, &tags),
        D::ImageRgba16(b) => tiff_write::encode(b.as_raw(), w, h, 4, &tags),
        D::ImageLumaA8(_) => tiff_write::encode(image.to_rgba8().as_raw(), w, h, 4, &tags),
        D::ImageLumaA16(_) | D::ImageRgba32F(_) => tiff_write::encode(image.to_rgba16().as_raw(), w, h, 4, &tags),
        _ => tiff_write::encode(image.to_rgb16().as_raw(), w, h, 3, &tags),
    }
}

/// The PNG of an 8- or 16-bit image (grey, grey-alpha, RGB or RGBA) with `metadata`'s ICC
/// profile and EXIF block, from this crate's own writer: every row Paeth filtered, compressed
/// with a Huffman code made for each block of rows (and runs of zeros), several times faster
/// than a general compressor and about as small on photographs (benches/README.md, stops 41 and
/// 45). `None` for other images (float), for the image crate's encoder to write, and where
/// memory cannot be reserved.
pub fn encode_png(image: &DynamicImage, metadata: &Metadata) -> Option<Vec<u8>> {
    use DynamicImage as D;
    let (channels, depth) = match image {
        D::ImageLuma8(_) => (1, 8),
        D::ImageLumaA8(_) => (2, 8),
        D::ImageRgb8(_) => (3, 8),
        D::ImageRgba8(_) => (4, 8),
        D::ImageLuma16(_) => (1, 16),
        D::ImageLumaA16(_) => (2, 16),
        D::ImageRgb16(_) => (3, 16),
        D::ImageRgba16(_) => (4, 16),
        _ => return None,
    };
    let (icc, exif) = (metadata.icc.as_deref(), metadata.exif.as_deref());
    if depth == 8 {
        return png_write::encode(image.as_bytes(), image.width(), image.height(), channels, 8, icc, exif);
    }
    // PNG's samples are big-endian.
    let native = image.as_bytes();
    let mut big = Vec::new();
    big.try_reserve_exact(native.len()).ok()?;
    big.extend(native.chunks_exact(2).flat_map(|b| u16::from_ne_bytes([b[0], b[1]]).to_be_bytes()));
    png_write::encode(&big, image.width(), image.height(), channels, 16, icc, exif)
}

/// The largest decoded image accepted, in bytes: 1 GiB, five times a 24-megapixel 16-bit RGBA
/// image. A file whose header claims more is refused before anything is allocated.
pub const MAX_DECODED_BYTES: u64 = 1 << 30;

/// Decode an image from memory. The format is found from the content; `extension` (without the
/// dot) is used for formats without a signature (TGA) and to say what a file pretended to be.
pub fn decode_bytes(bytes: &[u8], extension: Option<&str>) -> Result<Decoded> {
    if bytes.is_empty() {
        return Err(decode_error("empty file (0 bytes)"));
    }
    // The common PNG (8 bits, not interlaced), read faster: the same pixels and metadata. Anything
    // else, or anything wrong with it, is the general decoder's.
    if let Some(png) = fast_png::decode(bytes, MAX_DECODED_BYTES, crate::limits::MAX_PIXELS) {
        let mut exif = png.exif;
        let orientation = exif_orientation(&mut exif).unwrap_or(image::metadata::Orientation::NoTransforms);
        return Ok(upright(png.image, orientation, png.icc, exif, None));
    }
    decode_general(bytes, extension)
}

/// [`decode_bytes`] by the `image` crate's decoders, whatever the format.
fn decode_general(bytes: &[u8], extension: Option<&str>) -> Result<Decoded> {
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
    // Decoders allocate what the header claims: a corrupt or hostile header must not take the
    // process down (an allocation failure aborts), so the claim is checked first.
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(MAX_DECODED_BYTES);
    reader.limits(limits);
    let mut decoder = reader.into_decoder().map_err(|e| decode_error(image_reason(&name, &e)))?;
    let needed = image::ImageDecoder::total_bytes(&decoder);
    if needed > MAX_DECODED_BYTES {
        let (w, h) = image::ImageDecoder::dimensions(&decoder);
        return Err(decode_error(format!("image too large to decode ({w}x{h} {name} would take {needed} bytes; at most {MAX_DECODED_BYTES})")));
    }
    let (w, h) = image::ImageDecoder::dimensions(&decoder);
    let pixels = u64::from(w) * u64::from(h);
    if pixels > crate::limits::MAX_PIXELS {
        return Err(decode_error(format!("image too large to decode ({w}x{h} {name} has {pixels} pixels; at most {})", crate::limits::MAX_PIXELS)));
    }
    let tiff = format == image::ImageFormat::Tiff;
    // A TIFF's profile is read from its first directory here: the image crate's TIFF decoder
    // answers none once its limits are set (image 0.25.10 with tiff 0.11), so TIFF outputs lost
    // their input's profile.
    let icc = match image::ImageDecoder::icc_profile(&mut decoder).ok().flatten() {
        None if tiff => tiff_byte_tag(bytes, 34675, 7).or_else(|| tiff_byte_tag(bytes, 34675, 1)).map(<[u8]>::to_vec),
        icc => icc,
    };
    let mut exif = image::ImageDecoder::exif_metadata(&mut decoder).ok().flatten();
    let orientation = match exif_orientation(&mut exif) {
        Some(o) => o,
        // A TIFF holds its orientation as a tag of its own image directory, not in an EXIF block.
        None if tiff => image::ImageDecoder::orientation(&mut decoder).unwrap_or(image::metadata::Orientation::NoTransforms),
        None => image::metadata::Orientation::NoTransforms,
    };
    let img = DynamicImage::from_decoder(decoder).map_err(|e| decode_error(image_reason(&name, &e)))?;
    Ok(upright(img, orientation, icc, exif, tiff.then_some(bytes)))
}

/// The orientation of an EXIF block, taken out of it (reset to "no transform": the pixels are
/// made upright).
fn exif_orientation(exif: &mut Option<Vec<u8>>) -> Option<image::metadata::Orientation> {
    exif.as_mut().and_then(|e| image::metadata::Orientation::remove_from_exif_chunk(e))
}

/// The decoded pixels made upright, with the metadata kept for the output: Make and Model from the
/// first directory of the EXIF block, or of the TIFF file itself (`tiff_file`).
fn upright(mut image: DynamicImage, orientation: image::metadata::Orientation, icc: Option<Vec<u8>>, exif: Option<Vec<u8>>, tiff_file: Option<&[u8]>) -> Decoded {
    let tags = tiff_file.or(exif.as_deref());
    let make = tags.and_then(|t| tiff_ascii_tag(t, 271));
    let model = tags.and_then(|t| tiff_ascii_tag(t, 272));
    image.apply_orientation(orientation);
    Decoded { image, metadata: Metadata { icc, exif, make, model } }
}

/// An ASCII tag of the first image directory of a TIFF structure (a TIFF file or an EXIF
/// block), trimmed of its terminating NULs and spaces. `None` when absent or malformed.
pub fn tiff_ascii_tag(tiff: &[u8], tag: u16) -> Option<String> {
    let raw = tiff_byte_tag(tiff, tag, 2)?;
    let text = String::from_utf8_lossy(raw).trim_end_matches(['\0', ' ']).to_string();
    (!text.is_empty()).then_some(text)
}

/// The value of a tag of the first image directory of a TIFF structure whose type is `kind`, a
/// type of one-byte elements (1 BYTE, 2 ASCII, 7 UNDEFINED), as its bytes. `None` when absent, of
/// another type or malformed.
fn tiff_byte_tag(tiff: &[u8], tag: u16, kind: u16) -> Option<&[u8]> {
    let little = match tiff.get(0..4)? {
        [b'I', b'I', 42, 0] => true,
        [b'M', b'M', 0, 42] => false,
        _ => return None,
    };
    let u16_at = |at: usize| -> Option<u16> {
        let b: [u8; 2] = tiff.get(at..at + 2)?.try_into().ok()?;
        Some(if little { u16::from_le_bytes(b) } else { u16::from_be_bytes(b) })
    };
    let u32_at = |at: usize| -> Option<u32> {
        let b: [u8; 4] = tiff.get(at..at + 4)?.try_into().ok()?;
        Some(if little { u32::from_le_bytes(b) } else { u32::from_be_bytes(b) })
    };
    let ifd = u32_at(4)? as usize;
    let entries = u16_at(ifd)? as usize;
    for e in 0..entries {
        let at = ifd.checked_add(2 + 12 * e)?;
        if u16_at(at)? != tag {
            continue;
        }
        if u16_at(at + 2)? != kind {
            return None;
        }
        // `count` bytes, in the entry itself when at most 4.
        let count = u32_at(at + 4)? as usize;
        let start = if count <= 4 { at + 8 } else { u32_at(at + 8)? as usize };
        return tiff.get(start..start.checked_add(count)?);
    }
    None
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

    pub(super) fn crc32(bytes: &[u8]) -> u32 {
        let mut c = !0u32;
        for &b in bytes {
            c ^= u32::from(b);
            for _ in 0..8 {
                c = if c & 1 != 0 { 0xEDB8_8320 ^ (c >> 1) } else { c >> 1 };
            }
        }
        !c
    }

    #[test]
    fn a_header_claiming_a_gigantic_image_is_refused_before_allocating() {
        // Fuzzing found a mutated header that made the decoder allocate 98 GB and abort the
        // process. Small valid files, their size fields patched to 200000 x 150000.
        let small = DynamicImage::ImageRgb16(image::ImageBuffer::from_pixel(8, 6, image::Rgb([1000u16, 2000, 3000])));
        let encode = |f: image::ImageFormat| {
            let mut v = Vec::new();
            small.write_to(&mut std::io::Cursor::new(&mut v), f).unwrap();
            v
        };
        let (w, h) = (200_000u32, 150_000u32);
        // PNG: IHDR right after the signature, width and height big-endian, CRC recomputed.
        let mut png = encode(image::ImageFormat::Png);
        png[16..20].copy_from_slice(&w.to_be_bytes());
        png[20..24].copy_from_slice(&h.to_be_bytes());
        let crc = crc32(&png[12..29]);
        png[29..33].copy_from_slice(&crc.to_be_bytes());
        // TIFF: the ImageWidth (256) and ImageLength (257) entries of the first IFD, as LONGs.
        let mut tif = encode(image::ImageFormat::Tiff);
        assert_eq!(&tif[0..2], b"II");
        let ifd = u32::from_le_bytes(tif[4..8].try_into().unwrap()) as usize;
        let n = u16::from_le_bytes(tif[ifd..ifd + 2].try_into().unwrap()) as usize;
        let mut patched = 0;
        for e in 0..n {
            let at = ifd + 2 + 12 * e;
            let tag = u16::from_le_bytes(tif[at..at + 2].try_into().unwrap());
            let value = match tag {
                256 => w,
                257 => h,
                _ => continue,
            };
            tif[at + 2..at + 4].copy_from_slice(&4u16.to_le_bytes());
            tif[at + 4..at + 8].copy_from_slice(&1u32.to_le_bytes());
            tif[at + 8..at + 12].copy_from_slice(&value.to_le_bytes());
            patched += 1;
        }
        assert_eq!(patched, 2);
        // The PNG decoder believes the header: our check refuses it. The TIFF decoder notices
        // that the strips do not add up; either way a clean error, not an abort.
        match decode_bytes(&png, Some("png")) {
            Err(Error::Decode { reason }) => assert!(reason.contains("too large") && reason.contains("200000x150000"), "{reason}"),
            other => panic!("{other:?}"),
        }
        assert!(matches!(decode_bytes(&tif, Some("tif")), Err(Error::Decode { .. })));
    }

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
