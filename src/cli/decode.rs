//! Reading an input file for the decoder stage, with the checks that keep a batch moving: only
//! regular files are opened (a FIFO would block the batch), the header is read first (a file
//! that is no image is refused without reading the rest), files over [`MAX_FILE_BYTES`] are
//! refused, and every reason is one line (`truncated` when a JPEG ends in its header).

use std::io::Read;
use std::path::Path;

use straighten::io::{decode_bytes, io_reason, Decoded};
use straighten::Error;

use super::error::Cause;

/// The largest input file read: 2 GiB (the decoded image is bounded too, by
/// [`straighten::io::MAX_DECODED_BYTES`]).
pub const MAX_FILE_BYTES: u64 = 2 << 30;

/// What is read before deciding whether a file is an image.
const HEADER_BYTES: usize = 4096;

fn decode_error(reason: impl Into<String>) -> Cause {
    Cause::Library(Error::Decode { reason: reason.into() })
}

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

/// Read and decode an input file.
pub fn decode_input(path: &Path) -> Result<Decoded, Cause> {
    let meta = std::fs::metadata(path).map_err(|e| decode_error(io_reason(&e)))?;
    if meta.is_dir() {
        return Err(decode_error("is a directory"));
    }
    if !meta.is_file() {
        return Err(Cause::NotRegular { kind: kind_of(meta.file_type()) });
    }
    let mut file = std::fs::File::open(path).map_err(|e| decode_error(io_reason(&e)))?;
    let ext = path.extension().and_then(|e| e.to_str());
    let mut head = Vec::with_capacity(HEADER_BYTES);
    (&mut file).take(HEADER_BYTES as u64).read_to_end(&mut head).map_err(|e| decode_error(io_reason(&e)))?;
    let tga = ext.is_some_and(|e| image::ImageFormat::from_extension(e) == Some(image::ImageFormat::Tga));
    if !head.is_empty() && image::guess_format(&head).is_err() && !tga {
        // Not an image: the decoder's reason for the header alone is the reason for the file.
        return match decode_bytes(&head, ext) {
            Err(Error::Decode { reason }) => Err(decode_error(one_line(&reason))),
            Err(e) => Err(Cause::Library(e)),
            Ok(_) => Err(decode_error("not an image this program can read")),
        };
    }
    if meta.len() > MAX_FILE_BYTES {
        return Err(Cause::FileTooLarge { bytes: meta.len(), max: MAX_FILE_BYTES });
    }
    let mut bytes = head;
    file.read_to_end(&mut bytes).map_err(|e| decode_error(io_reason(&e)))?;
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
        other => Cause::Library(other),
    })
}
