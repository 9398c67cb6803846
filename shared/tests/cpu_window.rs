//! The CPU window reads a spinning thread as about one core and a sleeping one as about none.
//! Its own test binary: the window reads the CPU of the whole process, so the other tests of
//! the library, running in threads beside it, made the idle window read busy under load.

use mrfa_shared::cpu_window::CpuWindow;
use std::time::{Duration, Instant};

#[test]
fn a_busy_window_reads_about_one_core_and_an_idle_one_about_none() {
    let mut busy = CpuWindow::default();
    let t0 = Instant::now();
    let mut x = 0u64;
    while t0.elapsed() < Duration::from_millis(200) {
        for _ in 0..1000 {
            x = std::hint::black_box(x.wrapping_mul(6364136223846793005).wrapping_add(1));
        }
        busy.tick();
    }
    let mut idle = CpuWindow::default();
    for _ in 0..=64 {
        std::thread::sleep(Duration::from_millis(2));
        idle.tick();
    }
    let (b, i) = (busy.cores().unwrap(), idle.cores().unwrap());
    // Behaviour, not speed: a spinning thread is on a core (unless the machine preempts it
    // for most of the time), a sleeping one is not.
    assert!(b > 0.2 && b < 1.5, "busy {b}");
    assert!(i < 0.2, "idle {i}");
    assert!(CpuWindow::default().cores().is_none());
}
