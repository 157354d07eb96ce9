//! The PNG writer of the common image: 8-bit grey, grey-alpha, RGB or RGBA, every row Paeth
//! filtered (what the image crate's encoder was set to write before: within 0.4 % of the
//! adaptive filter's size on photographs, benches/README.md, stop 30), the rows compressed by
//! [`super::deflate`] in blocks of about 256 KiB, one IDAT chunk each, with the ICC profile
//! (iCCP) and the EXIF block (eXIf) before them. Anything else (16-bit, float) is left to the
//! image crate's encoder.

use super::deflate::Deflater;

/// Filtered bytes per DEFLATE block (and IDAT chunk): each block gets its own Huffman code, so a
/// picture whose statistics change from top to bottom is coded closer to them (256 KiB blocks
/// gave the example 1.3 % fewer bytes than one block), and a block's bytes are read twice (counted, then coded) while they are in the cache.
const BLOCK_BYTES: usize = 256 * 1024;

/// Rows longer than this (in bytes) are left to the image crate's encoder: a block of one row
/// must fit an IDAT chunk (at most 2^31 − 1 bytes) even when stored.
const MAX_STRIDE: usize = 1 << 30;

const SIGNATURE: [u8; 8] = [137, 80, 78, 71, 13, 10, 26, 10];

/// The PNG of `data` (`height` rows of `width` pixels of `channels` samples, 1 … 4: grey,
/// grey-alpha, RGB, RGBA, of `depth` bits, 8 or 16: big-endian, as PNG stores them), with the ICC
/// profile and the EXIF block where given (and not empty); `None` where the image is outside what
/// this writer writes (another channel count or depth, a size the PNG format or this writer
/// cannot hold, `data` of the wrong length) or memory cannot be reserved.
pub(crate) fn encode(data: &[u8], width: u32, height: u32, channels: usize, depth: u8, icc: Option<&[u8]>, exif: Option<&[u8]>) -> Option<Vec<u8>> {
    let colour_type = match channels {
        1 => 0u8,
        2 => 4,
        3 => 2,
        4 => 6,
        _ => return None,
    };
    let bytes_per_pixel = match depth {
        8 => channels,
        16 => 2 * channels,
        _ => return None,
    };
    let limit = i32::MAX as u32;
    if width == 0 || height == 0 || width > limit || height > limit {
        return None;
    }
    let stride = (width as usize).checked_mul(bytes_per_pixel).filter(|&s| s <= MAX_STRIDE)?;
    let rows = height as usize;
    if stride.checked_mul(rows)? != data.len() {
        return None;
    }
    let rows_per_block = (BLOCK_BYTES / (stride + 1)).clamp(1, rows);
    let mut out = Vec::new();
    // Room for half the pixels' bytes (a photograph's PNG is well within it).
    out.try_reserve(data.len() / 2 + 4096).ok()?;
    let mut filtered = Vec::new();
    filtered.try_reserve_exact(rows_per_block * (stride + 1)).ok()?;
    filtered.resize(rows_per_block * (stride + 1), 0);
    let zero_row = vec![0u8; stride];

    out.extend_from_slice(&SIGNATURE);
    let mut header = [0u8; 13];
    header[..4].copy_from_slice(&width.to_be_bytes());
    header[4..8].copy_from_slice(&height.to_be_bytes());
    header[8] = depth;
    header[9] = colour_type;
    // Compression, filter and interlace methods 0 (deflate, adaptive filtering, none).
    chunk(&mut out, b"IHDR", |o| o.extend_from_slice(&header));
    // An empty profile or EXIF block is no chunk (as the png crate leaves them out).
    if let Some(profile) = icc.filter(|p| !p.is_empty()) {
        let mut compressor = libdeflater::Compressor::new(libdeflater::CompressionLvl::default());
        let mut z = vec![0u8; compressor.zlib_compress_bound(profile.len())];
        let n = compressor.zlib_compress(profile, &mut z).ok()?;
        // The profile's name, its terminator and compression method 0, then the zlib stream.
        chunk(&mut out, b"iCCP", |o| {
            o.extend_from_slice(b"ICC profile\0\0");
            o.extend_from_slice(&z[..n]);
        });
    }
    if let Some(block) = exif.filter(|x| !x.is_empty()) {
        chunk(&mut out, b"eXIf", |o| o.extend_from_slice(block));
    }
    let mut deflater: Option<Deflater> = None;
    let mut first = 0;
    while first < rows {
        let n = rows_per_block.min(rows - first);
        for (k, row) in filtered.chunks_exact_mut(stride + 1).take(n).enumerate() {
            let y = first + k;
            let prev = if y == 0 { &zero_row[..] } else { &data[(y - 1) * stride..y * stride] };
            row[0] = 4;
            paeth_filter(&data[y * stride..(y + 1) * stride], prev, bytes_per_pixel, &mut row[1..]);
        }
        let last = first + n == rows;
        chunk(&mut out, b"IDAT", |o| {
            let d = deflater.get_or_insert_with(|| Deflater::new(o));
            d.block(o, &filtered[..n * (stride + 1)], last);
        });
        first += n;
    }
    if let Some(d) = deflater {
        // The stream's last bits and its Adler-32 in a chunk of their own.
        chunk(&mut out, b"IDAT", |o| d.finish(o));
    }
    chunk(&mut out, b"IEND", |_| {});
    Some(out)
}

/// A chunk of type `kind` whose data `fill` appends to `out`: its length, type, data and CRC.
fn chunk(out: &mut Vec<u8>, kind: &[u8; 4], fill: impl FnOnce(&mut Vec<u8>)) {
    let start = out.len();
    out.extend_from_slice(&[0; 4]);
    out.extend_from_slice(kind);
    fill(out);
    let len = (out.len() - start - 8) as u32;
    out[start..start + 4].copy_from_slice(&len.to_be_bytes());
    let mut crc = libdeflater::Crc::new();
    crc.update(&out[start + 4..]);
    out.extend_from_slice(&crc.sum().to_be_bytes());
}

/// One row Paeth filtered (PNG §9.4: each byte less the predictor of its left, upper and
/// upper-left neighbours, `bpp` bytes a pixel) into `out`, with the reader's branch-free predictor
/// ([`super::fast_png::paeth`], tested there against the specification's on every input), so the
/// compiler vectorises it (with AVX2 where the CPU has it).
fn paeth_filter(row: &[u8], prev: &[u8], bpp: usize, out: &mut [u8]) {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx2") {
        #[target_feature(enable = "avx2")]
        fn wide(row: &[u8], prev: &[u8], bpp: usize, out: &mut [u8]) {
            paeth_filter_generic(row, prev, bpp, out);
        }
        // SAFETY: the CPU has AVX2, the feature the function is compiled with.
        return unsafe { wide(row, prev, bpp, out) };
    }
    paeth_filter_generic(row, prev, bpp, out);
}

#[inline(always)]
fn paeth_filter_generic(row: &[u8], prev: &[u8], bpp: usize, out: &mut [u8]) {
    let n = row.len().min(prev.len()).min(out.len());
    let bpp = bpp.min(n);
    // The first pixel: no left neighbours (a = c = 0), so the predictor is the byte above.
    for i in 0..bpp {
        out[i] = row[i].wrapping_sub(prev[i]);
    }
    let (left, up_left) = (&row[..n - bpp], &prev[..n - bpp]);
    let (here, up) = (&row[bpp..n], &prev[bpp..n]);
    for ((o, (&x, &b)), (&a, &c)) in out[bpp..n].iter_mut().zip(here.iter().zip(up)).zip(left.iter().zip(up_left)) {
        *o = x.wrapping_sub(super::fast_png::paeth(i32::from(a), i32::from(b), i32::from(c)) as u8);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::testing::Rng;

    /// Pixels of every kind a filter meets: noise, flat runs (the coder's zero runs), ramps and
    /// ramps with noise, row by row.
    fn pixels(rng: &mut Rng, stride: usize, height: usize) -> Vec<u8> {
        let mut v = Vec::with_capacity(stride * height);
        for y in 0..height {
            let kind = rng.below(4);
            let base = rng.next() as u8;
            for x in 0..stride {
                v.push(match kind {
                    0 => rng.next() as u8,
                    1 => base,
                    2 => base.wrapping_add((x * (y + 1)) as u8),
                    _ => base.wrapping_add(x as u8).wrapping_add(rng.below(5) as u8),
                });
            }
        }
        v
    }

    /// The image back through the image crate's decoder (the png crate, fdeflate's inflater).
    fn decoded(png: &[u8]) -> image::DynamicImage {
        image::load_from_memory_with_format(png, image::ImageFormat::Png).expect("the image crate reads the PNG")
    }

    #[test]
    fn every_kind_and_size_reads_back_as_written_in_both_decoders() {
        let mut rng = Rng(2026);
        // Sizes from one pixel to rows longer than a block, heights across several blocks.
        for (w, h) in [(1u32, 1u32), (1, 7), (7, 1), (3, 5), (64, 64), (257, 33), (1031, 300), (100_000, 3), (90, 3000)] {
            for channels in 1..=4usize {
                let data = pixels(&mut rng, w as usize * channels, h as usize);
                let png = encode(&data, w, h, channels, 8, None, None).expect("written");
                let img = decoded(&png);
                assert_eq!((img.width(), img.height(), usize::from(img.color().channel_count())), (w, h, channels));
                assert_eq!(img.as_bytes(), &data[..], "{w}x{h}x{channels}, image crate");
                // And through this crate's own reader (libdeflate), the fast path or not.
                let ours = crate::io::decode_bytes(&png, Some("png")).expect("read back");
                assert_eq!(ours.image.as_bytes(), &data[..], "{w}x{h}x{channels}, io::decode_bytes");
                // 16 bits: the same pixels' bytes as big-endian samples.
                if w * h <= 100_000 {
                    let wide = pixels(&mut rng, w as usize * channels * 2, h as usize);
                    let png = encode(&wide, w, h, channels, 16, None, None).expect("written");
                    let img = decoded(&png);
                    assert_eq!(img.color().bytes_per_pixel() as usize, 2 * channels, "{w}x{h}x{channels}, 16-bit");
                    let samples: Vec<u16> = wide.chunks_exact(2).map(|b| u16::from_be_bytes([b[0], b[1]])).collect();
                    let back: Vec<u16> = img.as_bytes().chunks_exact(2).map(|b| u16::from_ne_bytes([b[0], b[1]])).collect();
                    assert_eq!(back, samples, "{w}x{h}x{channels}, 16-bit");
                }
            }
        }
    }

    #[test]
    fn the_profile_and_the_exif_block_are_kept() {
        let mut rng = Rng(5);
        let data = pixels(&mut rng, 40 * 3, 30);
        let icc: Vec<u8> = (0..3000).map(|i| (i % 251) as u8).collect();
        let exif = crate::io::testing::EXIF_ORIENTATION_1.to_vec();
        let png = encode(&data, 40, 30, 3, 8, Some(&icc), Some(&exif)).expect("written");
        let mut decoder = image::codecs::png::PngDecoder::new(std::io::Cursor::new(&png)).expect("a PNG");
        use image::ImageDecoder;
        assert_eq!(decoder.icc_profile().expect("read"), Some(icc.clone()));
        assert_eq!(decoder.exif_metadata().expect("read"), Some(exif.clone()));
        let ours = crate::io::decode_bytes(&png, Some("png")).expect("read back");
        assert_eq!(ours.metadata.icc, Some(icc));
        assert_eq!(ours.image.as_bytes(), &data[..]);
        // An empty profile or block writes no chunk (libpng calls an empty iCCP too short).
        let bare = encode(&data, 40, 30, 3, 8, None, None).expect("written");
        assert_eq!(encode(&data, 40, 30, 3, 8, Some(&[]), Some(&[])).expect("written"), bare);
        assert!(!bare.windows(4).any(|w| w == b"iCCP" || w == b"eXIf"));
    }

    #[test]
    fn shapes_outside_the_writer_are_declined() {
        assert!(encode(&[0; 12], 2, 2, 3, 8, None, None).is_some());
        assert!(encode(&[0; 11], 2, 2, 3, 8, None, None).is_none());
        assert!(encode(&[0; 13], 2, 2, 3, 8, None, None).is_none());
        assert!(encode(&[0; 20], 2, 2, 5, 8, None, None).is_none());
        assert!(encode(&[0; 24], 2, 2, 3, 16, None, None).is_some());
        assert!(encode(&[0; 12], 2, 2, 3, 16, None, None).is_none());
        assert!(encode(&[0; 12], 2, 2, 3, 12, None, None).is_none());
        assert!(encode(&[], 0, 2, 3, 8, None, None).is_none());
        assert!(encode(&[], 2, 0, 3, 8, None, None).is_none());
        assert!(encode(&[0; 3], 1 << 31, 1, 3, 8, None, None).is_none());
    }

    #[test]
    fn photographs_compress_no_worse_than_the_image_crates_fast_setting() {
        // The example photograph: within 1 % of (in fact smaller than) the png crate's fdeflate
        // output, the setting this writer replaces.
        let img = image::open(concat!(env!("CARGO_MANIFEST_DIR"), "/examples/building.png")).expect("the example").to_rgb8();
        let (w, h) = img.dimensions();
        let ours = encode(img.as_raw(), w, h, 3, 8, None, None).expect("written");
        let mut theirs = Vec::new();
        use image::ImageEncoder;
        image::codecs::png::PngEncoder::new_with_quality(&mut theirs, image::codecs::png::CompressionType::Fast, image::codecs::png::FilterType::Paeth)
            .write_image(img.as_raw(), w, h, image::ExtendedColorType::Rgb8)
            .expect("encoded");
        assert!(ours.len() as f64 <= theirs.len() as f64 * 1.01, "{} against {}", ours.len(), theirs.len());
        assert_eq!(decoded(&ours).to_rgb8().as_raw(), img.as_raw());
    }
}
