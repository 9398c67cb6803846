//! `mrfa replay RUN_DIR [--gains FILE] [--controller ftsmc|ref29] [--json]`: runs every
//! leader's coordinator of a flight again from the agents' journals (`logs/*.journal`,
//! `module_agent::journal`) and compares its commands with the recorded ones
//! (`module_agent::replay`), and checks that every command the plant saw (commands.csv) is in
//! a journal: a journal that missed ticks cannot pass for a faithful one.

use anyhow::{Context, Result, bail};
use module_agent::replay::{Overrides, Replayed};
use mrfa_shared::ModuleId;
use serde::Serialize;
use std::{
    collections::{BTreeMap, BTreeSet},
    path::{Path, PathBuf},
};

/// One journal's replay.
#[derive(Debug, Serialize)]
pub struct JournalReplay {
    /// The journal file (relative to the run folder).
    pub file: String,
    /// Bytes cut off its end (the agent was killed mid-record).
    pub cut_bytes: usize,
    /// The comparison.
    #[serde(flatten)]
    pub replayed: Replayed,
}

/// The whole run's replay (`--json`).
#[derive(Debug, Serialize)]
pub struct ReplaySummary {
    /// Every journal replays bit-identical and every command the plant saw is in one.
    pub identical: bool,
    /// First tick whose commands differ (any journal).
    pub first_difference_tick: Option<u64>,
    /// Largest |Δu| of a member's PWM.
    pub max_abs_u_difference: f64,
    /// Ticks replayed (all journals).
    pub ticks: u64,
    /// Commands in the journals.
    pub commands: u64,
    /// Commands the plant saw published (commands.csv).
    pub commands_on_wire: u64,
    /// Of those, commands in no journal (by leader, tick and epoch).
    pub commands_not_journaled: u64,
    /// Per journal, in file order.
    pub journals: Vec<JournalReplay>,
}

/// The journals of a run folder, sorted by name.
fn journals(run: &Path) -> Result<Vec<PathBuf>> {
    let logs = run.join("logs");
    let dir = std::fs::read_dir(&logs).with_context(|| format!("{}: cannot list (is it a run folder of `mrfa fly`?)", logs.display()))?;
    let mut files: Vec<PathBuf> =
        dir.filter_map(|e| e.ok().map(|e| e.path())).filter(|p| p.extension().is_some_and(|x| x == "journal")).collect();
    files.sort();
    if files.is_empty() {
        bail!("{}: no coordinator journal (*.journal): `mrfa up` and the benchmarks keep none", logs.display());
    }
    Ok(files)
}

/// Replays the run in `run` with `overrides`.
pub fn replay(run: &Path, overrides: &Overrides) -> Result<ReplaySummary> {
    let mut replays = Vec::new();
    for path in journals(run)? {
        let name = path.strip_prefix(run).unwrap_or(&path).display().to_string();
        let bytes = std::fs::read(&path).with_context(|| format!("failed to read {}", path.display()))?;
        let journal = module_agent::replay::read(&bytes, &name).map_err(anyhow::Error::msg)?;
        let replayed = module_agent::replay::replay(&journal, overrides).map_err(|e| anyhow::anyhow!("{name}: {e}"))?;
        replays.push(JournalReplay { file: name, cut_bytes: journal.cut_bytes, replayed });
    }
    let journaled: BTreeMap<ModuleId, BTreeSet<(u64, u64)>> = replays.iter().fold(BTreeMap::new(), |mut m, j| {
        m.entry(j.replayed.module_id).or_default().extend(j.replayed.recorded.iter().copied());
        m
    });
    let wire = crate::plant_logs::read_commands(run)?;
    let missing = wire.iter().filter(|c| !journaled.get(&c.leader).is_some_and(|s| s.contains(&(c.tick, c.epoch)))).count() as u64;
    let all = |f: fn(&Replayed) -> bool| replays.iter().all(|j| f(&j.replayed));
    Ok(ReplaySummary {
        identical: all(|r| r.identical) && missing == 0,
        first_difference_tick: replays.iter().filter_map(|j| j.replayed.first_difference_tick).min(),
        max_abs_u_difference: replays.iter().map(|j| j.replayed.max_abs_u_difference).fold(0.0, f64::max),
        ticks: replays.iter().map(|j| j.replayed.ticks).sum(),
        commands: replays.iter().map(|j| j.replayed.commands).sum(),
        commands_on_wire: wire.len() as u64,
        commands_not_journaled: missing,
        journals: replays,
    })
}

/// The summary for a terminal.
pub fn print(s: &ReplaySummary) {
    println!(
        "{:<24} {:>6} {:>8} {:>9} {:>10} {:>12} {:>6}",
        "journal", "module", "ticks", "commands", "identical", "first diff", "max |du|"
    );
    for j in &s.journals {
        let r = &j.replayed;
        let first = r.first_difference_tick.map_or("-".to_string(), |t| t.to_string());
        println!(
            "{:<24} {:>6} {:>8} {:>9} {:>10} {:>12} {:>.3e}{}",
            j.file,
            r.module_id,
            r.ticks,
            r.commands,
            r.identical,
            first,
            r.max_abs_u_difference,
            if j.cut_bytes > 0 { format!("  ({} bytes cut at the end: killed)", j.cut_bytes) } else { String::new() }
        );
    }
    println!(
        "{} commands on the wire, {} in no journal; replay {}",
        s.commands_on_wire,
        s.commands_not_journaled,
        if s.identical {
            "bit-identical".to_string()
        } else {
            format!(
                "differs from tick {} (max |du| {:.3e})",
                s.first_difference_tick.map_or("-".into(), |t| t.to_string()),
                s.max_abs_u_difference
            )
        }
    );
}
