//! A stopped agent that resumes over a network drains, link by link, what queued up while it
//! was stopped: it must not act on that backlog (it would see its successor's commands late and
//! claim the array back), and once caught up it yields to the newer epoch.

use module_agent::agent::{AgentConfig, AgentCore, AgentTuning, Outbox};
use mrfa_shared::{
    array::ArrayConfig,
    scenario::Scenario,
    wire::{agent_to_all::Presence, epoch_of, plant_to_agent::SensorFrame},
};
use std::path::Path;

fn core(id: u16) -> AgentCore {
    let deploy = Path::new(env!("CARGO_MANIFEST_DIR")).join("../deploy");
    let array = ArrayConfig::from_file(&deploy.join("arrays/mrfa-1.toml")).unwrap();
    let me = *array.module(id).unwrap();
    let scenario = Scenario::from_file(&deploy.join("scenarios/flyable.toml")).unwrap();
    let gains = array_coordinator::control::gains::GainSet::from_file(&deploy.join("params/fly.toml")).unwrap();
    let instance = array.name.clone();
    AgentCore::new(AgentConfig { array, instance, me, scenario, gains, tuning: AgentTuning::default() })
}

fn frame(tick: u64, hash_of: &str) -> SensorFrame {
    let mut f = SensorFrame {
        header: mrfa_shared::wire::Header::new(mrfa_shared::wire::name_hash(hash_of), 0, tick + 1),
        tick,
        t_s: tick as f64 * 1e-3,
        count: 6,
        ..Default::default()
    };
    for (i, m) in f.modules.iter_mut().take(6).enumerate() {
        m.id = i as u16 + 1;
    }
    f
}

/// Everyone's presences, as each of `cores` would send them at its current time.
fn exchange(cores: &mut [AgentCore]) {
    let ps: Vec<Presence> = cores.iter_mut().map(|c| c.presence()).collect();
    for c in cores.iter_mut() {
        for p in &ps {
            c.on_presence(p, &mut Outbox::default());
        }
    }
}

/// The six agents of MRFA-1 after discovery: #4 has claimed term 1.
fn elected() -> Vec<AgentCore> {
    let mut cores: Vec<AgentCore> = [1, 2, 3, 4, 5, 6].into_iter().map(core).collect();
    for _ in 0..3 {
        exchange(&mut cores);
        for c in cores.iter_mut() {
            c.on_idle(true, &mut Outbox::default());
        }
    }
    cores
}

#[test]
fn a_resumed_leader_does_not_act_on_its_backlog_and_yields_once_caught_up() {
    let mut cores = elected();
    let name = "mrfa-1";
    let mut leader = cores.remove(3);
    assert_eq!(leader.claimed_epoch(), Some(epoch_of(1, 4)), "#4 claimed before the mission");
    let mut out = Outbox::default();
    leader.on_sensors(&frame(1, name), &mut out);
    assert!(out.command.is_some(), "#4 leads from the first frame: {:?}", out.events);
    assert_eq!(leader.claimed_epoch(), Some(epoch_of(1, 4)));
    // #4 is stopped at tick 1. Meanwhile #1 took over (term 2) and everyone reached t = 0.5 s:
    // their presences say so, and they arrive before the plant's queued frames.
    let mut p = cores[0].presence();
    p.t_s = 0.5;
    p.epoch_seen = epoch_of(2, 1);
    leader.on_presence(&p, &mut Outbox::default());
    // The backlog: frames 2..=10, far behind the peers. No command, no claim.
    for k in 2..=10 {
        let mut out = Outbox::default();
        leader.on_sensors(&frame(k, name), &mut out);
        assert!(out.command.is_none(), "tick {k}: commanded from a backlog");
        assert!(out.events.iter().all(|e| !e.is(mrfa_shared::wire::agent_to_all::EventKind::Elected)), "tick {k}: claimed");
    }
    // Caught up (a frame as new as the peers): it stands down before it ever commands again.
    let mut out = Outbox::default();
    leader.on_sensors(&frame(500, name), &mut out);
    assert!(out.command.is_none());
    assert_eq!(leader.claimed_epoch(), None, "stood down for the newer epoch");
}

/// The failure of `hang-leader` over Zenoh (1 of 7 CI runs, 2 of 8 under two CPU hogs): the
/// plant's link delivered frame 5 before any presence sent after #4 was stopped, 4 ms after the
/// last frame it handled (no gap on the mission clock). Told by its shell that it did not run,
/// with frames published meanwhile, it listens a member timeout before commanding, and stands
/// down when its peers' newer epoch comes in.
#[test]
fn a_leader_told_it_did_not_run_does_not_command_on_the_first_frame_it_finds() {
    let mut cores = elected();
    let name = "mrfa-1";
    let mut leader = cores.remove(3);
    let mut out = Outbox::default();
    leader.on_sensors(&frame(1, name), &mut out);
    assert!(out.command.is_some());
    // Stopped after tick 1; the first frame it finds is tick 5, nothing newer from its peers.
    let f = frame(5, name);
    leader.advance_clock(&f);
    let mut out = Outbox::default();
    leader.on_stall(&f, 0.3, &mut out);
    leader.on_sensors(&f, &mut out);
    assert!(out.command.is_none(), "commanded with its old epoch on a frame found after a stall");
    // Within the listening timeout its peers' presences show term 2: it stands down.
    let mut p = cores[0].presence();
    p.t_s = 0.008;
    p.epoch_seen = epoch_of(2, 1);
    leader.on_presence(&p, &mut Outbox::default());
    let mut out = Outbox::default();
    leader.on_sensors(&frame(8, name), &mut out);
    assert!(out.command.is_none());
    assert_eq!(leader.claimed_epoch(), None, "stood down for the newer epoch");
    // A starved agent nothing was published for meanwhile (the next frame) is unaffected.
    let mut leader = elected().remove(3);
    leader.on_sensors(&frame(1, name), &mut Outbox::default());
    let f = frame(2, name);
    let mut out = Outbox::default();
    leader.on_stall(&f, 0.03, &mut out);
    leader.on_sensors(&f, &mut out);
    assert!(out.command.is_some(), "the next frame after a starvation is commanded as usual");
}
