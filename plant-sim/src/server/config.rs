//! What plant-sim is asked to run, and what it reports.

use crate::tick_latency::LatencyStats;
use mrfa_shared::{alloc_count::TickAllocations, array::ArrayConfig, scenario::Scenario, wire::RejectCounts};
use serde::Serialize;
use std::{path::PathBuf, time::Duration};

/// How plant-sim runs.
#[derive(Debug, Clone)]
pub struct ServerConfig {
    /// Array (the bodies at start).
    pub array: ArrayConfig,
    /// Scenario (environment, rates, duration, initial state).
    pub scenario: Scenario,
    /// Array instance name (channel namespace).
    pub instance: String,
    /// Lockstep instead of real time.
    pub lockstep: bool,
    /// Wait for a START request before tick 0.
    pub wait_start: bool,
    /// Run folder for the logs.
    pub out: PathBuf,
    /// Seed of gusts and sensor noise.
    pub seed: u64,
    /// Lockstep: longest wall time to wait for the setpoints of one tick.
    pub lockstep_guard: Duration,
    /// Mission duration [s] (infinite: until STOP).
    pub duration_s: f64,
    /// Pause before each scheduled scenario event and announce it (EVENT_DUE) for the
    /// launcher, which executes it and resumes the clock.
    pub scheduled_events: bool,
}

/// What a run measured (written as plant.json).
#[derive(Debug, Clone, Default, Serialize)]
pub struct ServerReport {
    /// Ticks stepped.
    pub ticks: u64,
    /// Mission time reached [s].
    pub sim_time_s: f64,
    /// Wall time from tick 0 [s].
    pub wall_time_s: f64,
    /// Tick latency and deadline misses ([`crate::tick_latency`]): a tick is timed from
    /// publishing its frame to holding the last expected setpoint computed from it.
    #[serde(flatten)]
    pub latency: LatencyStats,
    /// Real time: ticks that started more than one period late (the schedule was re-anchored).
    pub overruns: u64,
    /// Setpoints applied.
    pub setpoints_applied: u64,
    /// Setpoints refused because the frame they were computed from is older than the ESC
    /// timeout.
    pub stale_setpoints_refused: u64,
    /// Commands named by applied setpoints that had not arrived yet when the run stopped
    /// (setpoints that overtook their command: Zenoh does not order frames of two senders).
    pub commands_in_flight_at_stop: u64,
    /// Of those, the ones that had still not arrived after waiting for them: `mrfa verify`
    /// reports each as an S3 violation.
    pub commands_missing_at_stop: u64,
    /// Frames dropped.
    pub rejects: RejectCounts,
    /// Frames its transport dropped before any check.
    pub transport_drops: mrfa_shared::transport::Drops,
    /// First crash: "t = … s: why".
    pub crash: Option<String>,
    /// Heap allocations of the process over its ticks after the first
    /// [`WARMUP_TICKS`](mrfa_shared::cpu_window::WARMUP_TICKS) (frame, setpoints, step, logs; [`mrfa_shared::alloc_count`]).
    pub allocations: TickAllocations,
    /// CPU over the same ticks.
    pub cpu: mrfa_shared::cpu_window::CpuWindow,
}
