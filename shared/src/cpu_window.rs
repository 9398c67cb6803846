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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_busy_window_reads_about_one_core_and_an_idle_one_about_none() {
        let mut busy = CpuWindow::default();
        let t0 = std::time::Instant::now();
        let mut x = 0u64;
        while t0.elapsed() < std::time::Duration::from_millis(200) {
            for _ in 0..1000 {
                x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
            }
            busy.tick();
        }
        let mut idle = CpuWindow::default();
        for _ in 0..=EVERY * 4 {
            std::thread::sleep(std::time::Duration::from_millis(2));
            idle.tick();
        }
        let (b, i) = (busy.cores().unwrap(), idle.cores().unwrap());
        // Behaviour, not speed: a spinning thread is on a core (unless the machine preempts it
        // for most of the time), a sleeping one is not.
        assert!(b > 0.2 && b < 1.5, "busy {b}");
        assert!(i < 0.2, "idle {i}");
        assert!(CpuWindow::default().cores().is_none());
    }
}
