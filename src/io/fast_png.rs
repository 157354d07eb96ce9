//! The common PNG, read faster: 8 bits a sample, grey, grey and alpha, RGB or RGBA, not
//! interlaced, without a transparency key or an animation. The `png` crate reads the chunks
//! before the image data (their CRCs, the header, the ICC profile, the EXIF block) as it does for
//! the general decoder; the IDAT chunks are checked here (their CRCs), inflated whole by
//! libdeflate, and unfiltered in place, each row moved to its place in the image first, four
//! Paeth rows at once where the CPU has AVX2.
//!
//! Why: on a server without a GPU, `apply` spends most of an image's CPU in its PNG codecs.
//! Inflating takes libdeflate 2.9 ms on the example against the `png` crate's inflater's 4.1 ms,
//! and the Paeth unfilter of three-byte pixels, which the `png` crate moves through a vector
//! register and the stack, takes half the time on general-purpose registers in the branch-free
//! form of the public-domain `stb_image` ([`paeth`]), and a third with four rows in a wavefront
//! ([`paeth_four_rows`]). The example decodes in 0.6 of the image crate's time.
//!
//! Anything else, and any file this reader finds wrong in any way (a bad CRC, a filter type over
//! 4, image data that does not inflate to the image exactly or whose Adler-32 is wrong, chunks
//! before the image data over a memory budget, a header claiming more pixels than its data can
//! inflate to), is left to the general decoder ([`decode`] returns `None`), which reads it, or
//! says what is wrong, exactly as it did before this reader existed: the pixels and the metadata
//! of every file are the general decoder's (tested on seeded random images of every filter, and
//! on every cut and corrupted copy of one). One difference, on crafted files only: a zlib stream
//! that breaks RFC 1951 in ways libdeflate tolerates (more code lengths than symbols, all zero; a
//! code of one codeword; length symbols 286–287 or distance symbols 30–31 in a fixed block), with
//! a correct Adler-32, is read as libdeflate reads it, where the general decoder (and zlib)
//! refuse it. No encoder writes such streams, and a damaged file's Adler-32 is wrong: this reader
//! refuses more damaged files than the general decoder, which does not check it.

use std::borrow::Cow;

use image::{DynamicImage, ImageBuffer};
use png::{chunk, BitDepth, ColorType, Decoded as Event, StreamingDecoder};

/// What [`decode`] reads: the pixels, and the metadata the general decoder reads from the chunks
/// before the image data.
pub(super) struct Png {
    pub image: DynamicImage,
    pub icc: Option<Vec<u8>>,
    pub exif: Option<Vec<u8>>,
}

/// The PNG signature.
const SIGNATURE: [u8; 8] = [137, 80, 78, 71, 13, 10, 26, 10];

/// The largest compressed ICC profile read here: the `png` crate's chunk reader, used here without
/// the general decoder's allocation limit, inflates it whole, and 64 KiB inflate to at most about
/// 66 MB. A camera's profile is a few kilobytes.
const MAX_COMPRESSED_PROFILE: u32 = 64 * 1024;

/// The most bytes of chunks before the image data read here (the chunk reader holds each whole,
/// and text chunks are kept): the general decoder's limit is 1 GiB in all.
const MAX_BEFORE_IMAGE: u64 = 64 << 20;

/// Deflate's largest expansion, 1032 to 1 (a 258-byte match a 2-bit code): a header whose image
/// cannot come out of its data is declined before its buffer is made.
const MAX_INFLATION: u64 = 1032;

/// Decode `bytes` if it is a PNG of the common kind (see the module), within `max_bytes` of
/// pixels and `max_pixels`; `None` for anything else, to be read by the general decoder.
pub(super) fn decode(bytes: &[u8], max_bytes: u64, max_pixels: u64) -> Option<Png> {
    if !bytes.starts_with(&SIGNATURE) {
        return None;
    }
    // The general decoder's options: text chunks read, the ICC profile read, CRCs checked.
    let mut options = png::DecodeOptions::default();
    options.set_ignore_text_chunk(false);
    let mut decoder = StreamingDecoder::new_with_options(options);
    let mut input = bytes;
    // The chunks up to the first IDAT, whose length and type the reader has just read.
    let mut before = 0u64;
    let first = loop {
        let (used, event) = decoder.update(input, None).ok()?;
        input = &input[used..];
        match event {
            Event::ChunkBegin(length, chunk::IDAT) => break length,
            Event::ChunkBegin(length, kind) => {
                before += u64::from(length);
                if before > MAX_BEFORE_IMAGE || (kind == chunk::iCCP && length > MAX_COMPRESSED_PROFILE) {
                    return None;
                }
            }
            Event::ChunkComplete(chunk::IEND) => return None,
            _ if input.is_empty() => return None,
            _ => {}
        }
    };
    let info = decoder.info()?;
    if info.interlaced || info.bit_depth != BitDepth::Eight || info.trns.is_some() || info.animation_control.is_some() {
        return None;
    }
    let channels = match info.color_type {
        ColorType::Grayscale => 1,
        ColorType::GrayscaleAlpha => 2,
        ColorType::Rgb => 3,
        ColorType::Rgba => 4,
        ColorType::Indexed => return None,
    };
    let (width, height) = (info.width, info.height);
    let pixels = u64::from(width) * u64::from(height);
    if pixels == 0 || pixels > max_pixels || pixels * channels as u64 > max_bytes {
        return None;
    }
    let icc = info.icc_profile.as_ref().map(|p| p.to_vec());
    let exif = info.exif_metadata.as_ref().map(|e| e.to_vec());
    let compressed = image_data(input, first)?;
    let stride = usize::try_from(width).ok()? * channels;
    let rows = usize::try_from(height).ok()?;
    if (rows * (stride + 1)) as u64 > compressed.len() as u64 * MAX_INFLATION {
        return None;
    }
    // The filtered rows, each a filter type and `stride` bytes, exactly (where the memory cannot
    // be had, the general decoder says so).
    let mut data = Vec::new();
    data.try_reserve_exact(rows * (stride + 1)).ok()?;
    data.resize(rows * (stride + 1), 0u8);
    let inflated = libdeflater::Decompressor::new().zlib_decompress(&compressed, &mut data).ok()?;
    if inflated != data.len() {
        return None;
    }
    let unfiltered = match channels {
        1 => unfilter_rows::<1>(&mut data, stride),
        2 => unfilter_rows::<2>(&mut data, stride),
        3 => unfilter_rows::<3>(&mut data, stride),
        _ => unfilter_rows::<4>(&mut data, stride),
    };
    if !unfiltered {
        return None;
    }
    data.truncate(rows * stride);
    let image = match channels {
        1 => DynamicImage::ImageLuma8(ImageBuffer::from_raw(width, height, data)?),
        2 => DynamicImage::ImageLumaA8(ImageBuffer::from_raw(width, height, data)?),
        3 => DynamicImage::ImageRgb8(ImageBuffer::from_raw(width, height, data)?),
        _ => DynamicImage::ImageRgba8(ImageBuffer::from_raw(width, height, data)?),
    };
    Some(Png { image, icc, exif })
}

/// The zlib stream of the run of IDAT chunks whose first holds `first` bytes and starts `input`
/// (its length and type read), each chunk's CRC checked; `None` if one is wrong, or if the file
/// ends before the length and type of the chunk after the run (the general decoder reads them to
/// know that the run has ended). Borrowed when the run is one chunk.
fn image_data(input: &[u8], first: u32) -> Option<Cow<'_, [u8]>> {
    let mut data: Cow<'_, [u8]> = Cow::Borrowed(&[]);
    let (mut at, mut length) = (0usize, first as usize);
    loop {
        // A chunk's length is below 2^31 (PNG spec. 5.3): longer is declined.
        if length > i32::MAX as usize {
            return None;
        }
        let payload = input.get(at..at.checked_add(length)?)?;
        let stored = u32::from_be_bytes(input.get(at + length..at + length + 4)?.try_into().ok()?);
        let mut crc = libdeflater::Crc::new();
        crc.update(b"IDAT");
        crc.update(payload);
        if crc.sum() != stored {
            return None;
        }
        if at == 0 {
            data = Cow::Borrowed(payload);
        } else {
            let joined = data.to_mut();
            joined.try_reserve(payload.len()).ok()?;
            joined.extend_from_slice(payload);
        }
        at += length + 4;
        let next = input.get(at..at + 8)?;
        if next[4..] != *b"IDAT" {
            return Some(data);
        }
        length = u32::from_be_bytes(next[..4].try_into().ok()?) as usize;
        at += 8;
    }
}

/// Unfilter the `stride + 1`-byte filtered rows of `data` in place, each moved to its place in
/// the image (`stride` bytes a row, from the front) and then unfiltered against the row above it:
/// false for a filter type over 4. Four Paeth rows in a row go together where the CPU has AVX2
/// ([`paeth_four_rows`]).
fn unfilter_rows<const BPP: usize>(data: &mut [u8], stride: usize) -> bool {
    let zero = vec![0u8; stride];
    let rows = data.len() / (stride + 1);
    #[cfg(target_arch = "x86_64")]
    let four = stride / BPP >= PAETH_FOUR_MIN_WIDTH && has_avx2();
    let filter_of = |data: &[u8], r: usize| data[r * (stride + 1)];
    let mut y = 0;
    while y < rows {
        #[cfg(target_arch = "x86_64")]
        if four && y + 4 <= rows && (y..y + 4).all(|r| filter_of(data, r) == 4) {
            for r in y..y + 4 {
                data.copy_within(r * (stride + 1) + 1..(r + 1) * (stride + 1), r * stride);
            }
            let (done, rest) = data.split_at_mut(y * stride);
            let above = if y == 0 { &zero[..] } else { &done[(y - 1) * stride..] };
            // SAFETY: the CPU has AVX2 (`four`).
            unsafe { paeth_four_rows::<BPP>(above, &mut rest[..4 * stride], stride) };
            y += 4;
            continue;
        }
        let filter = filter_of(data, y);
        data.copy_within(y * (stride + 1) + 1..(y + 1) * (stride + 1), y * stride);
        let (done, rest) = data.split_at_mut(y * stride);
        let above = if y == 0 { &zero[..] } else { &done[(y - 1) * stride..] };
        if !unfilter::<BPP>(filter, above, &mut rest[..stride]) {
            return false;
        }
        y += 1;
    }
    true
}

/// Whether the CPU has AVX2 (always false off x86-64).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
fn has_avx2() -> bool {
    #[cfg(target_arch = "x86_64")]
    return std::arch::is_x86_feature_detected!("avx2");
    #[cfg(not(target_arch = "x86_64"))]
    false
}

/// The narrowest row [`paeth_four_rows`] is used for (its first and last three steps are partial).
#[cfg_attr(not(target_arch = "x86_64"), allow(dead_code))]
const PAETH_FOUR_MIN_WIDTH: usize = 5;

/// Paeth-unfilter four consecutive rows in place (`rows`: 4 × `stride` bytes, pixels of `BPP` = 1
/// to 4 bytes; `above`: the unfiltered row above them) in a wavefront: row r is `r` pixels behind
/// row r − 1, so that a pixel's above and above-left neighbours are the outputs of the row above
/// one step earlier. The four rows' pixels travel as four groups of four 16-bit lanes of one
/// vector, the predictor as in [`paeth`]: one chain of dependent vector operations a step for four
/// pixels where one row is a chain a pixel (a vector operation takes two cycles on some cores, so
/// the channels of one pixel in a vector are slower than on general registers). The same bytes as
/// [`unfilter`] row by row (tested).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
unsafe fn paeth_four_rows<const BPP: usize>(above: &[u8], rows: &mut [u8], stride: usize) {
    use std::arch::x86_64::*;
    let width = stride / BPP;
    // One pixel zero-extended into four bytes.
    let pixel = |bytes: &[u8], at: usize| -> i32 {
        let mut v = 0u32;
        for (k, &b) in bytes[at..at + BPP].iter().enumerate() {
            v |= u32::from(b) << (8 * k);
        }
        v as i32
    };
    // Four bytes from `at` (one bounds check, one load).
    let word = |bytes: &[u8], at: usize| -> i32 {
        let four: &[u8; 4] = bytes[at..at + 4].first_chunk().unwrap_or(&[0; 4]);
        i32::from_le_bytes(*four)
    };
    let mut state = (_mm256_setzero_si256(), _mm256_setzero_si256());
    // Step t: row r at pixel t − r. The steady steps (every row started, and four bytes from
    // each row's pixel within the row) read four bytes a pixel (past a pixel of fewer, the next
    // pixel's, in lanes that are never stored), and store every row's pixel; the others read and
    // store only whole pixels of the rows at a pixel.
    let steady = 3..(stride.saturating_sub(4) / BPP + 1).max(3);
    let at = |t: usize, r: usize| (t >= r && t - r < width).then(|| r * stride + (t - r) * BPP);
    for t in (0..steady.start).chain(steady.end..width + 3) {
        let x = _mm_set_epi32(at(t, 3).map_or(0, |o| pixel(rows, o)), at(t, 2).map_or(0, |o| pixel(rows, o)), at(t, 1).map_or(0, |o| pixel(rows, o)), at(t, 0).map_or(0, |o| pixel(rows, o)));
        let b0 = if t < width { pixel(above, t * BPP) } else { 0 };
        let lanes = paeth_four_step(x, b0, &mut state);
        for (r, lane) in lanes.iter().enumerate() {
            if let Some(o) = at(t, r) {
                rows[o..o + BPP].copy_from_slice(&lane.to_le_bytes()[..BPP]);
            }
        }
        if t + 1 == steady.start {
            for t in steady.clone() {
                let o = [t * BPP, stride + (t - 1) * BPP, 2 * stride + (t - 2) * BPP, 3 * stride + (t - 3) * BPP];
                let x = _mm_set_epi32(word(rows, o[3]), word(rows, o[2]), word(rows, o[1]), word(rows, o[0]));
                let lanes = paeth_four_step(x, word(above, t * BPP), &mut state);
                for (&o, lane) in o.iter().zip(&lanes) {
                    rows[o..o + BPP].copy_from_slice(&lane.to_le_bytes()[..BPP]);
                }
            }
        }
    }
}

/// One step of [`paeth_four_rows`]: `x` the four rows' filtered pixels (four bytes each), `b0`
/// the pixel above row 0's; `state` the outputs and the above neighbours of the step before.
/// Returns the four rows' unfiltered pixels, four bytes each.
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx2")]
#[inline]
unsafe fn paeth_four_step(x: std::arch::x86_64::__m128i, b0: i32, state: &mut (std::arch::x86_64::__m256i, std::arch::x86_64::__m256i)) -> [i32; 4] {
    use std::arch::x86_64::*;
    let (out, c) = *state;
    let x = _mm256_cvtepu8_epi16(x);
    let b0 = _mm256_cvtepu8_epi16(_mm_cvtsi32_si128(b0));
    // b: row 0's from the row above, rows 1–3 the outputs of rows 0–2 at the step before.
    let b = _mm256_blend_epi32::<0b0000_0011>(_mm256_permute4x64_epi64::<0b10_01_00_00>(out), b0);
    let a = out;
    let threshold = _mm256_sub_epi16(_mm256_add_epi16(c, _mm256_add_epi16(c, c)), _mm256_add_epi16(a, b));
    let (lo, hi) = (_mm256_min_epi16(a, b), _mm256_max_epi16(a, b));
    let nearer = _mm256_blendv_epi8(lo, c, _mm256_cmpgt_epi16(hi, threshold));
    let predicted = _mm256_blendv_epi8(hi, nearer, _mm256_cmpgt_epi16(threshold, lo));
    // A row not started yet stays zeros (its left and above-left neighbours when it starts): its
    // bytes read are zeros, and so are its neighbours.
    let out = _mm256_and_si256(_mm256_add_epi16(x, predicted), _mm256_set1_epi16(0xff));
    *state = (out, b);
    let bytes = _mm256_packus_epi16(out, out);
    [_mm256_extract_epi32::<0>(bytes), _mm256_extract_epi32::<1>(bytes), _mm256_extract_epi32::<4>(bytes), _mm256_extract_epi32::<5>(bytes)]
}

/// The PNG predictor of filter type 4 (PNG spec. 9.4): of `a` (left), `b` (above) and `c` (above
/// left), the one nearest `a + b - c`, ties to `a`, then `b`. In `stb_image`'s branch-free form
/// (public domain), equal to the specification's on every input (tested on all 2^24). The
/// writer's filter (`png_write`) predicts with it too.
#[inline(always)]
pub(super) fn paeth(a: i32, b: i32, c: i32) -> i32 {
    let threshold = 3 * c - (a + b);
    let (lo, hi) = (a.min(b), a.max(b));
    let nearer = if hi <= threshold { lo } else { c };
    if threshold <= lo {
        hi
    } else {
        nearer
    }
}

/// Unfilter one row in place (PNG spec. 9.2): `row` holds the filtered bytes, `above` the
/// unfiltered row above (zeros for the first). False for a filter type over 4. Each byte depends
/// on the one `BPP` before it: the `BPP` channels are carried in separate registers, so that their
/// chains run side by side.
fn unfilter<const BPP: usize>(filter: u8, above: &[u8], row: &mut [u8]) -> bool {
    let pixels = row.chunks_exact_mut(BPP).zip(above.chunks_exact(BPP));
    match filter {
        0 => {}
        1 => {
            let mut a = [0u8; BPP];
            for (x, _) in pixels {
                for k in 0..BPP {
                    a[k] = x[k].wrapping_add(a[k]);
                    x[k] = a[k];
                }
            }
        }
        2 => {
            for (x, &b) in row.iter_mut().zip(above) {
                *x = x.wrapping_add(b);
            }
        }
        3 => {
            let mut a = [0u8; BPP];
            for (x, b) in pixels {
                for k in 0..BPP {
                    a[k] = x[k].wrapping_add(((u16::from(a[k]) + u16::from(b[k])) >> 1) as u8);
                    x[k] = a[k];
                }
            }
        }
        4 => {
            let (mut a, mut c) = ([0i32; BPP], [0i32; BPP]);
            for (x, b) in pixels {
                for k in 0..BPP {
                    let b = i32::from(b[k]);
                    a[k] = (i32::from(x[k]) + paeth(a[k], b, c[k])) & 0xff;
                    x[k] = a[k] as u8;
                    c[k] = b;
                }
            }
        }
        _ => return false,
    }
    true
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::io::{decode_bytes, decode_general, tests::crc32, Decoded, MAX_DECODED_BYTES};
    use crate::limits::MAX_PIXELS;
    use std::io::Write;

    use crate::io::testing::paeth_as_specified;

    #[test]
    fn the_branch_free_predictor_is_the_specified_one_on_every_input() {
        for a in 0..256 {
            for b in 0..256 {
                for c in 0..256 {
                    assert_eq!(paeth(a, b, c), paeth_as_specified(a, b, c), "a {a} b {b} c {c}");
                }
            }
        }
    }

    use crate::io::testing::Rng;

    /// Pixels that take every branch of every predictor: rows of noise, of flat runs, of ramps
    /// (up and down, every channel its own) and of ramps with noise.
    fn pixels(rng: &mut Rng, stride: usize, height: usize) -> Vec<u8> {
        let mut v = Vec::with_capacity(stride * height);
        for y in 0..height {
            let kind = rng.below(4);
            let level = rng.below(256);
            for i in 0..stride {
                let ramp = (level + i * (1 + y % 3)) as u8;
                v.push(match kind {
                    0 => rng.next() as u8,
                    1 => level as u8,
                    2 => ramp,
                    _ => ramp.wrapping_add((rng.next() % 9) as u8),
                });
            }
        }
        v
    }

    /// A PNG written by the `png` crate: `filter`, IDAT chunks of `chunk` bytes, and whatever
    /// `info` adds (metadata, depth, interlacing flag).
    fn png_file(info: png::Info<'static>, filter: png::Filter, chunk: usize, data: &[u8]) -> Vec<u8> {
        let mut out = Vec::new();
        let mut encoder = png::Encoder::with_info(&mut out, info).unwrap();
        encoder.set_filter(filter);
        let mut writer = encoder.write_header().unwrap();
        let mut stream = writer.stream_writer_with_size(chunk).unwrap();
        stream.write_all(data).unwrap();
        stream.finish().unwrap();
        writer.finish().unwrap();
        out
    }

    fn info(width: u32, height: u32, color: ColorType) -> png::Info<'static> {
        let mut info = png::Info::with_size(width, height);
        info.color_type = color;
        info.bit_depth = BitDepth::Eight;
        info
    }

    const COLOURS: [(ColorType, usize); 4] = [(ColorType::Grayscale, 1), (ColorType::GrayscaleAlpha, 2), (ColorType::Rgb, 3), (ColorType::Rgba, 4)];

    /// The same outcome from `decode_bytes` as from the general decoder alone: the same pixels and
    /// metadata, or the same error.
    fn assert_same_outcome(bytes: &[u8], what: &str) {
        match (decode_bytes(bytes, Some("png")), decode_general(bytes, Some("png"))) {
            (Ok(Decoded { image: a, metadata: ma }), Ok(Decoded { image: b, metadata: mb })) => {
                assert!(a == b, "{what}: pixels differ");
                assert_eq!(ma, mb, "{what}: metadata differ");
            }
            (Err(a), Err(b)) => assert_eq!(a.to_string(), b.to_string(), "{what}"),
            (a, b) => panic!("{what}: {:?} against the general decoder's {:?}", a.map(|d| d.image.dimensions()), b.map(|d| d.image.dimensions())),
        }
    }

    use image::GenericImageView;

    #[test]
    fn every_filter_of_every_kind_gives_the_general_decoders_pixels() {
        let mut rng = Rng(0x5EED_F11E);
        let filters = [png::Filter::NoFilter, png::Filter::Sub, png::Filter::Up, png::Filter::Avg, png::Filter::Paeth, png::Filter::Adaptive, png::Filter::MinEntropy];
        // Sizes from one pixel to a 1200-pixel row; IDAT chunks of 1 byte (one zlib stream over
        // thousands of chunks) to all in one (the stream borrowed from the file).
        let sizes = [(1, 1, 1), (1, 9, 5), (2, 3, 4096), (5, 4, 7), (17, 11, 1), (64, 3, 64), (301, 203, 4096), (1200, 7, 1 << 20)];
        let mut read = 0;
        for (color, bpp) in COLOURS {
            for filter in filters {
                for (w, h, chunk) in sizes {
                    let data = pixels(&mut rng, w * bpp, h);
                    let bytes = png_file(info(w as u32, h as u32, color), filter, chunk, &data);
                    let what = format!("{color:?} {filter:?} {w}x{h} in IDATs of {chunk}");
                    let fast = decode(&bytes, MAX_DECODED_BYTES, MAX_PIXELS).unwrap_or_else(|| panic!("{what}: not read here"));
                    let general = decode_general(&bytes, Some("png")).unwrap();
                    assert!(fast.image == general.image, "{what}: pixels differ");
                    assert_eq!(fast.image.as_bytes(), &data[..], "{what}: not the pixels written");
                    assert_same_outcome(&bytes, &what);
                    read += 1;
                }
            }
        }
        assert_eq!(read, 4 * 7 * 8);
    }

    /// Four Paeth rows at once give the bytes of the rows one by one: pixels of one to four
    /// bytes, the narrowest rows taken and wider ones, random filters (groups of four between
    /// other rows and leftovers), random bytes (every branch of the predictor).
    #[test]
    fn four_paeth_rows_at_once_are_the_rows_one_by_one() {
        if !has_avx2() {
            eprintln!("skipped: this CPU has no AVX2, and the rows are unfiltered one by one");
            return;
        }
        fn check<const BPP: usize>(rng: &mut Rng, width: usize, rows: usize) {
            let stride = width * BPP;
            // Three rows in four Paeth, the others Sub, Up or Avg.
            let filters: Vec<u8> = (0..rows).map(|_| if rng.below(4) == 0 { 1 + rng.below(3) as u8 } else { 4 }).collect();
            let filtered: Vec<u8> = (0..rows * (stride + 1)).map(|i| if i % (stride + 1) == 0 { filters[i / (stride + 1)] } else { rng.next() as u8 }).collect();
            let mut ours = filtered.clone();
            assert!(unfilter_rows::<BPP>(&mut ours, stride));
            let mut reference = vec![0u8; rows * stride];
            let zero = vec![0u8; stride];
            for y in 0..rows {
                let raw = &filtered[y * (stride + 1)..(y + 1) * (stride + 1)];
                let (done, rest) = reference.split_at_mut(y * stride);
                let row = &mut rest[..stride];
                row.copy_from_slice(&raw[1..]);
                let above = if y == 0 { &zero[..] } else { &done[(y - 1) * stride..] };
                assert!(unfilter::<BPP>(raw[0], above, row));
            }
            assert_eq!(&ours[..rows * stride], &reference[..], "{BPP} bytes a pixel, {width} x {rows}");
        }
        let mut rng = Rng(17);
        for width in (PAETH_FOUR_MIN_WIDTH - 1..=24).chain([97, 1072]) {
            for rows in [4, 5, 6, 7, 11, 23] {
                check::<1>(&mut rng, width, rows);
                check::<2>(&mut rng, width, rows);
                check::<3>(&mut rng, width, rows);
                check::<4>(&mut rng, width, rows);
            }
        }
    }

    /// A big-endian EXIF block (a TIFF directory): Make "Cam" and Orientation 6 (turn 90°).
    fn exif_block() -> Vec<u8> {
        let mut e = b"MM\0\x2a\0\0\0\x08\0\x02".to_vec();
        e.extend_from_slice(&[0x01, 0x0F, 0, 2, 0, 0, 0, 4, b'C', b'a', b'm', 0]);
        e.extend_from_slice(&[0x01, 0x12, 0, 3, 0, 0, 0, 1, 0, 6, 0, 0]);
        e.extend_from_slice(&[0, 0, 0, 0]);
        e
    }

    fn with_metadata(rng: &mut Rng, width: u32, height: u32, profile: usize, chunk: usize) -> Vec<u8> {
        let mut i = info(width, height, ColorType::Rgb);
        i.icc_profile = Some((0..profile).map(|_| rng.next() as u8).collect::<Vec<_>>().into());
        i.exif_metadata = Some(exif_block().into());
        let data = pixels(rng, width as usize * 3, height as usize);
        png_file(i, png::Filter::Adaptive, chunk, &data)
    }

    #[test]
    fn the_profile_the_exif_block_and_the_orientation_are_the_general_decoders() {
        let mut rng = Rng(7);
        let bytes = with_metadata(&mut rng, 23, 17, 3000, 64);
        assert!(decode(&bytes, MAX_DECODED_BYTES, MAX_PIXELS).is_some(), "read here");
        let d = decode_bytes(&bytes, Some("png")).unwrap();
        // Turned upright (23 x 17 stored, orientation 6), the camera named, the profile kept.
        assert_eq!(d.image.dimensions(), (17, 23));
        assert_eq!(d.metadata.make.as_deref(), Some("Cam"));
        assert_eq!(d.metadata.icc.as_ref().map(Vec::len), Some(3000));
        assert_same_outcome(&bytes, "metadata");
        // A compressed profile over the bound (random bytes do not compress) is the general
        // decoder's to read.
        let big = with_metadata(&mut rng, 23, 17, 100_000, 64);
        assert!(decode(&big, MAX_DECODED_BYTES, MAX_PIXELS).is_none());
        assert_same_outcome(&big, "a large profile");
    }

    /// A PNG of the given header fields and chunks, each with its CRC.
    fn png_of(width: u32, height: u32, colour: u8, chunks: &[(&[u8; 4], &[u8])]) -> Vec<u8> {
        let mut out = SIGNATURE.to_vec();
        let mut header = [0u8; 13];
        header[..4].copy_from_slice(&width.to_be_bytes());
        header[4..8].copy_from_slice(&height.to_be_bytes());
        header[8] = 8;
        header[9] = colour;
        for (kind, data) in [(b"IHDR", &header[..])].into_iter().chain(chunks.iter().copied()).chain([(b"IEND", &[][..])]) {
            out.extend_from_slice(&(data.len() as u32).to_be_bytes());
            let start = out.len();
            out.extend_from_slice(kind);
            out.extend_from_slice(data);
            let crc = crc32(&out[start..]);
            out.extend_from_slice(&crc.to_be_bytes());
        }
        out
    }

    /// What a hostile file asks of memory is not given here: a header claiming more than its data
    /// can inflate to (the buffer would be made before the data is read), and chunks before the
    /// image data over the budget (the chunk reader holds each whole). The general decoder reads or
    /// refuses both, as before; an image that compresses as well as deflate can is still read here.
    #[test]
    fn claims_beyond_the_data_and_chunks_beyond_the_budget_are_the_general_decoders() {
        // 12000 x 13333 RGBA (640 MB) from 9 bytes of deflate.
        let tiny = libdeflater::Compressor::new(libdeflater::CompressionLvl::default()).zlib_compress_bound(16);
        let mut z = vec![0u8; tiny];
        let n = libdeflater::Compressor::new(libdeflater::CompressionLvl::default()).zlib_compress(&[0u8; 16], &mut z).unwrap();
        let claim = png_of(12000, 13333, 6, &[(b"IDAT", &z[..n])]);
        assert!(decode(&claim, MAX_DECODED_BYTES, MAX_PIXELS).is_none());
        assert_same_outcome(&claim, "a header claiming 640 MB");
        // A text chunk over the budget before the image data.
        let data = vec![7u8; 3 * 4 * 4];
        let mut big = info(4, 4, ColorType::Rgb);
        big.uncompressed_latin1_text.push(png::text_metadata::TEXtChunk::new("Comment", "x".repeat(MAX_BEFORE_IMAGE as usize)));
        let bytes = png_file(big, png::Filter::Up, 4096, &data);
        assert!(decode(&bytes, MAX_DECODED_BYTES, MAX_PIXELS).is_none());
        assert_same_outcome(&bytes, "a text chunk of 64 MiB");
        // Zeros at the best compression: still within deflate's expansion, read here.
        let zeros = vec![0u8; 1500 * 1500 * 4];
        let mut out = Vec::new();
        {
            let mut encoder = png::Encoder::with_info(&mut out, info(1500, 1500, ColorType::Rgba)).unwrap();
            encoder.set_compression(png::Compression::High);
            encoder.set_filter(png::Filter::NoFilter);
            let mut writer = encoder.write_header().unwrap();
            writer.write_image_data(&zeros).unwrap();
        }
        // 9 MB in under 10 KB: within a few per cent of deflate's bound.
        assert!(out.len() < 10_000, "{} bytes", out.len());
        let fast = decode(&out, MAX_DECODED_BYTES, MAX_PIXELS).expect("read here");
        assert_eq!(fast.image.as_bytes(), &zeros[..]);
    }

    /// The one documented difference (see the module): a fixed-Huffman block with length symbol
    /// 286 (outside RFC 1951), its Adler-32 right, is read as libdeflate reads it (length 258),
    /// where the general decoder refuses it. This test notices if the inflater changes.
    #[test]
    fn a_stream_only_libdeflate_reads_is_read_here() {
        // Bits least significant first; Huffman codes most significant first.
        let mut bits: Vec<bool> = Vec::new();
        let code = |bits: &mut Vec<bool>, value: u32, len: u32| bits.extend((0..len).rev().map(|i| value >> i & 1 == 1));
        bits.extend([true, true, false]); // the last block, fixed Huffman codes
        for _ in 0..10 {
            code(&mut bits, 0x30, 8); // literal 0
        }
        code(&mut bits, 0b1100_0110, 8); // length symbol 286
        code(&mut bits, 0, 5); // distance symbol 0: distance 1
        code(&mut bits, 0, 7); // end of block
        let mut stream = vec![0x78, 0x01];
        stream.extend(bits.chunks(8).map(|byte| byte.iter().enumerate().fold(0u8, |v, (i, &b)| v | (u8::from(b) << i))));
        let rows = vec![0u8; 10 + 258];
        stream.extend_from_slice(&libdeflater::adler32(&rows).to_be_bytes());
        let bytes = png_of(267, 1, 0, &[(b"IDAT", &stream)]);
        assert!(decode_general(&bytes, Some("png")).is_err(), "the general decoder refuses it");
        let read = decode_bytes(&bytes, Some("png")).expect("read here");
        assert_eq!(read.image.as_bytes(), &rows[1..]);
    }

    /// Set a byte of an IHDR field and its CRC.
    fn patch_header(bytes: &mut [u8], at: usize, value: u8) {
        bytes[8 + 8 + at] = value;
        let crc = crc32(&bytes[12..29]);
        bytes[29..33].copy_from_slice(&crc.to_be_bytes());
    }

    #[test]
    fn what_is_not_read_here_is_read_by_the_general_decoder() {
        let mut rng = Rng(11);
        let data = pixels(&mut rng, 12 * 3, 9);
        let rgb = png_file(info(12, 9, ColorType::Rgb), png::Filter::Paeth, 4096, &data);
        let mut cases = Vec::new();
        // Sixteen bits a sample.
        let mut i = info(6, 9, ColorType::Rgb);
        i.bit_depth = BitDepth::Sixteen;
        cases.push(("16 bits", png_file(i, png::Filter::Paeth, 4096, &data)));
        // A palette.
        let mut i = info(36, 9, ColorType::Indexed);
        i.palette = Some((0..768).map(|v| v as u8).collect::<Vec<_>>().into());
        cases.push(("palette", png_file(i, png::Filter::Sub, 4096, &data)));
        // A transparency key.
        let mut i = info(12, 9, ColorType::Rgb);
        i.trns = Some(vec![0, 1, 0, 2, 0, 3].into());
        cases.push(("tRNS", png_file(i, png::Filter::Up, 4096, &data)));
        // One bit a sample.
        let mut i = info(288, 9, ColorType::Grayscale);
        i.bit_depth = BitDepth::One;
        cases.push(("1 bit", png_file(i, png::Filter::Avg, 4096, &data)));
        // Flagged interlaced (the general decoder reads the rows as Adam7 passes).
        let mut interlaced = rgb.clone();
        patch_header(&mut interlaced, 12, 1);
        cases.push(("interlaced", interlaced));
        // An animation.
        let mut out = Vec::new();
        let mut encoder = png::Encoder::with_info(&mut out, info(12, 9, ColorType::Rgb)).unwrap();
        encoder.set_animated(1, 0).unwrap();
        let mut writer = encoder.write_header().unwrap();
        writer.write_image_data(&data).unwrap();
        writer.finish().unwrap();
        cases.push(("APNG", out));
        for (what, bytes) in &cases {
            assert!(decode(bytes, MAX_DECODED_BYTES, MAX_PIXELS).is_none(), "{what}: read here");
            assert_same_outcome(bytes, what);
        }
        // Over the bounds it is given.
        assert!(decode(&rgb, 12 * 9 * 3 - 1, MAX_PIXELS).is_none());
        assert!(decode(&rgb, MAX_DECODED_BYTES, 12 * 9 - 1).is_none());
        assert!(decode(&rgb, 12 * 9 * 3, 12 * 9).is_some());
    }

    /// Every cut of a file, and seeded corruptions of every chunk with and without its CRC mended:
    /// the same pixels or the same error as the general decoder's, never a panic.
    #[test]
    fn cut_and_corrupted_files_end_as_the_general_decoder_ends_them() {
        let mut rng = Rng(13);
        let bytes = with_metadata(&mut rng, 31, 19, 500, 97);
        for cut in 1..bytes.len() {
            assert_same_outcome(&bytes[..cut], &format!("cut at {cut}"));
        }
        // The chunks: (start of the length field, data length).
        let mut chunks = Vec::new();
        let mut at = 8;
        while at + 12 <= bytes.len() {
            let len = u32::from_be_bytes(bytes[at..at + 4].try_into().unwrap()) as usize;
            chunks.push((at, len));
            at += 12 + len;
        }
        for n in 0..1500 {
            let mut b = bytes.clone();
            let (start, len) = chunks[rng.below(chunks.len())];
            // Within the type and the data; the CRC mended on odd tries, so the corruption reaches
            // the chunk's reader.
            let at = start + 4 + rng.below(4 + len.max(1)).min(3 + len);
            b[at] = match rng.below(3) {
                0 => b[at] ^ (1 << rng.below(8)),
                1 => rng.next() as u8,
                _ => b[at].wrapping_add(1),
            };
            if n % 2 == 1 {
                let crc = crc32(&b[start + 4..start + 8 + len]);
                b[start + 8 + len..start + 12 + len].copy_from_slice(&crc.to_be_bytes());
            }
            assert_same_outcome(&b, &format!("corruption {n} at {at}"));
        }
    }
}
