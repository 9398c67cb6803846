//! CPU a process spends over its steady-state ticks (`mrfa bench loop`'s `cpu_cores`): process
//! CPU time (every thread, the transport's included) over the wall time of the same ticks.
//!
//! Each process measures its own window, from its first tick after the warm-up to its last,
//! so start-up (discovery, election, the first model) and shutdown stay out of the figure, for
//! the runtime and the floor alike, and the sum over the processes cannot exceed the machine.
//! (Dividing the CPU of the whole command by the wall time of the flight alone once gave
//! 4.0 "cores" on this 2-vCPU machine for 64 modules.)

use nix::time::{ClockId, clock_gettime};

/// Ticks a process handles before its steady-state figures start (start-up, election and the
/// first model built): its CPU window and its allocations per tick, for the runtime's
/// processes and the floor's alike (`mrfa bench loop`).
pub const WARMUP_TICKS: u64 = 500;

/// Ticks between two readings of the clocks (each reading is two system calls).
const EVERY: u64 = 16;

/// The CPU and wall time of a window of ticks.
#[derive(Debug, Clone, Copy, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct CpuWindow {
    /// Process CPU time from the window's first tick to its last reading [s].
    pub cpu_s: f64,
    /// Wall (monotonic) time over the same span [s].
    pub wall_s: f64,
    #[serde(skip)]
    ticks: u64,
    #[serde(skip)]
    start: Option<(f64, f64)>,
}

/// (process CPU, monotonic) now [s].
fn clocks() -> Option<(f64, f64)> {
    let s = |c| clock_gettime(c).ok().map(|t| t.tv_sec() as f64 + t.tv_nsec() as f64 * 1e-9);
    Some((s(ClockId::CLOCK_PROCESS_CPUTIME_ID)?, s(ClockId::CLOCK_MONOTONIC)?))
}

impl CpuWindow {
    /// One tick of the window: the first opens it, every [`EVERY`]th moves its end.
    pub fn tick(&mut self) {
        self.ticks += 1;
        if self.ticks == 1 {
            self.start = clocks();
        } else if self.ticks.is_multiple_of(EVERY)
            && let (Some((cpu0, wall0)), Some((cpu, wall))) = (self.start, clocks())
        {
            self.cpu_s = cpu - cpu0;
            self.wall_s = wall - wall0;
        }
    }

    /// Cores used over the window (None before two readings).
    pub fn cores(&self) -> Option<f64> {
        (self.wall_s > 0.0).then(|| self.cpu_s / self.wall_s)
    }
}
