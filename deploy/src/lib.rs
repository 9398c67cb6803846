//! The `mrfa` tool as a library: shipped files, the in-process simulator, the paper's
//! analyses and the plots. The binary in `main.rs` only parses arguments and prints.
#![warn(missing_docs)]

pub mod analysis;
pub mod files;
pub mod plots;
pub mod report;
pub mod sim;
