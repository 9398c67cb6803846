//! CPU a process spends over its steady-state ticks (`mrfa bench loop`'s `cpu_cores`): process
//! CPU time (every thread, the transport's included) over the wall time of the same ticks, and
//! how often it slept and was woken over them (`wakeups_per_tick`: its voluntary context
//! switches, every thread's).
//!
//! Each process measures its own window, from its first tick after the warm-up to its last,
//! so start-up (discovery, election, the first model) and shutdown stay out of the figure, for
//! the runtime and the floor alike, and the sum over the processes cannot exceed the machine.
//! (Dividing the CPU of the whole command by the wall time of the flight alone once gave
//! 4.0 "cores" on this 2-vCPU machine for 64 modules.)

use nix::{
    sys::resource::{UsageWho, getrusage},
    time::{ClockId, clock_gettime},
};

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
    /// Voluntary context switches of the process over the same span: each is a sleep that
    /// something ended (a notification, a timeout).
    #[serde(default)]
    pub wakeups: u64,
    #[serde(skip)]
    ticks: u64,
    #[serde(skip)]
    start: Option<Reading>,
}

/// One reading of the clocks: process CPU [s], monotonic [s], voluntary context switches.
type Reading = (f64, f64, u64);

fn clocks() -> Option<Reading> {
    let s = |c| clock_gettime(c).ok().map(|t| t.tv_sec() as f64 + t.tv_nsec() as f64 * 1e-9);
    let switches = getrusage(UsageWho::RUSAGE_SELF).ok()?.voluntary_context_switches();
    Some((s(ClockId::CLOCK_PROCESS_CPUTIME_ID)?, s(ClockId::CLOCK_MONOTONIC)?, switches.max(0) as u64))
}

impl CpuWindow {
    /// One tick of the window: the first opens it, every [`EVERY`]th moves its end.
    pub fn tick(&mut self) {
        self.ticks += 1;
        if self.ticks == 1 {
            self.start = clocks();
        } else if self.ticks.is_multiple_of(EVERY)
            && let (Some((cpu0, wall0, switches0)), Some((cpu, wall, switches))) = (self.start, clocks())
        {
            self.cpu_s = cpu - cpu0;
            self.wall_s = wall - wall0;
            self.wakeups = switches.saturating_sub(switches0);
        }
    }

    /// Cores used over the window (None before two readings).
    pub fn cores(&self) -> Option<f64> {
        (self.wall_s > 0.0).then(|| self.cpu_s / self.wall_s)
    }

    /// Wake-ups a second over the window (None before two readings).
    pub fn wakeups_per_s(&self) -> Option<f64> {
        (self.wall_s > 0.0).then(|| self.wakeups as f64 / self.wall_s)
    }
}

/// Cores a set of processes used: the sum of their windows' (None when none measured).
pub fn cores_of<'a>(windows: impl IntoIterator<Item = &'a CpuWindow>) -> Option<f64> {
    let cores: Vec<f64> = windows.into_iter().filter_map(CpuWindow::cores).collect();
    (!cores.is_empty()).then(|| cores.iter().sum())
}

/// Wake-ups a tick of a set of processes at `rate_hz`: the sum of their rates over the rate
/// (None when none measured).
pub fn wakeups_per_tick<'a>(windows: impl IntoIterator<Item = &'a CpuWindow>, rate_hz: f64) -> Option<f64> {
    let rates: Vec<f64> = windows.into_iter().filter_map(CpuWindow::wakeups_per_s).collect();
    (!rates.is_empty()).then(|| rates.iter().sum::<f64>() / rate_hz)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_sleep_in_the_window_is_a_wakeup() {
        let mut w = CpuWindow::default();
        w.tick();
        // Readings at ticks 16 and 32: 31 sleeps lie between the first tick and the last reading.
        for _ in 1..32 {
            std::thread::sleep(std::time::Duration::from_micros(200));
            w.tick();
        }
        // Other threads of the test binary can only add to the process's count.
        assert!(w.wakeups >= 31, "{w:?}");
        assert!(w.wakeups_per_s().is_some_and(|r| r > 0.0));
    }

    #[test]
    fn wakeups_per_tick_sum_the_processes_rates() {
        let w = |wakeups, wall_s| CpuWindow { cpu_s: 0.1, wall_s, wakeups, ..Default::default() };
        // 2000/s and 1000/s at 1 kHz: 3 a tick; a window without two readings does not count.
        let windows = [w(4000, 2.0), w(1000, 1.0), CpuWindow::default()];
        approx::assert_abs_diff_eq!(wakeups_per_tick(&windows, 1000.0).unwrap(), 3.0, epsilon = 1e-12);
        assert_eq!(wakeups_per_tick(&[], 1000.0), None);
        approx::assert_abs_diff_eq!(cores_of(&windows).unwrap(), 0.15, epsilon = 1e-12);
        assert_eq!(cores_of(&[]), None);
    }
}
