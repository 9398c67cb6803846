//! The plant's command and setpoint logs (`applied.csv`, `commands.csv`, written by
//! plant-sim/src/server.rs) as typed rows. A missing header, a short (truncated) or malformed
//! row is an error naming the file, the line and the field, never a silent skip.

use anyhow::{Context, Result, bail};
use mrfa_shared::ModuleId;
use std::{path::Path, str::FromStr};

/// The header of applied.csv.
pub const APPLIED_HEADER: &str = "t_s,tick,id,u,epoch,leader,setpoint_tick,command_tick,hold,membership_version";
/// The header of commands.csv.
pub const COMMANDS_HEADER: &str = "tick,epoch,leader,membership_version,members";

/// One setpoint the plant applied.
#[derive(Debug, Clone, PartialEq)]
pub struct AppliedRow {
    /// Line in applied.csv (1-based; the header is line 1).
    pub line: usize,
    /// Plant tick it was applied in.
    pub tick: u64,
    /// Module.
    pub id: ModuleId,
    /// PWM.
    pub u: f64,
    /// Epoch it carries.
    pub epoch: u64,
    /// Leader it names.
    pub leader: ModuleId,
    /// Frame it was computed from.
    pub setpoint_tick: u64,
    /// Tick of the command it applies (a hold: of the last command applied).
    pub command_tick: u64,
    /// 0 command, 1 hold, 2 fail-safe.
    pub hold: u8,
    /// Membership version of the command it applies.
    pub membership_version: u64,
}

impl AppliedRow {
    /// A fresh setpoint: from a command, not a hold or fail-safe.
    pub fn fresh(&self) -> bool {
        self.hold == 0
    }
}

/// One command the plant saw published.
#[derive(Debug, Clone, PartialEq)]
pub struct CommandRow {
    /// Line in commands.csv.
    pub line: usize,
    /// Control tick.
    pub tick: u64,
    /// Epoch.
    pub epoch: u64,
    /// Leader.
    pub leader: ModuleId,
    /// Membership version.
    pub version: u64,
    /// Modules the command names.
    pub members: Vec<ModuleId>,
}

fn lines<'a>(text: &'a str, file: &'a str, header: &str) -> Result<impl Iterator<Item = (usize, Vec<&'a str>)>> {
    let first = text.lines().next().unwrap_or("");
    if first != header {
        bail!("{file}:1: header {first:?} is not {header:?}");
    }
    let n = header.split(',').count();
    let rows: Vec<(usize, Vec<&str>)> = text.lines().enumerate().skip(1).map(|(i, l)| (i + 1, l.split(',').collect())).collect();
    for (line, f) in &rows {
        if f.len() != n {
            bail!("{file}:{line}: {} fields, expected {n} ({header}): truncated or malformed", f.len());
        }
    }
    Ok(rows.into_iter())
}

fn field<T: FromStr>(file: &str, line: usize, name: &str, value: &str) -> Result<T>
where
    T::Err: std::fmt::Display,
{
    value.parse().map_err(|e| anyhow::anyhow!("{file}:{line}: field {name} = {value:?}: {e}"))
}

/// Parses applied.csv text (`file` names it in errors).
pub fn parse_applied(text: &str, file: &str) -> Result<Vec<AppliedRow>> {
    lines(text, file, APPLIED_HEADER)?
        .map(|(line, f)| {
            Ok(AppliedRow {
                line,
                tick: field(file, line, "tick", f[1])?,
                id: field(file, line, "id", f[2])?,
                u: field(file, line, "u", f[3])?,
                epoch: field(file, line, "epoch", f[4])?,
                leader: field(file, line, "leader", f[5])?,
                setpoint_tick: field(file, line, "setpoint_tick", f[6])?,
                command_tick: field(file, line, "command_tick", f[7])?,
                hold: field(file, line, "hold", f[8])?,
                membership_version: field(file, line, "membership_version", f[9])?,
            })
        })
        .collect()
}

/// Parses commands.csv text.
pub fn parse_commands(text: &str, file: &str) -> Result<Vec<CommandRow>> {
    lines(text, file, COMMANDS_HEADER)?
        .map(|(line, f)| {
            let members =
                f[4].split(';').filter(|s| !s.is_empty()).map(|m| field(file, line, "members", m)).collect::<Result<Vec<ModuleId>>>()?;
            Ok(CommandRow {
                line,
                tick: field(file, line, "tick", f[0])?,
                epoch: field(file, line, "epoch", f[1])?,
                leader: field(file, line, "leader", f[2])?,
                version: field(file, line, "membership_version", f[3])?,
                members,
            })
        })
        .collect()
}

fn read(path: &Path) -> Result<(String, String)> {
    let text = std::fs::read_to_string(path).with_context(|| format!("failed to read {}", path.display()))?;
    Ok((text, path.display().to_string()))
}

/// Reads a run folder's applied.csv.
pub fn read_applied(run: &Path) -> Result<Vec<AppliedRow>> {
    let (text, file) = read(&run.join("applied.csv"))?;
    parse_applied(&text, &file)
}

/// Reads a run folder's commands.csv.
pub fn read_commands(run: &Path) -> Result<Vec<CommandRow>> {
    let (text, file) = read(&run.join("commands.csv"))?;
    parse_commands(&text, &file)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn rows_parse_and_bad_ones_name_file_line_and_field() {
        let ok = format!("{APPLIED_HEADER}\n0.001000,1,4,0.3,131067,4,1,1,0,1\n");
        let rows = parse_applied(&ok, "applied.csv").unwrap();
        assert_eq!(rows[0].line, 2);
        assert_eq!((rows[0].tick, rows[0].id, rows[0].epoch, rows[0].hold), (1, 4, 131067, 0));
        let truncated = format!("{APPLIED_HEADER}\n0.001000,1,4,0.3,131067,4,1,1,0,1\n0.002000,2,4,0.3,13");
        let e = parse_applied(&truncated, "applied.csv").unwrap_err().to_string();
        assert!(e.starts_with("applied.csv:3: 5 fields, expected 10"), "{e}");
        let bad = format!("{APPLIED_HEADER}\n0.001000,1,4,0.3,x,4,1,1,0,1\n");
        let e = parse_applied(&bad, "applied.csv").unwrap_err().to_string();
        assert!(e.starts_with("applied.csv:2: field epoch = \"x\""), "{e}");
        let e = parse_commands("tick,epoch\n", "commands.csv").unwrap_err().to_string();
        assert!(e.starts_with("commands.csv:1: header"), "{e}");
        let c = parse_commands(&format!("{COMMANDS_HEADER}\n5,131067,4,1,1;2;4\n6,131067,4,1,\n"), "commands.csv").unwrap();
        assert_eq!((c[0].members.clone(), c[1].members.len()), (vec![1, 2, 4], 0));
        let e = parse_commands(&format!("{COMMANDS_HEADER}\n5,131067,4,1,1;a\n"), "commands.csv").unwrap_err().to_string();
        assert!(e.starts_with("commands.csv:2: field members = \"a\""), "{e}");
    }
}
