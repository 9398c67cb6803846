//! `mrfa fly`, `up`, `status` and the default flight.

use crate::{files, flight, launcher};
use anyhow::Result;
use mrfa_shared::{
    channels::Channel,
    transport::{Transport, any::TransportArgs},
    wire::{agent_to_all::Presence, coordinator_to_agent::ArrayCommand},
};
use serde::Serialize;
use std::{
    collections::BTreeMap,
    time::{Duration, Instant},
};

/// Flies and prints the summary.
pub fn fly(opts: &launcher::FlyOptions, json: bool) -> Result<()> {
    let shutdown = mrfa_shared::shutdown_on_signals()?;
    let scenario = files::load_scenario(&opts.scenario)?;
    if !json {
        let array = opts.array.clone().unwrap_or(scenario.array.clone());
        eprintln!("flying {} on {array}: starting plant-sim and the module agents …", scenario.name);
    }
    let run = launcher::fly(opts, shutdown)?;
    let summary = flight::summarize(&run, &scenario, opts.lockstep)?;
    if json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{}", flight::describe(&summary, &run.out));
    }
    Ok(())
}

/// `cargo run --release` with no arguments: MRFA-1 flies the flagship scenario as 7 processes.
pub fn default_flight() -> Result<()> {
    println!("MRFA-1 flies the `flagship` scenario as 7 processes over iceoryx2: plant-sim + 6 module agents.");
    println!("The `flyable` profile (MATH.md §15) with a follower killed at 4 s (restarted at 8 s) and the leader killed");
    println!("mid-turn at 14.5 s (failover to the next most central module in a higher epoch; restarted at 16.5 s).");
    println!("(In-process alternatives: `mrfa sim`, `mrfa report`; everything else: `mrfa --help`.)");
    let opts = launcher::FlyOptions {
        scenario: "flagship".into(),
        array: Some("mrfa-1".into()),
        instance: None,
        lockstep: false,
        out: None,
        seed: None,
        duration_s: None,
        progress: std::io::IsTerminal::is_terminal(&std::io::stderr()),
        transport: Default::default(),
        hosts: None,
        realtime: Default::default(),
        record: true,
        journal: true,
        ground: true,
        ground_listen: None,
        view: None,
    };
    fly(&opts, false)
}

/// One module as `status` shows it.
#[derive(Debug, Serialize)]
pub struct MemberStatus {
    /// Id.
    pub id: u16,
    /// Cell (q, r).
    pub cell: [i32; 2],
    /// "cw" / "ccw".
    pub hand: &'static str,
    /// Health code.
    pub motor_health: u8,
    /// Leader it follows.
    pub leader_seen: u16,
    /// Highest epoch it saw.
    pub epoch_seen: u64,
    /// Mission time of its last presence.
    pub t_s: f64,
    /// Its slot of the latest command.
    pub u: Option<f64>,
}

/// `mrfa status` output.
#[derive(Debug, Serialize)]
pub struct Status {
    /// Instance.
    pub array: String,
    /// Live processes (node names).
    pub processes: Vec<String>,
    /// Members heard from.
    pub members: Vec<MemberStatus>,
    /// Leader of the latest command.
    pub leader: Option<u16>,
    /// Its epoch.
    pub epoch: Option<u64>,
    /// Tick of the latest command.
    pub tick: Option<u64>,
}

/// Prints the live state of a running array (listens for 300 ms).
pub fn status(array: &str, json: bool, targs: &TransportArgs) -> Result<()> {
    let (t, processes) = crate::live::open_running(array, "status", targs)?;
    let mut presence = t.subscriber::<Presence>(Channel::Presence)?;
    let mut commands = t.subscriber::<ArrayCommand>(Channel::Command)?;
    let mut seen: BTreeMap<u16, Presence> = BTreeMap::new();
    let mut last_cmd: Option<ArrayCommand> = None;
    let until = Instant::now() + Duration::from_millis(300);
    while Instant::now() < until {
        while let Some(p) = presence.try_recv()? {
            seen.insert(p.id, p);
        }
        while let Some(c) = commands.try_recv()? {
            last_cmd = Some(c);
        }
        std::thread::sleep(Duration::from_millis(5)); // a one-shot observer, not a control path
    }
    let members = seen
        .values()
        .map(|p| MemberStatus {
            id: p.id,
            cell: [p.cell_q, p.cell_r],
            hand: if mrfa_shared::Hand::from_kappa(p.kappa) == Some(mrfa_shared::Hand::Cw) { "cw" } else { "ccw" },
            motor_health: p.motor_health,
            leader_seen: p.leader_seen,
            epoch_seen: p.epoch_seen,
            t_s: p.t_s,
            u: last_cmd.as_ref().and_then(|c| c.slot(p.id)),
        })
        .collect();
    let s = Status {
        array: array.into(),
        processes,
        members,
        leader: last_cmd.as_ref().map(|c| c.leader_id),
        epoch: last_cmd.as_ref().map(|c| c.epoch),
        tick: last_cmd.as_ref().map(|c| c.tick),
    };
    if json {
        println!("{}", serde_json::to_string_pretty(&s)?);
    } else {
        println!("array {}: {} live processes; leader {:?}, epoch {:?}, tick {:?}", s.array, s.processes.len(), s.leader, s.epoch, s.tick);
        for m in &s.members {
            println!(
                "  #{:<3} cell ({:>2}, {:>2}) {:<3} health {} follows #{} (epoch {}) t = {:.3} s  u = {}",
                m.id,
                m.cell[0],
                m.cell[1],
                m.hand,
                m.motor_health,
                m.leader_seen,
                m.epoch_seen,
                m.t_s,
                m.u.map_or("-".into(), |u| format!("{u:.4}"))
            );
        }
    }
    Ok(())
}
