//! The machinery of the command line: inputs, outputs, the batch pipeline and reporting.

pub mod batch;
pub mod inputs;
pub mod output;
pub mod report;
