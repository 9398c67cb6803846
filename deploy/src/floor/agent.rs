//! The agent side of the bare-transport floor for `mrfa bench loop`: the same hops and payload
//! sizes as a real tick, without election, control or allocation.

use anyhow::Result;
use module_agent::wake;
use mrfa_shared::{
    channels::{Channel, Inbox},
    cpu_window::CpuWindow,
    transport::Transport,
    wire::{Header, agent_to_plant::MotorSetpoint, coordinator_to_agent::ArrayCommand, name_hash, plant_to_agent::SensorFrame},
};
use std::{
    io::Write,
    sync::atomic::{AtomicBool, Ordering},
    time::Duration,
};

/// Relays frames until `shutdown`: module `leader` answers each sensor frame with a command;
/// every module answers each command with its setpoint. Returns the CPU it used over the
/// commands of ticks after the warm-up.
pub fn run(instance: &str, id: u16, leader: u16, transport: &impl Transport, shutdown: &AtomicBool) -> Result<CpuWindow> {
    let hash = name_hash(instance);
    let mut sensors = transport.subscriber::<SensorFrame>(Channel::Sensors)?;
    let mut command_pub = transport.publisher::<ArrayCommand>(Channel::Command)?;
    let mut command_sub = transport.subscriber::<ArrayCommand>(Channel::Command)?;
    let mut motor = transport.publisher::<MotorSetpoint>(Channel::Motor)?;
    let mut wake_agents = transport.notifier(Inbox::Agents)?;
    let mut wake_plant = transport.notifier(Inbox::Plant)?;
    // The same wake-up pattern as the runtime (module_agent::wake): the leader on sensor
    // frames, a follower on sensor frames and commands.
    let mut inbox = transport.listeners(&[Inbox::Sensors, Inbox::Agents])?;
    let mask = if id == leader { wake::Wake::LEADER } else { wake::Wake::FOLLOWER };
    println!("ready");
    std::io::stdout().flush().ok();
    let mut seq = 0;
    let mut cmd = ArrayCommand::default();
    let mut cpu = CpuWindow::default();
    while !shutdown.load(Ordering::Relaxed) {
        inbox.wait_on(mask, Duration::from_millis(50))?;
        while let Some(f) = sensors.try_recv()? {
            if id == leader {
                seq += 1;
                cmd.header = Header::new(hash, id, seq);
                cmd.tick = f.tick;
                cmd.leader_id = id;
                cmd.count = f.count;
                command_pub.publish(&cmd)?;
                wake_agents.notify()?;
            }
        }
        while let Some(c) = command_sub.try_recv()? {
            seq += 1;
            let sp = MotorSetpoint {
                header: Header::new(hash, id, seq),
                tick: c.tick,
                command_tick: c.tick,
                membership_version: c.membership_version,
                id,
                ..Default::default()
            };
            motor.publish(&sp)?;
            wake_plant.notify()?;
            if c.tick >= mrfa_shared::cpu_window::WARMUP_TICKS {
                cpu.tick();
            }
        }
    }
    Ok(cpu)
}
