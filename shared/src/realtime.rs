//! Real-time priority for the role processes (`--realtime auto|on|off`): SCHED_FIFO at a fixed
//! priority and every page locked in memory, set first thing in `main` so that every thread
//! the process starts later (Zenoh's runtime, iceoryx2's) inherits the policy.
//!
//! The machine stays safe: nothing is raised while the kernel's RT throttling is off
//! (`sched_rt_runtime_us` = −1: a runaway RT thread could then freeze a core), and the roles
//! never spin: every loop blocks in a wait with a deadline. `on` fails with the reason when the
//! kernel refuses; `auto` falls back to normal scheduling and says why. [`Grant`] is what the
//! process got; it prints it (`realtime: …`) before `ready`, and the launcher records it.

use std::fmt;

/// What a process asks for.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum RealtimeMode {
    /// Try; fall back to normal scheduling and say why.
    #[default]
    Auto,
    /// Require it: an error when not permitted.
    On,
    /// Normal scheduling.
    Off,
}

impl std::str::FromStr for RealtimeMode {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "auto" => Ok(Self::Auto),
            "on" => Ok(Self::On),
            "off" => Ok(Self::Off),
            other => Err(format!("--realtime {other:?}: expected auto, on or off")),
        }
    }
}

impl fmt::Display for RealtimeMode {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(match self {
            Self::Auto => "auto",
            Self::On => "on",
            Self::Off => "off",
        })
    }
}

/// SCHED_FIFO priority of plant-sim (the clock of the world: it preempts the agents).
pub const PLANT_PRIORITY: i32 = 50;
/// SCHED_FIFO priority of a module agent.
pub const AGENT_PRIORITY: i32 = 40;

/// What a process was granted.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Grant {
    /// SCHED_FIFO priority, if raised.
    pub fifo_priority: Option<i32>,
    /// Memory locked (mlockall current and future pages).
    pub memory_locked: bool,
    /// Why something asked for was not granted (empty when all was).
    pub refused: Vec<String>,
}

impl fmt::Display for Grant {
    /// One line: `SCHED_FIFO 40, memory locked` or `normal scheduling (…)`.
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let mut parts = Vec::new();
        match self.fifo_priority {
            Some(p) => parts.push(format!("SCHED_FIFO {p}")),
            None => parts.push("normal scheduling".to_string()),
        }
        if self.memory_locked {
            parts.push("memory locked".to_string());
        }
        write!(f, "{}", parts.join(", "))?;
        if !self.refused.is_empty() {
            write!(f, " ({})", self.refused.join("; "))?;
        }
        Ok(())
    }
}

/// Why `--realtime on` cannot be honoured.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("--realtime on: {0} (use --realtime auto to fall back, or off)")]
pub struct RealtimeError(pub String);

/// The kernel's RT throttling: false when `sched_rt_runtime_us` is −1 (off).
fn rt_throttling_on() -> Result<bool, String> {
    let path = "/proc/sys/kernel/sched_rt_runtime_us";
    let text = std::fs::read_to_string(path).map_err(|e| format!("cannot read {path}: {e}"))?;
    let v: i64 = text.trim().parse().map_err(|_| format!("{path}: {:?} is not a number", text.trim()))?;
    Ok(v >= 0)
}

fn set_fifo(priority: i32) -> Result<(), String> {
    let param = libc::sched_param { sched_priority: priority };
    // SAFETY: plain syscall on the calling thread with a valid parameter struct.
    let rc = unsafe { libc::sched_setscheduler(0, libc::SCHED_FIFO, &param) };
    if rc == 0 { Ok(()) } else { Err(format!("SCHED_FIFO {priority} refused: {}", std::io::Error::last_os_error())) }
}

fn lock_memory() -> Result<(), String> {
    use nix::sys::mman::{MlockAllFlags, mlockall};
    mlockall(MlockAllFlags::MCL_CURRENT | MlockAllFlags::MCL_FUTURE).map_err(|e| format!("mlockall refused: {e}"))
}

/// Why `auto` leaves a process on a transport at normal scheduling, if it does: the Zenoh loop
/// of an array is CPU-bound on a small machine (1.8-1.9 of 2 cores at 1 kHz), and at SCHED_FIFO
/// it starved the launcher and every tool (a bench's requests went unanswered for 30 s). `on`
/// overrides it.
pub fn veto_for_zenoh(zenoh: bool) -> Option<&'static str> {
    zenoh.then_some("auto: not over Zenoh, whose loop is CPU-bound and would starve the launcher and tools at SCHED_FIFO")
}

/// Applies `mode` for a process of `priority` (call first in `main`, before any thread starts);
/// `veto` keeps `auto` at normal scheduling with that reason.
pub fn apply(mode: RealtimeMode, priority: i32, veto: Option<&str>) -> Result<Grant, RealtimeError> {
    let mut g = Grant { fifo_priority: None, memory_locked: false, refused: Vec::new() };
    if mode == RealtimeMode::Off {
        g.refused.push("--realtime off".into());
        return Ok(g);
    }
    if let (RealtimeMode::Auto, Some(why)) = (mode, veto) {
        g.refused.push(why.into());
        return Ok(g);
    }
    let fail = |why: String, g: &mut Grant| -> Result<(), RealtimeError> {
        if mode == RealtimeMode::On {
            return Err(RealtimeError(why));
        }
        g.refused.push(why);
        Ok(())
    };
    match rt_throttling_on() {
        Ok(true) => match set_fifo(priority) {
            Ok(()) => g.fifo_priority = Some(priority),
            Err(why) => fail(why, &mut g)?,
        },
        Ok(false) => fail("RT throttling is off (sched_rt_runtime_us = -1): not raising priority".into(), &mut g)?,
        Err(why) => fail(why, &mut g)?,
    }
    match lock_memory() {
        Ok(()) => g.memory_locked = true,
        Err(why) => fail(why, &mut g)?,
    }
    Ok(g)
}

/// The start of every process of an array (and of the bench floor's): applies `mode` at
/// `priority` (over Zenoh `auto` stays at normal scheduling, [`veto_for_zenoh`]), then lays out
/// the Zenoh runtime's threads ([`crate::transport::zenoh::runtime::configure_array_process`]).
/// Call it first in `main`, before any thread exists: threads started later inherit both. Prints
/// the `realtime: …` line the launcher reads on stdout, and the same with the Zenoh layout on
/// stderr, prefixed by `role`.
pub fn prepare_process(role: &str, mode: RealtimeMode, priority: i32, zenoh: bool) -> Result<Grant, RealtimeError> {
    let grant = apply(mode, priority, veto_for_zenoh(zenoh))?;
    println!("realtime: {grant}");
    eprintln!("{role}: realtime: {grant}");
    if zenoh {
        eprintln!("{role}: zenoh runtime: {}", crate::transport::zenoh::runtime::configure_array_process());
    }
    Ok(grant)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn modes_parse_and_bad_ones_name_the_value() {
        assert_eq!("auto".parse::<RealtimeMode>(), Ok(RealtimeMode::Auto));
        assert_eq!("on".parse::<RealtimeMode>(), Ok(RealtimeMode::On));
        assert_eq!("off".parse::<RealtimeMode>(), Ok(RealtimeMode::Off));
        assert_eq!("fifo".parse::<RealtimeMode>().unwrap_err(), "--realtime \"fifo\": expected auto, on or off");
    }

    #[test]
    fn a_grant_reads_as_one_line() {
        let full = Grant { fifo_priority: Some(40), memory_locked: true, refused: vec![] };
        assert_eq!(full.to_string(), "SCHED_FIFO 40, memory locked");
        let none = Grant { fifo_priority: None, memory_locked: false, refused: vec!["SCHED_FIFO 40 refused: EPERM".into()] };
        assert_eq!(none.to_string(), "normal scheduling (SCHED_FIFO 40 refused: EPERM)");
    }

    #[test]
    fn off_changes_nothing() {
        let g = apply(RealtimeMode::Off, AGENT_PRIORITY, None).unwrap();
        assert_eq!(g.fifo_priority, None);
        assert!(!g.memory_locked);
        let vetoed = apply(RealtimeMode::Auto, AGENT_PRIORITY, veto_for_zenoh(true)).unwrap();
        assert_eq!(vetoed.fifo_priority, None);
        assert!(vetoed.to_string().starts_with("normal scheduling (auto: not over Zenoh"), "{vetoed}");
    }
}
