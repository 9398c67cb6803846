//! The Zenoh worker threads of an array's processes (agents, plant, the bench floor's roles).
//!
//! Zenoh 1.10 runs five tokio runtimes per process (app, acceptor, tx, 2 × rx, net: six worker
//! threads, plus blocking pools), read once from the `ZENOH_RUNTIME` environment variable (RON)
//! at its first use. Seven processes of MRFA-1 then keep 42+ worker threads on two vCPUs, and
//! every frame crosses threads that compete with the tick's own. Handing every runtime over to
//! `app` leaves one worker thread per process. Measured (`mrfa bench loop --transport zenoh
//! --modules 6 --rate 1000 --ticks 5000 --json`, rounds interleaved with the default, README's
//! knob table, medians of 4 rounds): runtime p50 1730 → 781 µs, misses 96 → 52 %, CPU 1.70 →
//! 1.41 cores; the bare-Zenoh floor's p50 523 → 398 µs and CPU 1.15 → 0.83 cores.
//!
//! A `ZENOH_RUNTIME` set by the user wins (it is then the user's knob).

/// Every Zenoh runtime handed over to `app`, which keeps its default single worker thread.
pub const ARRAY_RUNTIME: &str = "(rx: (handover: app), acc: (handover: app), tx: (handover: app), net: (handover: app))";

/// The variable Zenoh reads its runtime layout from.
pub const RUNTIME_ENV: &str = "ZENOH_RUNTIME";

/// Sets [`ARRAY_RUNTIME`] for this process unless `ZENOH_RUNTIME` is already set; returns the
/// layout in force. Call first in `main`, before any thread exists (with the real-time policy).
pub fn configure_array_process() -> String {
    match std::env::var(RUNTIME_ENV) {
        Ok(set) => set,
        Err(_) => {
            // SAFETY: called first in main, before this process starts any thread (as the
            // real-time policy, `crate::realtime::apply`), so nothing reads the environment
            // concurrently.
            unsafe { std::env::set_var(RUNTIME_ENV, ARRAY_RUNTIME) };
            ARRAY_RUNTIME.to_string()
        }
    }
}
