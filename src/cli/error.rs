//! The command line's errors. A failure keeps what failed (the input's path) and why (a
//! [`Cause`]) in separate fields: the one-line message and the JSON `input` and `reason` are made
//! from them, never by splitting a formatted string. Library errors are wrapped as the cause of a
//! failure; no library variant stands for a failure of the command line itself.

use std::path::PathBuf;

/// Why an input or an output failed.
#[derive(Debug, thiserror::Error)]
pub enum Cause {
    /// The library failed: decoding, estimating, correcting, exporting, the GPU. Whatever the
    /// library's error says (a reason, a gate that refused an estimate) is the reason printed.
    #[error("{0}")]
    Library(#[from] straighten::Error),
    /// A directory could not be listed.
    #[error("{0}")]
    ListDirectory(std::io::Error),
    /// A directory given as input holds no image.
    #[error("no images found in this directory{}", if *.recursive { "" } else { " (use --recursive for subdirectories)" })]
    NoImages {
        /// Whether `--recursive` was given.
        recursive: bool,
    },
    /// `apply`: the model was estimated on an image of another size.
    #[error("{} was estimated on a {}x{} image, this one is {}x{}", crate::cli::report::shown_path(&.model), .model_size.0, .model_size.1, .image_size.0, .image_size.1)]
    SizeMismatch {
        /// The model file.
        model: PathBuf,
        /// The size it records.
        model_size: (u32, u32),
        /// The size of this image.
        image_size: (u32, u32),
    },
    /// An image could not be encoded; the encoder's message.
    #[error("{reason}")]
    Encode {
        /// What the encoder said.
        reason: String,
    },
    /// An output directory could not be created.
    #[error("cannot create {}: {source}", crate::cli::report::shown_path(&.dir))]
    CreateDir {
        /// The directory.
        dir: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// No temporary file could be made in an output directory.
    #[error("cannot write in {}: {source}", crate::cli::report::shown_path(&.dir))]
    TempFile {
        /// The directory.
        dir: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// An output could not be written or renamed into place.
    #[error("cannot write {}: {source}", crate::cli::report::shown_path(&.path))]
    WriteFile {
        /// The output.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// An output exists and `--force` was not given.
    #[error("{} exists (use --force to overwrite{})", crate::cli::report::shown_path(&.path), if *.resumable { ", --skip-existing to skip" } else { "" })]
    Exists {
        /// The output.
        path: PathBuf,
        /// The command takes `--skip-existing`.
        resumable: bool,
    },
    /// An output would replace the input it is made from.
    #[error("refusing to overwrite the input with the output {}", crate::cli::report::shown_path(&.path))]
    WouldOverwriteInput {
        /// The output.
        path: PathBuf,
    },
    /// The device was lost and no new one could be made.
    #[error("the GPU device was lost (no new device could be created)")]
    NoDevice,
    /// A video clip could not be read, encoded or written (ffmpeg's message, or why not).
    #[error("{reason}")]
    Video {
        /// What failed.
        reason: String,
    },
    /// A bug: the work on this input panicked. The batch goes on without it.
    #[error("internal error (please report): {what}")]
    Internal {
        /// The panic's message.
        what: String,
    },
}

/// One input (or model file) that failed, and why.
#[derive(Debug, thiserror::Error)]
#[error("{}: {cause}", crate::cli::report::shown_path(&.path))]
pub struct Failure {
    /// The input.
    pub path: PathBuf,
    /// Why.
    pub cause: Cause,
}

/// A usage error: a bad option value or input list. Nothing is processed; the exit status is 2.
#[derive(Debug, thiserror::Error)]
pub enum Usage {
    /// A parameter the library checks.
    #[error("{0}")]
    Parameter(straighten::Error),
    /// A focal length that is not a positive number.
    #[error("invalid parameter {name} = {value}: must be a positive number")]
    NotPositive {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// A value beyond what can be meant (and what sizes and counts derived from it can hold).
    #[error("invalid parameter {name} = {value}: {reason}")]
    Range {
        /// The option.
        name: &'static str,
        /// Its value.
        value: String,
        /// Which values are allowed.
        reason: &'static str,
    },
    /// `--shard auto` found no usable index in the environment.
    #[error("--shard auto: {reason}")]
    ShardAuto {
        /// What is missing or wrong.
        reason: String,
    },
    /// No input at all.
    #[error("no input images given (pass files, directories or --files-from LIST)")]
    NoInputs,
    /// `-o DIR` names something that exists and is not a directory.
    #[error("-o {}: exists and is not a directory (the outputs go into a directory)", crate::cli::report::shown_path(&.0))]
    OutputNotADirectory(std::path::PathBuf),
    /// The `--files-from` list could not be read.
    #[error("{}: {source}", crate::cli::report::shown_path(&.path))]
    List {
        /// The list.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A model file could not be read.
    #[error("{}: {reason}", crate::cli::report::shown_path(&.path))]
    ModelUnreadable {
        /// The model file.
        path: PathBuf,
        /// The cause, in words.
        reason: String,
    },
    /// A model file is not a model, or not one that can be used.
    #[error("{}: {cause}", crate::cli::report::shown_path(&.path))]
    Model {
        /// The model file.
        path: PathBuf,
        /// The cause.
        cause: straighten::Error,
    },
    /// `export`: the model file does not say which image size it is for.
    #[error("{}: the model file does not record the image size (width, height)", crate::cli::report::shown_path(&.path))]
    NoSize {
        /// The model file.
        path: PathBuf,
    },
}

/// What ends a command before or outside the per-input reporting.
#[derive(Debug, thiserror::Error)]
pub enum CliError {
    /// Bad usage (exit status 2).
    #[error("{0}")]
    Usage(#[from] Usage),
    /// No device could be opened (exit status 1).
    #[error("{0}")]
    Device(straighten::Error),
    /// A file of a single-result command failed (exit status 1).
    #[error("{0}")]
    Failed(#[from] Failure),
    /// A bug in a single-result command (exit status 1).
    #[error("{0}")]
    Internal(Cause),
}

impl CliError {
    /// The exit status for this error.
    pub fn exit_code(&self) -> u8 {
        match self {
            CliError::Usage(_) => 2,
            CliError::Device(_) | CliError::Failed(_) | CliError::Internal(_) => 1,
        }
    }
}
