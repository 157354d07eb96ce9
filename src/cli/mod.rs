//! The machinery of the command line. Argument parsing is `args` alone (clap: the options, their
//! help, and their conversion to the plain types of the other modules, which never see a clap
//! type); `main.rs` runs the parsed command:
//!
//! - `inputs`: the list of input files; `names`: where their outputs go; `decode`: reading one;
//! - `scheduler`: decode → task → write for every command, with the pixel budget, the device
//!   replaced after a loss, and outcomes in input order; `engine`: the device it runs on (a trait,
//!   so that tests can put a double in its place);
//! - `tasks`: what each command does with an input (`correct`, `estimate`, `apply`, `--joint`,
//!   `export`);
//! - `output`: encoding; `write`: atomic writes; `report`: what is printed; `error`: the failures;
//!   `stop`: ending a batch cleanly on a signal or a closed stdout;
//! - `video`: clips through the system's ffmpeg (estimate, correct, apply), one after another.

pub mod args;
pub mod decode;
pub mod engine;
pub mod error;
pub mod inputs;
pub mod names;
pub mod output;
pub mod report;
pub mod scheduler;
pub mod stop;
pub mod tasks;
pub mod video;
pub mod write;

#[cfg(test)]
mod tests;
