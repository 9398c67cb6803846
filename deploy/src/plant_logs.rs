//! The plant's command and setpoint logs (`applied.csv`, `commands.csv`, written by
//! plant-sim/src/server.rs) as typed rows, through the one log schema
//! ([`mrfa_shared::logs`]). A missing header, a short (truncated) or malformed row is an error
//! naming the file, the line and the field, never a silent skip.

use anyhow::Result;
use std::path::Path;

pub use mrfa_shared::logs::{AppliedRecord as AppliedRow, CommandRecord as CommandRow};

/// The header of applied.csv.
pub fn applied_header() -> String {
    mrfa_shared::logs::APPLIED_COLUMNS.join(",")
}
/// The header of commands.csv.
pub fn commands_header() -> String {
    mrfa_shared::logs::COMMAND_COLUMNS.join(",")
}

/// Parses applied.csv text (`file` names it in errors).
pub fn parse_applied(text: &str, file: &str) -> Result<Vec<AppliedRow>> {
    Ok(mrfa_shared::logs::parse_applied(text.as_bytes(), file)?)
}

/// Parses commands.csv text.
pub fn parse_commands(text: &str, file: &str) -> Result<Vec<CommandRow>> {
    Ok(mrfa_shared::logs::parse_commands(text.as_bytes(), file)?)
}

fn read(path: &Path) -> Result<(Vec<u8>, String)> {
    let file = path.display().to_string();
    let bytes = std::fs::read(path).map_err(|e| anyhow::anyhow!("failed to read {file}: {e}"))?;
    Ok((bytes, file))
}

/// Reads a run folder's applied.csv.
pub fn read_applied(run: &Path) -> Result<Vec<AppliedRow>> {
    let (bytes, file) = read(&run.join("applied.csv"))?;
    Ok(mrfa_shared::logs::parse_applied(&bytes, &file)?)
}

/// Reads a run folder's commands.csv.
pub fn read_commands(run: &Path) -> Result<Vec<CommandRow>> {
    let (bytes, file) = read(&run.join("commands.csv"))?;
    Ok(mrfa_shared::logs::parse_commands(&bytes, &file)?)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_parse_and_bad_ones_name_file_line_and_field() {
        let h = applied_header();
        let ok = format!("{h}\n0.001000,1,4,0.3,131067,4,1,1,0,1\n");
        let rows = parse_applied(&ok, "applied.csv").unwrap();
        assert_eq!(rows[0].line, 2);
        assert_eq!((rows[0].tick, rows[0].id, rows[0].epoch, rows[0].hold), (1, 4, 131067, 0));
        let truncated = format!("{h}\n0.001000,1,4,0.3,131067,4,1,1,0,1\n0.002000,2,4,0.3,13");
        let e = parse_applied(&truncated, "applied.csv").unwrap_err().to_string();
        assert!(e.starts_with("applied.csv:3: 5 fields, expected 10"), "{e}");
        let bad = format!("{h}\n0.001000,1,4,0.3,x,4,1,1,0,1\n");
        let e = parse_applied(&bad, "applied.csv").unwrap_err().to_string();
        assert!(e.starts_with("applied.csv:2: field epoch = \"x\""), "{e}");
        let e = parse_commands("tick,epoch\n", "commands.csv").unwrap_err().to_string();
        assert!(e.starts_with("commands.csv:1: header"), "{e}");
        let c = commands_header();
        let rows = parse_commands(&format!("{c}\n5,131067,4,1,1;2;4\n6,131067,4,1,\n"), "commands.csv").unwrap();
        assert_eq!((rows[0].members.clone(), rows[1].members.len()), (vec![1, 2, 4], 0));
        let e = parse_commands(&format!("{c}\n5,131067,4,1,1;a\n"), "commands.csv").unwrap_err().to_string();
        assert!(e.starts_with("commands.csv:2: field members = \"1;a\""), "{e}");
    }
}
