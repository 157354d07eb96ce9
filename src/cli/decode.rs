//! Reading an input file for the decoder stage: the library's [`straighten::io::decode_file`]
//! (only regular files, the header first, the file and the decoded image bounded), its error
//! the failure's cause.

use std::path::Path;

use straighten::io::{decode_file, Decoded};

use super::error::Cause;

/// Read and decode an input file.
pub fn decode_input(path: &Path) -> Result<Decoded, Cause> {
    decode_file(path).map_err(Cause::Library)
}
