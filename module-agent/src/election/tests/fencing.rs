//! Fencing: which commands a follower accepts (epochs never go back, ties to the lower id), and
//! when a new leader may command (its predecessor's lease, a gap, a known newer epoch).

use super::*;

#[test]
fn fencing_commands() {
    // (what arrives, from whom) → (stands down, admitted) for a leader of epoch (2, #4).
    let cases: [(&str, u64, u16, bool); 5] = [
        ("own command", epoch_of(2, 4), 4, false),
        ("newer epoch", epoch_of(3, 1), 1, true),
        ("same term, lower id", epoch_of(2, 1), 1, true),
        ("same term, higher id", epoch_of(2, 6), 6, false),
        ("older epoch", epoch_of(1, 1), 1, false),
    ];
    for (name, epoch, leader, stands_down) in cases {
        let mut e = leading(4, 2);
        e.accept(epoch_of(2, 4), 4);
        let v = e.on_command(1.0, 4, T, epoch, leader);
        assert_eq!(v.stood_down.is_some(), stands_down, "{name}");
        let expect_admitted = Fencing { epoch: epoch_of(2, 4), leader: 4 }.admits(epoch, leader);
        assert_eq!(v.admitted, expect_admitted, "{name}");
    }
    // A follower of (2, #4) never applies an older epoch, nor a same-epoch higher id.
    let mut f = Election::default();
    f.accept(epoch_of(2, 4), 4);
    assert!(!f.on_command(1.0, 5, T, epoch_of(1, 1), 1).admitted);
    assert!(f.on_command(1.0, 5, T, epoch_of(2, 4), 4).admitted);
    assert!(f.on_command(1.0, 5, T, epoch_of(3, 6), 6).admitted);
}

#[test]
fn fencing_never_goes_back_and_ties_go_to_the_lower_id() {
    let mut f = Fencing::default();
    assert!(f.admits(1, 4));
    f.accept(1, 4);
    assert!(!f.admits(0, 1), "older epoch");
    assert!(f.admits(1, 4) && f.admits(1, 2), "same epoch, same or lower leader");
    assert!(!f.admits(1, 5), "same epoch, higher leader");
    assert!(f.admits(2, 9));
}

#[test]
fn back_from_a_gap_it_listens_before_commanding_and_never_keeps_an_old_epoch() {
    // Nobody took over: it keeps its epoch but listens one timeout first.
    let mut e = leading(4, 1);
    assert_eq!(e.back_from_gap(5.0, T, "resumed"), None);
    assert!(!e.may_command(5.0, 6, 6, ElectionRule::Quorum) && e.may_command(5.0 + T, 6, 6, ElectionRule::Quorum));
    // A newer epoch was claimed meanwhile: it stands down at once.
    let mut e = leading(4, 1);
    e.observe_epoch(epoch_of(2, 1));
    assert!(matches!(e.back_from_gap(5.0, T, "resumed after 300 ms"), Some(Transition::StoodDown { .. })));
    assert_eq!(e.claimed(), None);
    // And it yields: even as the most central it does not claim within the timeout.
    let eligible: Vec<Member> = (1..=6).map(|id| member(id, 5.0)).collect();
    let v = view(&eligible, 5.0 + T / 2.0);
    assert_eq!(e.decide(&v), None);
    assert!(matches!(e.decide(&View { now_s: 5.0 + 2.0 * T, ..v }), Some(Transition::Claimed { term: 3, .. })));
}

#[test]
fn a_new_leader_commands_once_its_predecessors_lease_has_run_out() {
    let q = ElectionRule::Quorum;
    // #1 claims term 2 at t = 1 over a predecessor not reported dead.
    let mut e = leading(1, 2);
    let epoch = e.claimed().expect("claimed");
    assert!(!e.may_command(1.0 + 5.0 * T, 6, 6, q), "only itself has announced the epoch");
    e.note_presence(2, epoch, 1.002);
    e.note_presence(3, epoch - 1, 1.003); // still on the old epoch: does not count
    e.note_presence(5, epoch, 1.004);
    assert!(!e.may_command(1.0 + 5.0 * T, 6, 6, q), "3 of 6 is no quorum");
    e.note_presence(6, epoch, 1.006);
    e.note_presence(6, epoch, 1.008); // only the first announcement counts
    assert!(!e.may_command(1.006 + T, 6, 6, q), "the fourth announcement is not a lease old");
    assert!(e.may_command(1.006 + T + LEASE_MARGIN_S, 6, 6, q));
    // From then on it commands while a quorum supports it (exactly half with itself).
    assert!(e.may_command(1.1, 3, 6, q));
    assert!(!e.may_command(1.1, 2, 6, q), "a minority stops commanding at once");
    assert!(e.may_command(1.1, 2, 6, ElectionRule::Live4), "live4 keeps no lease");
}

#[test]
fn a_dead_predecessor_is_waited_out_briefly_none_or_shared_memory_not_at_all() {
    let all: Vec<Member> = (1..=6).map(|id| member(id, 1.0)).collect();
    let only_1: Vec<Member> = all.iter().filter(|m| m.spec.id == 1).copied().collect();
    // Following #4, which the transport reports dead.
    let mut e = Election::default();
    e.observe_epoch(epoch_of(1, 4));
    e.accept(epoch_of(1, 4), 4);
    // Over a network its last commands may be in flight: it waits out their age.
    let v = View { me: 1, eligible: &only_1, predecessor_dead: true, predecessor_last_s: 0.995, ..view(&all, 1.0) };
    assert!(matches!(e.decide(&v), Some(Transition::Claimed { term: 2, .. })));
    assert!(!e.may_command(0.995 + T, 5, 6, ElectionRule::Quorum));
    assert!(e.may_command(0.995 + T + LEASE_MARGIN_S, 5, 6, ElectionRule::Quorum), "no quorum of announcements needed");
    // The very first claim: nobody could be commanding.
    let mut e = Election::default();
    assert!(matches!(e.decide(&View { me: 1, eligible: &only_1, ..view(&all, 1.0) }), Some(Transition::Claimed { term: 1, .. })));
    assert!(e.may_command(1.0, 6, 6, ElectionRule::Quorum));
    // On shared memory: a hung predecessor reads the new epoch before it can command.
    let mut e = Election::default();
    e.observe_epoch(epoch_of(1, 4));
    e.accept(epoch_of(1, 4), 4);
    assert!(matches!(
        e.decide(&View { me: 1, eligible: &only_1, causal: true, ..view(&all, 1.0) }),
        Some(Transition::Claimed { term: 2, .. })
    ));
    assert!(e.may_command(1.0, 6, 6, ElectionRule::Quorum));
    // The predecessor is dead but a newer epoch than the one followed was claimed since:
    // that claimant may be commanding.
    let mut e = Election::default();
    e.accept(epoch_of(1, 4), 4);
    e.observe_epoch(epoch_of(2, 2));
    assert!(matches!(
        e.decide(&View { me: 1, eligible: &only_1, predecessor_dead: true, ..view(&all, 1.0) }),
        Some(Transition::Claimed { term: 3, .. })
    ));
    assert!(!e.may_command(1.0 + 5.0 * T, 6, 6, ElectionRule::Quorum));
}

#[test]
fn a_known_newer_epoch_fences_the_accepted_one() {
    let mut e = Election::default();
    e.accept(epoch_of(1, 4), 4);
    assert!(e.on_command(1.0, 6, T, epoch_of(1, 4), 4).admitted);
    e.observe_epoch(epoch_of(2, 1)); // a presence told of #1's claim
    assert!(!e.on_command(1.0, 6, T, epoch_of(1, 4), 4).admitted, "the old leader's commands are stale now");
    assert!(e.on_command(1.0, 6, T, epoch_of(2, 1), 1).admitted);
}
