//! One module per family of `mrfa` commands: each takes its parsed arguments and does the
//! work through the `mrfa` library.

pub mod analysis;
pub mod fly;
pub mod live;
pub mod network;
pub mod replay;
pub mod sim;

use anyhow::Result;
use serde::Serialize;

/// `value` as pretty JSON, or as `human` says.
pub fn emit<T: Serialize>(json: bool, value: &T, human: impl FnOnce(&T) -> String) -> Result<()> {
    if json {
        println!("{}", serde_json::to_string_pretty(value)?);
    } else {
        print!("{}", human(value));
    }
    Ok(())
}

/// A row of numbers, aligned.
pub fn fmt_row(v: &[f64]) -> String {
    v.iter().map(|x| format!("{x:>9.4}")).collect::<Vec<_>>().join(" ")
}
