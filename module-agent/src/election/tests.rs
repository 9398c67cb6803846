//! Table-driven tests of the election state machine: claim, stand down, sticky leadership,
//! the merely-late candidate, back from a gap; fencing and leases in `tests/fencing.rs`.

use super::*;
use array_coordinator::alloc::MotorHealth;
use mrfa_shared::{Cell, Hand, ModuleSpec};

mod fencing;

/// MRFA-1: #4 is the most central, then #1.
const CELLS: [(u16, i32, i32); 6] = [(1, 0, 1), (2, 1, 1), (3, -1, 0), (4, 0, 0), (5, 1, -1), (6, 2, -1)];

fn member(id: u16, last_seen_s: f64) -> Member {
    let (_, q, r) = CELLS[id as usize - 1];
    Member {
        spec: ModuleSpec { id, cell: Cell::new(q, r), hand: Hand::Cw },
        health: MotorHealth::Healthy,
        last_seen_s,
        epoch_seen: 0,
        leader_seen: 0,
        leaving: false,
    }
}

const T: f64 = 0.012;

/// A view at `now_s` of six live members, `eligible` of them candidates, no leader followed.
fn view(eligible: &[Member], now_s: f64) -> View<'_> {
    View {
        now_s,
        me: 4,
        timeout_s: T,
        suspect_s: T,
        live_count: 6,
        docked_count: 6,
        rule: ElectionRule::Quorum,
        predecessor_dead: false,
        predecessor_last_s: 0.0,
        causal: false,
        eligible,
        followed_is_live: false,
        last_command_s: 0.0,
        reported_leader: 0,
    }
}

struct Round {
    name: &'static str,
    me: u16,
    /// (id, seconds since its last presence)
    seen: &'static [(u16, f64)],
    /// Who it follows (accepted epoch 1 from that leader), 0 for nobody.
    following: u16,
    /// Mission time since that leader's last command.
    since_command_s: f64,
    /// The suspicion timeout (T on a quiet machine).
    suspect_s: f64,
    /// Whether the followed leader counts as live.
    followed_is_live: bool,
    /// The leader the others' presences name (0: none).
    reported: u16,
    /// Expected: claims, and whom the view elects.
    claims: bool,
    candidate: u16,
}

/// One table (~180 lines, one row per round) read top to bottom.
#[test]
fn election_rounds() {
    let all: &[(u16, f64)] = &[(1, 0.0), (2, 0.0), (3, 0.0), (4, 0.0), (5, 0.0), (6, 0.0)];
    let rounds = [
        Round {
            name: "the most central claims",
            me: 4,
            seen: all,
            following: 0,
            since_command_s: 0.0,
            suspect_s: T,
            followed_is_live: false,
            reported: 0,
            claims: true,
            candidate: 4,
        },
        Round {
            name: "others follow it",
            me: 1,
            seen: all,
            following: 0,
            since_command_s: 0.0,
            suspect_s: T,
            followed_is_live: false,
            reported: 0,
            claims: false,
            candidate: 4,
        },
        Round {
            name: "fewer than four live: nobody claims",
            me: 4,
            seen: &[(1, 0.0), (3, 0.0), (4, 0.0)],
            following: 0,
            since_command_s: 0.0,
            suspect_s: T,
            followed_is_live: false,
            reported: 0,
            claims: false,
            candidate: 0,
        },
        Round {
            name: "sticky: the more central #4 comes back while #1 leads and commands",
            me: 4,
            seen: all,
            following: 1,
            since_command_s: 0.001,
            suspect_s: T,
            followed_is_live: true,
            reported: 0,
            claims: false,
            candidate: 4,
        },
        Round {
            name: "the incumbent stopped commanding a timeout ago: #4 claims back",
            me: 4,
            seen: all,
            following: 1,
            since_command_s: 2.0 * T,
            suspect_s: T,
            followed_is_live: true,
            reported: 0,
            claims: true,
            candidate: 4,
        },
        Round {
            name: "late candidate: #4 merely late (1.5 timeouts) still blocks #1",
            me: 1,
            seen: &[(1, 0.0), (2, 0.0), (3, 0.0), (4, 1.5 * T), (5, 0.0), (6, 0.0)],
            following: 0,
            since_command_s: 0.0,
            suspect_s: T,
            followed_is_live: false,
            reported: 0,
            claims: false,
            candidate: 4,
        },
        Round {
            name: "a newcomer defers to the live leader the others follow",
            me: 4,
            seen: all,
            following: 0,
            since_command_s: 0.0,
            suspect_s: T,
            followed_is_live: false,
            reported: 1,
            claims: false,
            candidate: 4,
        },
        Round {
            name: "…but not to one that is not live",
            me: 4,
            seen: &[(2, 0.0), (3, 0.0), (4, 0.0), (5, 0.0), (6, 0.0)],
            following: 0,
            since_command_s: 0.0,
            suspect_s: T,
            followed_is_live: false,
            reported: 1,
            claims: true,
            candidate: 4,
        },
        Round {
            name: "the leader being replaced is judged by the plain timeout",
            me: 1,
            seen: &[(1, 0.0), (2, 0.0), (3, 0.0), (4, 1.5 * T), (5, 0.0), (6, 0.0)],
            following: 4,
            since_command_s: 1.5 * T,
            suspect_s: T,
            followed_is_live: false,
            reported: 0,
            claims: true,
            candidate: 1,
        },
        Round {
            name: "a loaded machine: the leader, silent 1.5 timeouts, is still believed",
            me: 1,
            seen: &[(1, 0.0), (2, 0.0), (3, 0.0), (4, 1.5 * T), (5, 0.0), (6, 0.0)],
            following: 4,
            since_command_s: 1.5 * T,
            suspect_s: 2.5 * T,
            followed_is_live: true,
            reported: 0,
            claims: false,
            candidate: 4,
        },
        Round {
            name: "…and replaced once silent past the suspicion timeout",
            me: 1,
            seen: &[(1, 0.0), (2, 0.0), (3, 0.0), (4, 2.6 * T), (5, 0.0), (6, 0.0)],
            following: 4,
            since_command_s: 2.6 * T,
            suspect_s: 2.5 * T,
            followed_is_live: false,
            reported: 0,
            claims: true,
            candidate: 1,
        },
        Round {
            name: "sticky under load: #4 back while #1, silent 2 timeouts, is believed",
            me: 4,
            seen: &[(1, 2.0 * T), (2, 0.0), (3, 0.0), (4, 0.0), (5, 0.0), (6, 0.0)],
            following: 1,
            since_command_s: 2.0 * T,
            suspect_s: 2.5 * T,
            followed_is_live: true,
            reported: 0,
            claims: false,
            candidate: 4,
        },
    ];
    for r in rounds {
        let now = 1.0;
        let mut e = Election::default();
        if r.following != 0 {
            e.observe_epoch(epoch_of(1, r.following));
            e.accept(epoch_of(1, r.following), r.following);
        }
        let window = (2.0 * T).max(r.suspect_s);
        let eligible: Vec<Member> = r.seen.iter().filter(|(_, ago)| *ago <= window).map(|&(id, ago)| member(id, now - ago)).collect();
        let live_count = r.seen.iter().filter(|(_, ago)| *ago <= T).count();
        let v = View {
            now_s: now,
            me: r.me,
            timeout_s: T,
            suspect_s: r.suspect_s,
            live_count,
            docked_count: 6,
            rule: ElectionRule::Quorum,
            predecessor_dead: false,
            predecessor_last_s: 0.0,
            causal: false,
            eligible: &eligible,
            followed_is_live: r.followed_is_live,
            last_command_s: now - r.since_command_s,
            reported_leader: r.reported,
        };
        let t = e.decide(&v);
        assert_eq!(matches!(t, Some(Transition::Claimed { .. })), r.claims, "{}: {t:?}", r.name);
        assert_eq!(e.candidate, r.candidate, "{}: candidate", r.name);
        if r.claims {
            let term = if r.following != 0 { 2 } else { 1 };
            assert_eq!(t, Some(Transition::Claimed { term, epoch: epoch_of(term, r.me) }), "{}", r.name);
            assert_eq!(e.leader(r.me), r.me);
        }
    }
}

fn leading(me: u16, term: u64) -> Election {
    let mut e = Election::default();
    if term > 1 {
        e.observe_epoch(epoch_of(term - 1, 9));
    }
    let eligible: Vec<Member> = (1..=6).map(|id| member(id, 1.0)).collect();
    let v = View { me, ..view(&eligible, 1.0) };
    // Make `me` the only eligible one so it claims whatever its cell.
    let only: Vec<Member> = eligible.iter().filter(|m| m.spec.id == me).copied().collect();
    let t = e.decide(&View { eligible: &only, ..v });
    assert!(matches!(t, Some(Transition::Claimed { .. })), "{t:?}");
    assert_eq!(e.claimed(), Some(epoch_of(term, me)));
    e
}

/// A view of `eligible` fresh members out of `docked`, under `rule`.
fn counted<'a>(eligible: &'a [Member], docked: usize, rule: ElectionRule, now_s: f64) -> View<'a> {
    View { live_count: eligible.len(), docked_count: docked, rule, ..view(eligible, now_s) }
}

#[test]
fn quorum_rounds() {
    // (name, rule, live of docked, the leader in office among them, may lead)
    let cases = [
        ("strict majority", ElectionRule::Quorum, 4, 6, false, true),
        ("exactly half, no leader in office", ElectionRule::Quorum, 4, 8, false, false),
        ("exactly half with the leader in office", ElectionRule::Quorum, 3, 6, true, true),
        ("a minority of ≥ 4 (hex-19 cut 13 | 6)", ElectionRule::Quorum, 6, 19, false, false),
        ("today's rule lets that minority lead", ElectionRule::Live4, 6, 19, false, true),
    ];
    for (name, rule, live, docked, with_leader, ok) in cases {
        assert_eq!(has_quorum(rule, live, docked, with_leader), ok, "{name}");
    }
    // The most central of a side of six out of nineteen claims only under today's rule.
    let six: Vec<Member> = (1..=6).map(|id| member(id, 1.0)).collect();
    for (rule, claims) in [(ElectionRule::Quorum, false), (ElectionRule::Live4, true)] {
        let mut e = Election::default();
        let t = e.decide(&counted(&six, 19, rule, 1.0));
        assert_eq!(matches!(t, Some(Transition::Claimed { .. })), claims, "{rule:?}: {t:?}");
    }
}

#[test]
fn a_leader_cut_off_with_a_minority_stands_down_and_does_not_claim_back() {
    let two: Vec<Member> = [1, 4].iter().map(|&id| member(id, 5.0)).collect();
    let all: Vec<Member> = (1..=6).map(|id| member(id, 5.0)).collect();
    // Today's rule: it leads on whatever it sees.
    let mut e = leading(4, 1);
    for k in 0..10 {
        assert_eq!(e.decide(&counted(&two, 6, ElectionRule::Live4, 5.0 + T * k as f64)), None);
    }
    // Quorum: it keeps leading for QUORUM_LOSS_TIMEOUTS member timeouts, then stands down…
    let mut e = leading(4, 1);
    assert_eq!(e.decide(&counted(&two, 6, ElectionRule::Quorum, 5.0)), None);
    assert_eq!(e.decide(&counted(&two, 6, ElectionRule::Quorum, 5.0 + (QUORUM_LOSS_TIMEOUTS - 0.5) * T)), None);
    let t = e.decide(&counted(&two, 6, ElectionRule::Quorum, 5.0 + QUORUM_LOSS_TIMEOUTS * T));
    assert!(matches!(&t, Some(Transition::StoodDown { why, .. }) if why.contains("2 of 6")), "{t:?}");
    // …and does not claim again while its side is a minority.
    for k in 1..10 {
        assert_eq!(e.decide(&counted(&two, 6, ElectionRule::Quorum, 5.1 + T * k as f64)), None);
    }
    // A blip shorter than that (the others late for one timeout) changes nothing.
    let mut e = leading(4, 1);
    assert_eq!(e.decide(&counted(&two, 6, ElectionRule::Quorum, 5.0)), None);
    assert_eq!(e.decide(&counted(&all, 6, ElectionRule::Quorum, 5.0 + T)), None);
    assert_eq!(e.decide(&counted(&two, 6, ElectionRule::Quorum, 5.0 + 1.5 * T)), None);
    assert_eq!(e.claimed(), Some(epoch_of(1, 4)));
}

#[test]
fn a_leader_stands_down_on_a_higher_epoch_seen_in_a_presence() {
    let mut e = leading(4, 1);
    e.observe_epoch(epoch_of(2, 1));
    let eligible: Vec<Member> = (1..=6).map(|id| member(id, 1.0)).collect();
    let v = view(&eligible, 1.0);
    assert!(matches!(e.decide(&v), Some(Transition::StoodDown { epoch, .. }) if epoch == epoch_of(1, 4)));
    assert_eq!(e.claimed(), None);
}

/// Whether `e` (module 4, the most central) claims at `now_s` over six fresh members, with
/// `reported` named by the others' presences and `heard` the modules it hears itself.
fn claims_at(e: &mut Election, now_s: f64, heard: &[u16], reported: u16) -> bool {
    let eligible: Vec<Member> = heard.iter().map(|&id| member(id, now_s)).collect();
    let v = View { live_count: 6, reported_leader: reported, ..view(&eligible, now_s) };
    matches!(e.decide(&v), Some(Transition::Claimed { .. }))
}

#[test]
fn a_resumed_ex_leader_defers_to_the_leader_whose_commands_leave_it_out() {
    // #4 led epoch (1, #4), was stopped; #1 took over with (2, #1) and commands without #4.
    let mut e = leading(4, 1);
    e.accept(epoch_of(1, 4), 4);
    let _ = e.back_from_gap(5.0, T, "resumed");
    e.observe_epoch(epoch_of(2, 1));
    let verdict = e.on_command(5.0, 4, T, epoch_of(2, 1), 1);
    assert!(verdict.stood_down.is_some() && verdict.admitted);
    // Past its yield it still defers: it hears #1 and #1 is commanding (not #4).
    for k in 1..=10 {
        let t = 5.0 + 2.0 * T * k as f64;
        let _ = e.on_command(t, 4, T, epoch_of(2, 1), 1);
        assert!(!claims_at(&mut e, t, &[1, 2, 3, 4, 5, 6], 1), "round {k}");
    }
    // #1's commands stop and its presence goes stale: #4 claims (after the trust window).
    let t = 5.0 + 2.0 * T * 10.0 + TRUST_REPORTS_TIMEOUTS * T;
    assert!(claims_at(&mut e, t, &[2, 3, 4, 5, 6], 1));
}

#[test]
fn a_newcomer_trusts_the_reported_leader_before_it_hears_it_for_a_bounded_time() {
    // Restarted #4 mid-flight; its link to leader #1 is not up: it hears 2, 3, 5, 6 only.
    let mut e = Election::default();
    e.joined_mid_flight(10.0, T);
    assert!(!claims_at(&mut e, 10.0 + 2.0 * T, &[2, 3, 4, 5, 6], 1), "trusts the others' report");
    assert!(!claims_at(&mut e, 10.0 + (TRUST_REPORTS_TIMEOUTS - 0.5) * T, &[2, 3, 4, 5, 6], 1));
    // Never heard in the window: the report is not enough any more.
    assert!(claims_at(&mut e, 10.0 + (TRUST_REPORTS_TIMEOUTS + 0.5) * T, &[2, 3, 4, 5, 6], 1));
    // Nobody reports a leader: it claims after its one-timeout yield.
    let mut e = Election::default();
    e.joined_mid_flight(10.0, T);
    assert!(!claims_at(&mut e, 10.0 + 0.5 * T, &[2, 3, 4, 5, 6], 0), "yields first");
    assert!(claims_at(&mut e, 10.0 + 1.5 * T, &[2, 3, 4, 5, 6], 0));
}

#[test]
fn a_leader_that_stands_down_for_an_epoch_heard_of_does_not_claim_straight_back() {
    // #4 leads; the presences say #1 claimed a newer epoch; #4 cannot hear #1 (link down).
    let mut e = leading(4, 1);
    e.observe_epoch(epoch_of(2, 1));
    let eligible: Vec<Member> = [2, 3, 4, 5, 6].iter().map(|&id| member(id, 5.0)).collect();
    let v = View { reported_leader: 1, ..view(&eligible, 5.0) };
    assert!(matches!(e.decide(&v), Some(Transition::StoodDown { .. })));
    for t in [5.0 + 0.5 * T, 5.0 + 2.0 * T, 5.0 + (TRUST_REPORTS_TIMEOUTS - 0.5) * T] {
        assert!(!claims_at(&mut e, t, &[2, 3, 4, 5, 6], 1), "t = {t}");
    }
    assert!(claims_at(&mut e, 5.0 + (TRUST_REPORTS_TIMEOUTS + 0.5) * T, &[2, 3, 4, 5, 6], 1));
}

#[test]
fn back_from_a_gap_it_trusts_the_reported_leader_it_does_not_hear_yet() {
    // #4 (a follower of #1) resumes after a stop; its view of #1 is stale.
    let mut e = Election::default();
    e.accept(epoch_of(2, 1), 1);
    let _ = e.back_from_gap(20.0, T, "resumed after 300 ms without frames");
    assert!(!claims_at(&mut e, 20.0 + 2.0 * T, &[2, 3, 4, 5, 6], 1));
    assert!(claims_at(&mut e, 20.0 + (TRUST_REPORTS_TIMEOUTS + 0.5) * T, &[2, 3, 4, 5, 6], 1));
}
