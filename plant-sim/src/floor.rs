//! The physical floor of the tick loop for `mrfa bench loop`: the same hops and payloads as a
//! real tick (sensor frame → leader → command → every agent → setpoint → plant) over bare
//! iceoryx2, with no control, allocation, physics or logging in between.

use crate::server::percentile;
use anyhow::Result;
use mrfa_shared::{
    channels::{Channel, Inbox},
    transport::Transport,
    wire::{Frame, Header, agent_to_plant::MotorSetpoint, name_hash, plant_to_agent::SensorFrame},
};
use serde::Serialize;
use std::{
    collections::BTreeSet,
    io::Write,
    path::Path,
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};

/// What the floor run measured.
#[derive(Debug, Serialize)]
pub struct FloorReport {
    /// Ticks measured.
    pub ticks: u64,
    /// Median [µs].
    pub latency_p50_us: f64,
    /// 99th percentile [µs].
    pub latency_p99_us: f64,
    /// Largest [µs].
    pub latency_max_us: f64,
    /// Ticks not complete by their deadline.
    pub deadline_misses: u64,
}

/// Publishes `ticks` frames at `rate_hz` and times the round trip through `modules` agents.
pub fn run(
    instance: &str,
    modules: u16,
    rate_hz: f64,
    ticks: u64,
    out: &Path,
    transport: &impl Transport,
    shutdown: &AtomicBool,
) -> Result<FloorReport> {
    let hash = name_hash(instance);
    let mut sensors = transport.publisher::<SensorFrame>(Channel::Sensors)?;
    let mut setpoints = transport.subscriber::<MotorSetpoint>(Channel::Motor)?;
    let mut wake_agents = transport.notifier(Inbox::Sensors)?;
    let mut inbox = transport.listener(Inbox::Plant)?;
    println!("ready");
    std::io::stdout().flush().ok();
    // Give the agents a moment to connect before the clock starts.
    inbox.wait(Duration::from_millis(500))?;
    let dt = Duration::from_secs_f64(1.0 / rate_hz);
    let mut frame = SensorFrame { count: modules as u32, ..Default::default() };
    for (i, m) in frame.modules.iter_mut().enumerate().take(modules as usize) {
        m.id = i as u16 + 1;
    }
    let mut latencies = Vec::with_capacity(ticks as usize);
    let mut misses = 0;
    let start = Instant::now();
    for k in 0..ticks {
        if shutdown.load(Ordering::Relaxed) {
            break;
        }
        frame.header = Header::new(hash, 0, k + 1);
        frame.tick = k;
        frame.t_s = k as f64 / rate_hz;
        sensors.publish(&frame)?;
        wake_agents.notify()?;
        let published = Instant::now();
        let deadline = start + dt * (k as u32 + 1);
        let mut held = BTreeSet::new();
        let mut done = false;
        loop {
            while let Some(sp) = setpoints.try_recv()? {
                if sp.check(hash).is_ok() && sp.tick == k {
                    held.insert(sp.id);
                }
            }
            if !done && held.len() == modules as usize {
                done = true;
                latencies.push(published.elapsed().as_secs_f64() * 1e6);
            }
            let now = Instant::now();
            if now >= deadline {
                misses += (!done) as u64;
                break;
            }
            inbox.wait(deadline - now)?;
        }
    }
    latencies.sort_by(f64::total_cmp);
    let report = FloorReport {
        ticks: latencies.len() as u64,
        latency_p50_us: percentile(&latencies, 0.5),
        latency_p99_us: percentile(&latencies, 0.99),
        latency_max_us: latencies.last().copied().unwrap_or(0.0),
        deadline_misses: misses,
    };
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join("floor.json"), serde_json::to_string_pretty(&report)?)?;
    Ok(report)
}
