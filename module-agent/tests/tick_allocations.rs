//! Heap allocations of the agent's tick path in steady state (issue 13 item 4): MRFA-1's six
//! agent cores hover in one thread, wired to each other in memory as the shell wires them to
//! the transport (presences, the sensor frame, the leader's command, setpoints), with a plant
//! that follows each motor's setpoint through the ESC's first-order lag. After the warm-up
//! (election, first model, arming), each core's handlers are counted on this thread alone,
//! the coordinator journal of `mrfa fly` included.

use module_agent::agent::{AgentConfig, AgentCore, AgentTuning, Outbox};
use mrfa_shared::wire::agent_to_plant::Hold;
use mrfa_shared::{
    ModuleId,
    alloc_count::{CountingAlloc, thread_allocations},
    array::ArrayConfig,
    scenario::Scenario,
    wire::{
        Header, MAX_MODULES,
        agent_to_all::Presence,
        coordinator_to_agent::ArrayCommand,
        name_hash,
        plant_to_agent::{ModuleReading, SensorFrame},
    },
};

#[global_allocator]
static ALLOC: CountingAlloc = CountingAlloc;

const ARRAY: &str = include_str!("../../deploy/arrays/mrfa-1.toml");
const SCENARIO: &str = include_str!("../../deploy/scenarios/hover.toml");
const GAINS: &str = include_str!("../../deploy/params/fly.toml");
const INSTANCE: &str = "alloc-test";

/// One agent and what it last sent.
struct Node {
    core: AgentCore,
    out: Outbox,
    presence: Option<Presence>,
    /// Motor: last setpoint and the ESC's output.
    u: f64,
    w: f64,
}

struct Counts {
    leader: u64,
    follower: u64,
    ticks: u64,
}

/// Flies the hover for `ticks`, counting from `warmup` on (~115 lines: a miniature of the
/// agent and plant shells, every process in one loop so that one allocator counts them).
fn fly(ticks: u64, warmup: u64) -> Counts {
    let array = ArrayConfig::from_str(ARRAY, "mrfa-1").unwrap();
    let scenario = Scenario::from_str(SCENARIO, "hover").unwrap();
    let gains = array_coordinator::control::gains::GainSet::from_str(GAINS, "fly").unwrap();
    let dt_s = scenario.control_dt_s();
    let tau_s = scenario.environment.motor_tau_s;
    let mut nodes: Vec<Node> = array
        .modules
        .iter()
        .map(|m| {
            let cfg = AgentConfig {
                array: array.clone(),
                instance: INSTANCE.into(),
                me: *m,
                scenario: scenario.clone(),
                gains: gains.clone(),
                tuning: AgentTuning { causal_transport: true, ..AgentTuning::default() },
            };
            let mut core = AgentCore::new(cfg);
            // The coordinator journal of `mrfa fly`, written to a sink.
            core.keep_journal(&module_agent::journal::Header {
                format: module_agent::journal::FORMAT,
                module_id: m.id,
                instance: INSTANCE.into(),
                build_id: String::new(),
                array_toml: ARRAY.into(),
                scenario_toml: SCENARIO.into(),
                gains_toml: GAINS.into(),
            });
            Node { core, out: Outbox::default(), presence: None, u: 0.0, w: 0.0 }
        })
        .collect();
    // Discovery: everyone hears everyone, then elects.
    for _ in 0..3 {
        let ps: Vec<Presence> = nodes.iter_mut().map(|n| n.core.presence()).collect();
        for n in &mut nodes {
            for p in &ps {
                n.core.on_presence(p, &mut n.out);
            }
            n.core.on_idle(false, &mut n.out);
            n.out = Outbox::default();
        }
    }
    let hash = name_hash(INSTANCE);
    let mut frame = SensorFrame::default();
    let mut presences: Vec<Presence> = Vec::with_capacity(MAX_MODULES);
    let mut command: Option<ArrayCommand> = None;
    let mut counts = Counts { leader: 0, follower: 0, ticks: 0 };
    for k in 0..ticks {
        let t_s = k as f64 * dt_s;
        // The plant: each module on the reference, its ESC following the last setpoint.
        let z = scenario.profile.at(t_s)[0];
        frame.header = Header::new(hash, 0, k + 1);
        frame.tick = k;
        frame.t_s = t_s;
        frame.count = nodes.len() as u32;
        for (slot, n) in frame.modules.iter_mut().zip(&mut nodes) {
            n.w += (n.u - n.w) * (dt_s / tau_s).min(1.0);
            *slot =
                ModuleReading { id: n.core.id(), z_m: z.value, vz_m_s: z.d1, esc_output: n.w, esc_input: n.u, ..ModuleReading::default() };
        }
        presences.clear();
        presences.extend(nodes.iter_mut().filter_map(|n| n.presence.take()));
        let counted = k >= warmup;
        for n in &mut nodes {
            let before = thread_allocations();
            n.core.advance_clock(&frame);
            for p in &presences {
                n.core.on_presence(p, &mut n.out);
            }
            if n.core.wants_liveness() {
                n.core.on_liveness(|_| None);
            }
            n.core.on_sensors(&frame, &mut n.out);
            let spent = thread_allocations() - before;
            if counted {
                let is_leader = n.core.claimed_epoch().is_some();
                *(if is_leader { &mut counts.leader } else { &mut counts.follower }) += spent;
            }
            if let Some(c) = n.out.command.take() {
                command = Some(c);
            }
        }
        for n in &mut nodes {
            let before = thread_allocations();
            if let Some(c) = &command {
                n.core.on_command(c, &mut n.out);
            }
            // The shell's flush: frames leave, the outbox keeps its capacity.
            if let Some(p) = n.out.presence.take() {
                n.presence = Some(p);
            }
            for sp in n.out.setpoints.drain(..) {
                if matches!(Hold::try_from(sp.hold), Ok(Hold::Command | Hold::Hold)) {
                    n.u = sp.u;
                }
            }
            n.out.events.clear();
            n.out.replies.clear();
            n.core.write_journal(|bytes| std::io::Write::write_all(&mut std::io::sink(), bytes)).unwrap();
            let spent = thread_allocations() - before;
            if counted {
                let is_leader = n.core.claimed_epoch().is_some();
                *(if is_leader { &mut counts.leader } else { &mut counts.follower }) += spent;
            }
        }
        command = None;
        if counted {
            counts.ticks += 1;
        }
    }
    let leaders: Vec<ModuleId> = nodes.iter().filter(|n| n.core.claimed_epoch().is_some()).map(|n| n.core.id()).collect();
    assert_eq!(leaders, [4], "one leader, the most central");
    assert!(nodes.iter().all(|n| n.core.leader() == 4));
    counts
}

#[test]
fn the_tick_path_allocates_nothing_in_steady_state() {
    let c = fly(3000, 1500);
    let per = |n: u64, per_tick: u64| n as f64 / (c.ticks * per_tick) as f64;
    println!("allocations per tick: leader {:.2}, follower {:.2}", per(c.leader, 1), per(c.follower, 5));
    assert_eq!(c.follower, 0, "followers allocated {} times in {} ticks", c.follower, c.ticks);
    assert_eq!(c.leader, 0, "the leader allocated {} times in {} ticks", c.leader, c.ticks);
}
