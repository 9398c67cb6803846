//! The plant side of the physical floor of the tick loop for `mrfa bench loop`: the same hops and payloads as a
//! real tick (sensor frame → leader → command → every agent → setpoint → plant) over bare
//! transport, with no control, allocation, physics or logging in between.

use anyhow::Result;
use mrfa_shared::{
    channels::{Channel, Inbox},
    cpu_window::CpuWindow,
    transport::Transport,
    wire::{Frame, Header, agent_to_plant::MotorSetpoint, name_hash, plant_to_agent::SensorFrame},
};
use plant_sim::tick_latency::{LatencyStats, TickLatency};
use std::{
    io::Write,
    path::Path,
    sync::atomic::{AtomicBool, Ordering},
    time::{Duration, Instant},
};

/// Publishes `ticks` frames at `rate_hz` and times the round trip through `modules` agents.
pub fn run(
    instance: &str,
    modules: u16,
    rate_hz: f64,
    ticks: u64,
    out: &Path,
    transport: &impl Transport,
    shutdown: &AtomicBool,
) -> Result<LatencyStats> {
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
    // Same measurement as the runtime's (plant-sim/src/tick_latency.rs): a tick is timed to
    // its last agent's setpoint, whenever it arrives.
    let mut latency = TickLatency::new((rate_hz.ceil() as usize).max(1), ticks as usize);
    let mut cpu = CpuWindow::default();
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
        latency.publish(k, published, deadline, 1..=modules);
        loop {
            while let Some(sp) = setpoints.try_recv()? {
                if sp.check(hash).is_ok() {
                    latency.answer(sp.id, sp.tick, Instant::now());
                }
            }
            let now = Instant::now();
            if now >= deadline {
                break;
            }
            inbox.wait(deadline - now)?;
        }
        if k >= mrfa_shared::cpu_window::WARMUP_TICKS {
            cpu.tick();
        }
    }
    let report = latency.finish();
    std::fs::create_dir_all(out)?;
    let mut json = serde_json::to_value(&report)?;
    json["cpu"] = serde_json::to_value(cpu)?;
    std::fs::write(out.join("floor.json"), serde_json::to_string_pretty(&json)?)?;
    Ok(report)
}
