//! Unit tests of the coordinator role: model builds, lost and leaving members, ramps, and the
//! bumpless handover (estimate, landing, ramps) to a new leader.

use super::*;
use crate::membership::Member;
use mrfa_shared::array::ArrayConfig;

struct World {
    array: ArrayConfig,
    scenario: Scenario,
    gains: GainSet,
    docked: BTreeMap<ModuleId, ModuleSpec>,
    leaving: BTreeSet<ModuleId>,
    last_u: BTreeMap<ModuleId, (f64, f64)>,
    dead: BTreeSet<ModuleId>,
}

fn world() -> World {
    let array = ArrayConfig::from_str(include_str!("../../../deploy/arrays/mrfa-1.toml"), "mrfa-1").unwrap();
    let docked = array.modules.iter().map(|m| (m.id, *m)).collect();
    World {
        scenario: Scenario::from_str(include_str!("../../../deploy/scenarios/flyable.toml"), "flyable").unwrap(),
        gains: GainSet::from_str(include_str!("../../../deploy/params/fly.toml"), "fly").unwrap(),
        array,
        docked,
        leaving: BTreeSet::new(),
        last_u: BTreeMap::new(),
        dead: BTreeSet::new(),
    }
}

fn live(w: &World, ids: &[ModuleId]) -> Vec<Member> {
    ids.iter()
        .map(|id| Member {
            spec: w.docked[id],
            health: MotorHealth::Healthy,
            last_seen_s: 1.0,
            epoch_seen: 0,
            leader_seen: 4,
            leaving: false,
        })
        .collect()
}

/// One tick at `t_s` with these live members; the command and the notes' kinds.
fn tick(role: &mut LeaderRole, w: &World, live_ids: &[ModuleId], t_s: f64) -> (Option<ArrayCommand>, Vec<Note>) {
    tick_with(role, w, &live(w, live_ids), t_s)
}

/// The same with these members as they are (their motor health, say).
fn tick_with(role: &mut LeaderRole, w: &World, members: &[Member], t_s: f64) -> (Option<ArrayCommand>, Vec<Note>) {
    let setup = RoleSetup { me: 4, params: &w.array.params, scenario: &w.scenario, gains: &w.gains };
    let roster = Roster { now_s: t_s, docked: &w.docked, live: members, leaving: &w.leaving, last_u: &w.last_u };
    // On the reference, at rest: the command is the hover allocation.
    let z = w.scenario.profile.at(t_s)[0];
    let reading = ModuleReading { id: 4, z_m: z.value, vz_m_s: z.d1, ..Default::default() };
    let mut notes = Vec::new();
    let c = role.tick(&setup, &roster, &w.dead, 7, ((t_s * 1000.0) as u64, t_s, Some(&reading)), &mut notes);
    (c, notes)
}

fn kinds(notes: &[Note]) -> Vec<EventKind> {
    notes.iter().map(|n| n.kind).collect()
}

#[test]
fn the_first_tick_builds_the_model_and_commands_every_live_member() {
    let (w, mut role) = (world(), LeaderRole::default());
    let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0);
    let c = c.expect("a command");
    assert_eq!(c.members(), &[1, 2, 3, 4, 5, 6]);
    assert_eq!((c.epoch, c.leader_id, c.membership_version), (7, 4, 1));
    assert!(c.u[..6].iter().all(|u| (0.0..=1.0).contains(u)), "{:?}", &c.u[..6]);
    assert_eq!(kinds(&notes), [EventKind::Reallocated, EventKind::Control]);
    // Same roster: no rebuild, no note, same version.
    let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.001);
    assert_eq!(c.unwrap().membership_version, 1);
    assert!(notes.is_empty(), "{notes:?}");
}

#[test]
fn a_lost_member_is_reallocated_around_and_never_commanded() {
    let (mut w, mut role) = (world(), LeaderRole::default());
    tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0);
    w.last_u.insert(2, (1.0, 0.3));
    w.dead.insert(2);
    let (c, notes) = tick(&mut role, &w, &[1, 3, 4, 5, 6], 1.001);
    let c = c.unwrap();
    assert_eq!(c.members(), &[1, 3, 4, 5, 6], "S3: a lost module is told nothing");
    assert_eq!(c.membership_version, 2);
    assert_eq!(kinds(&notes), [EventKind::MemberLost, EventKind::Reallocated, EventKind::Control]);
    assert_eq!((notes[0].about, notes[0].value), (2, 1.0), "lost, and the transport said so: {:?}", notes[0]);
    // Its mass stays in the model; its motor is stuck at what its ESC still holds.
    let roster = Roster { now_s: 1.001, docked: &w.docked, live: &live(&w, &[1, 3, 4, 5, 6]), leaving: &w.leaving, last_u: &w.last_u };
    let slots = roster.slots();
    assert_eq!(slots.len(), 6);
    assert_eq!(slots[1].1, Slot::Lost);
    let env = &w.scenario.environment;
    assert!(matches!(roster.slot_health(2, Slot::Lost, env.esc_timeout_s, env.motor_tau_s), MotorHealth::Stuck(_)));
    // Past the ESC timeout it is dead (its ESC has stopped the motor).
    let later = Roster { now_s: 1.0 + env.esc_timeout_s + 0.5, ..roster };
    assert_eq!(later.slot_health(2, Slot::Lost, env.esc_timeout_s, env.motor_tau_s), MotorHealth::Dead);
    // It comes back: joined, rebuilt, commanded again.
    let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.002);
    assert_eq!(c.unwrap().members(), &[1, 2, 3, 4, 5, 6]);
    assert_eq!(kinds(&notes)[0], EventKind::MemberJoined);
}

#[test]
fn a_leaving_member_keeps_its_mass_and_is_ramped_out_to_its_own_weight() {
    // In the climb's acceleration (1.2 s): every module's share is above its own weight.
    let (mut w, mut role) = (world(), LeaderRole::default());
    let (c, _) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.2);
    let share = c.unwrap().u[5];
    w.leaving.insert(6);
    let members = live(&w, &[1, 2, 3, 4, 5, 6]);
    let roster = Roster { now_s: 1.2, docked: &w.docked, live: &members, leaving: &w.leaving, last_u: &w.last_u };
    assert_eq!(roster.slots()[5].1, Slot::Leaving(MotorHealth::Healthy));
    let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.201);
    let c = c.unwrap();
    assert_eq!(c.membership_version, 2, "{notes:?}");
    assert!(notes.iter().any(|n| n.about == 6 && n.text.contains("ramps out")), "{notes:?}");
    assert_eq!(c.members(), &[1, 2, 3, 4, 5, 6], "it is live: it is told its share");
    approx::assert_abs_diff_eq!(c.u[5], share, epsilon = 0.01); // the ramp starts where it was
    let own = w.array.params.hover_u();
    let mut last = c.u[5];
    for k in 2..=400 {
        let c = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.2 + k as f64 * 0.001).0.unwrap();
        assert!(approx::abs_diff_eq!(c.u[5], last, epsilon = 0.01), "tick {k}: a step from {last} to {}", c.u[5]);
        last = c.u[5];
    }
    approx::assert_abs_diff_eq!(last, own, epsilon = 1e-9); // it carries its own weight, then stays there
    assert!((share - own).abs() > 0.02, "the test moves something: share {share}, own {own}");
    // A degraded motor (thrust η K_f u) carries its own weight at own / η.
    let (mut w, mut role) = (world(), LeaderRole::default());
    let mut members = live(&w, &[1, 2, 3, 4, 5, 6]);
    members[5].health = MotorHealth::Degraded(0.8);
    tick_with(&mut role, &w, &members, 1.2);
    w.leaving.insert(6);
    let last = (1..=400).map(|k| tick_with(&mut role, &w, &members, 1.2 + k as f64 * 0.001).0.unwrap()).last().unwrap();
    approx::assert_abs_diff_eq!(last.u[5], own / 0.8, epsilon = 1e-9);
}

#[test]
fn a_member_that_comes_back_is_ramped_in_and_a_lost_one_drops_out_at_once() {
    let (mut w, mut role) = (world(), LeaderRole::default());
    // In hover (3.5–4.5 s of flyable): the same share all along.
    let (c, _) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 3.6);
    let share = c.unwrap().u[1];
    // Lost (and its ESC timed out): its column is gone on the next tick.
    w.last_u.insert(2, (3.6, share));
    let (c, _) = tick(&mut role, &w, &[1, 3, 4, 5, 6], 3.7);
    assert_eq!(c.unwrap().members(), &[1, 3, 4, 5, 6]);
    // Back: 0 on its first tick, then up a smooth ramp to its share over ramp_s.
    let ramp_s = w.scenario.control.ramp_s;
    let (c, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 3.8);
    assert!(notes.iter().any(|n| n.about == 2 && n.text.contains("ramps into")), "{notes:?}");
    let mut last = c.unwrap().u[1];
    assert!(last < 1e-9, "the first share of a module that comes back is 0, not {last}");
    let mut halfway = 0.0;
    for k in 1..=((ramp_s + 0.05) * 1000.0) as usize {
        let t = 3.8 + k as f64 * 0.001;
        let u = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], t).0.unwrap().u[1];
        assert!(approx::abs_diff_eq!(u, last, epsilon = 0.005), "t = {t}: a step from {last} to {u}");
        if (t - 3.8 - ramp_s / 2.0).abs() < 5e-4 {
            halfway = u;
        }
        last = u;
    }
    approx::assert_abs_diff_eq!(halfway, share / 2.0, epsilon = 0.01);
    approx::assert_abs_diff_eq!(last, share, epsilon = 1e-6); // and no step where the ramp ends
    assert!(role.ramps.is_empty(), "the ramp is over: {:?}", role.ramps);
    // Lost again mid-ramp: no ramp survives it.
    tick(&mut role, &w, &[1, 3, 4, 5, 6], 4.0);
    tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 5.0);
    w.last_u.insert(2, (5.0, 0.0));
    let (c, _) = tick(&mut role, &w, &[1, 3, 4, 5, 6], 5.05);
    assert_eq!(c.unwrap().members(), &[1, 3, 4, 5, 6]);
    assert!(role.ramps.is_empty(), "{:?}", role.ramps);
}

/// A fresh role on module `me` and the reading it takes at `t_s` of the array's state,
/// given at module 4's centre (height, vertical speed, ZYX angles, body rates).
fn fresh_leader(w: &World, me: ModuleId, state: (f64, f64, [f64; 3], [f64; 3])) -> (LeaderRole, ModuleReading) {
    use array_coordinator::coordinator::world_z_row;
    let (z4, vz4, euler, rates) = state;
    let centre = |id: ModuleId| w.docked[&id].cell.centre_m(w.array.params.side_m);
    let lever = centre(me) - centre(4);
    let (e, om) = (Vector3::from(euler), Vector3::from(rates));
    let row = world_z_row(&e);
    let reading = ModuleReading {
        id: me,
        z_m: z4 + row.dot(&lever),
        vz_m_s: vz4 + row.dot(&om.cross(&lever)),
        euler_rad: euler,
        body_rate_rad_s: rates,
        ..Default::default()
    };
    (LeaderRole::default(), reading)
}

fn command_of(w: &World, role: &mut LeaderRole, me: ModuleId, reading: &ModuleReading, t_s: f64) -> ArrayCommand {
    let members = live(w, &[1, 2, 3, 4, 5, 6]);
    let setup = RoleSetup { me, params: &w.array.params, scenario: &w.scenario, gains: &w.gains };
    let roster = Roster { now_s: t_s, docked: &w.docked, live: &members, leaving: &w.leaving, last_u: &w.last_u };
    role.tick(&setup, &roster, &w.dead, 7, ((t_s * 1000.0).round() as u64, t_s, Some(reading)), &mut Vec::new()).unwrap()
}

#[test]
fn a_new_leader_commands_what_the_old_one_did() {
    // The control law is memoryless (docs/control.md): a leader elected this tick, about
    // another module, has no state to warm up. On the reference at rest the two models
    // agree exactly; moving, they regulate points a lever arm apart and differ by that.
    let w = world();
    let hover = w.scenario.profile.at(4.0)[0].value;
    let at_rest = (hover, 0.0, [0.0; 3], [0.0; 3]);
    let (mut a, ra) = fresh_leader(&w, 4, at_rest);
    let (mut b, rb) = fresh_leader(&w, 1, at_rest);
    let (old, new) = (command_of(&w, &mut a, 4, &ra, 4.0), command_of(&w, &mut b, 1, &rb, 4.0));
    for i in 0..6 {
        approx::assert_abs_diff_eq!(old.u[i], new.u[i], epsilon = 1e-9);
    }
    // Moving: the paper's models about #4 and #1 regulate points a lever arm apart, and
    // their commands differ by that (the model's bias, not a controller state); the
    // CoM-aware models of both regulate the centre of mass and agree exactly.
    let moving = (hover - 0.002, 0.005, [0.1f64.to_radians(), -0.1f64.to_radians(), 0.0], [0.01, -0.01, 0.0]);
    let step_with = |w: &World| {
        let (mut a, ra) = fresh_leader(w, 4, moving);
        let (mut b, rb) = fresh_leader(w, 1, moving);
        let (old, new) = (command_of(w, &mut a, 4, &ra, 4.0), command_of(w, &mut b, 1, &rb, 4.0));
        (0..6).map(|i| (old.u[i] - new.u[i]).abs()).fold(0.0, f64::max)
    };
    let origin = step_with(&w);
    assert!(origin > 1e-4 && origin < 0.05, "origin model: a handover step of {origin}");
    let mut com = world();
    com.scenario.control.model = mrfa_shared::model::ModelKind::Com;
    approx::assert_abs_diff_eq!(step_with(&com), 0.0, epsilon = 1e-9);
}

#[test]
fn with_the_estimator_on_the_leader_reports_its_estimate_once_and_again_only_when_it_moves() {
    let mut w = world();
    let all = [1, 2, 3, 4, 5, 6];
    let (_, notes) = tick(&mut LeaderRole::default(), &w, &all, 1.0);
    assert!(!kinds(&notes).contains(&EventKind::Estimate), "estimator off: no estimate");
    w.scenario.control.estimator.enabled = true;
    let mut role = LeaderRole::default();
    let (_, notes) = tick(&mut role, &w, &all, 1.0);
    let estimates: Vec<&Note> = notes.iter().filter(|n| n.kind == EventKind::Estimate).collect();
    assert_eq!(estimates.len(), 1, "{notes:?}");
    approx::assert_abs_diff_eq!(estimates[0].value, 6.0 * 0.235, epsilon = 1e-9);
    assert!(estimates[0].text.starts_with("mass 1.410 kg (+0.000 kg vs model), CoM (+173, +0) mm"), "{}", estimates[0].text);
    // On the ground-effect side of the climb (below 0.3 m) nothing is learnt: unchanged,
    // not reported again.
    for k in 1..200 {
        let t = 1.0 + k as f64 * 1e-3;
        let (_, notes) = tick(&mut role, &w, &all, t);
        assert!(!kinds(&notes).contains(&EventKind::Estimate), "unchanged at {t} s: not reported again");
    }
}

#[test]
fn a_new_leader_starts_its_estimator_from_the_last_accepted_commands_payload() {
    let mut w = world();
    w.scenario.control.estimator.enabled = true;
    let inherited = [0.4, 0.4 * 0.5196, 0.4 * 0.3];
    let mut role = LeaderRole::default();
    role.inherit(&ArrayCommand { payload: inherited, ..Default::default() });
    let (cmd, notes) = tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0);
    let cmd = cmd.expect("a command");
    for (a, b) in cmd.payload.iter().zip(inherited) {
        approx::assert_abs_diff_eq!(*a, b, epsilon = 1e-12);
    }
    let estimate = notes.iter().find(|n| n.kind == EventKind::Estimate).expect("reported");
    approx::assert_abs_diff_eq!(estimate.value, 1.81, epsilon = 1e-9);
    // Without the estimator the command carries zeros.
    w.scenario.control.estimator.enabled = false;
    let mut role = LeaderRole::default();
    role.inherit(&ArrayCommand { payload: inherited, ..Default::default() });
    assert_eq!(tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0).0.unwrap().payload, [0.0; 3]);
}

/// Ticks `role` every millisecond after `from_s` up to `to_s`; the last command.
fn fly(role: &mut LeaderRole, w: &World, live_ids: &[ModuleId], from_s: f64, to_s: f64) -> ArrayCommand {
    let n = ((to_s - from_s) * 1000.0).round() as usize;
    (1..=n).map(|k| tick(role, w, live_ids, from_s + k as f64 * 0.001).0.expect("a command")).last().expect("a tick")
}

#[test]
fn a_new_leader_flies_on_down_the_landing_its_predecessor_began() {
    let w = world();
    let all = [1, 2, 3, 4, 5, 6];
    let mut old = LeaderRole::default();
    tick(&mut old, &w, &all, 4.0);
    old.built.as_mut().unwrap().coordinator.land();
    let last = fly(&mut old, &w, &all, 4.0, 4.5);
    assert_eq!(last.landing, 1, "the command says the array is landing");
    let hover_m = w.scenario.profile.at(4.001)[0].value;
    assert_eq!(last.landing_plan, [4.001, hover_m, 0.0], "begun at the tick after the request, from the height measured then");
    // Half a second down the descent (the readings stay at hover, so the old leader
    // commands less than the hover thrust), the old leader dies; the next one takes over.
    let t = 4.501;
    let from_old = tick(&mut old, &w, &all, t).0.unwrap();
    let mut new = LeaderRole::default();
    new.inherit(&last);
    let (from_new, notes) = tick(&mut new, &w, &all, t);
    let from_new = from_new.unwrap();
    let plan = new.built.as_ref().unwrap().coordinator.landing_plan();
    assert_eq!(plan, old.built.as_ref().unwrap().coordinator.landing_plan());
    assert_eq!(new.built.as_ref().unwrap().kind, ModelKind::Com, "it lands on the CoM-aware model from its first tick");
    assert!(!notes.iter().any(|n| n.text.contains("landing on the CoM-aware model")), "no switch: {notes:?}");
    for i in 0..6 {
        approx::assert_abs_diff_eq!(from_old.u[i], from_new.u[i], epsilon = 1e-9);
    }
    assert_eq!((from_new.landing, from_new.landing_plan), (1, last.landing_plan), "and it hands the same landing on");
    // Without the handover a new leader flies the mission profile (here: hover).
    let (from_cold, _) = tick(&mut LeaderRole::default(), &w, &all, t);
    let step = (0..6).map(|i| (from_cold.as_ref().unwrap().u[i] - from_old.u[i]).abs()).fold(0.0, f64::max);
    assert!(step > 0.01, "the test tells the two apart: {step}");
}

#[test]
fn a_new_leader_goes_on_with_the_ramps_its_predecessor_began() {
    let (mut w, mut old) = (world(), LeaderRole::default());
    let all = [1, 2, 3, 4, 5, 6];
    // #2 lost at 3.7 s, back at 3.8 s: ramping in; the leader dies at 3.9 s, mid-ramp.
    let share = tick(&mut old, &w, &all, 3.6).0.unwrap().u[1];
    w.last_u.insert(2, (3.6, share));
    tick(&mut old, &w, &[1, 3, 4, 5, 6], 3.7);
    tick(&mut old, &w, &all, 3.8);
    let last = fly(&mut old, &w, &all, 3.8, 3.9);
    assert_eq!((last.ramps[0].id, last.ramps[0].out, last.ramps[0].since_s), (2, 0, 3.8));
    assert_eq!(last.ramps[1].id, 0, "one ramp: {:?}", last.ramps);
    let mut new = LeaderRole::default();
    new.inherit(&last);
    for k in 1..=300 {
        let t = 3.9 + k as f64 * 0.001;
        let (a, b) = (tick(&mut old, &w, &all, t).0.unwrap(), tick(&mut new, &w, &all, t).0.unwrap());
        for i in 0..6 {
            approx::assert_abs_diff_eq!(a.u[i], b.u[i], epsilon = 1e-9);
        }
        if k == 1 {
            assert!(b.u[1] < 0.9 * share && b.u[1] > 0.1 * share, "mid-ramp at the takeover: {} of {share}", b.u[1]);
        }
    }
    assert!(new.ramps.is_empty(), "its ramp ended when the old one's would: {:?}", new.ramps);
    // A graceful leaver goes on ramping out to its own weight under the new leader.
    let (mut w, mut old) = (world(), LeaderRole::default());
    tick(&mut old, &w, &all, 1.2);
    w.leaving.insert(6);
    let last = fly(&mut old, &w, &all, 1.2, 1.3);
    assert_eq!((last.ramps[0].id, last.ramps[0].out), (6, 1));
    let mut new = LeaderRole::default();
    new.inherit(&last);
    let (a, b) = (tick(&mut old, &w, &all, 1.301).0.unwrap(), tick(&mut new, &w, &all, 1.301).0.unwrap());
    approx::assert_abs_diff_eq!(a.u[5], b.u[5], epsilon = 1e-9);
    assert!((b.u[5] - w.array.params.hover_u()).abs() > 0.005, "still ramping: {}", b.u[5]);
    // A ramp the old leader would have finished by now is not restarted.
    let (w, mut late) = (world(), LeaderRole::default());
    let mut ended = last;
    ended.ramps[0] = RampEntry { since_s: 0.5, id: 2, out: 0, _pad: [0; 5] };
    late.inherit(&ended);
    tick(&mut late, &w, &all, 1.301);
    assert!(late.ramps.is_empty(), "{:?}", late.ramps);
}

#[test]
fn a_new_term_starts_without_the_last_terms_members() {
    let (w, mut role) = (world(), LeaderRole::default());
    tick(&mut role, &w, &[1, 2, 3, 4, 5, 6], 1.0);
    role.reset(true);
    let (_, notes) = tick(&mut role, &w, &[1, 2, 4], 2.0);
    assert_eq!(kinds(&notes), [EventKind::Reallocated, EventKind::Control], "no member notes across terms: {notes:?}");
    // Standing down keeps them: the next claim's first tick reports who changed meanwhile.
    role.reset(false);
    let (_, notes) = tick(&mut role, &w, &[1, 2, 3, 4], 3.0);
    assert_eq!(kinds(&notes)[0], EventKind::MemberJoined);
    assert_eq!(notes[0].about, 3);
}

#[test]
fn no_reading_of_its_own_no_command() {
    let (w, mut role) = (world(), LeaderRole::default());
    let members = live(&w, &[1, 2, 3, 4, 5, 6]);
    let setup = RoleSetup { me: 4, params: &w.array.params, scenario: &w.scenario, gains: &w.gains };
    let roster = Roster { now_s: 1.0, docked: &w.docked, live: &members, leaving: &w.leaving, last_u: &w.last_u };
    let mut notes = Vec::new();
    assert!(role.tick(&setup, &roster, &w.dead, 7, (1000, 1.0, None), &mut notes).is_none());
    assert_eq!(role.membership_version(), 1, "the model is built all the same");
}
