use super::*;

#[test]
fn epochs_order_by_term_then_lower_leader_id() {
    assert!(epoch_of(2, 9) > epoch_of(1, 1));
    assert!(epoch_of(1, 2) > epoch_of(1, 4));
    assert_eq!((term_of(epoch_of(7, 4)), leader_of(epoch_of(7, 4))), (7, 4));
}

#[test]
fn iceoryx2_type_names_are_the_documented_stable_ones() {
    // docs/wire.md: a subscriber in another language opens each service with these.
    // SAFETY: type_name only returns the derive's string.
    let names = unsafe {
        [
            <plant_to_agent::SensorFrame as ZeroCopySend>::type_name(),
            <agent_to_all::Presence as ZeroCopySend>::type_name(),
            <agent_to_all::Event as ZeroCopySend>::type_name(),
            <coordinator_to_agent::ArrayCommand as ZeroCopySend>::type_name(),
            <agent_to_plant::MotorSetpoint as ZeroCopySend>::type_name(),
            <world::WorldRequest as ZeroCopySend>::type_name(),
            <world::WorldResponse as ZeroCopySend>::type_name(),
        ]
    };
    let expected = [
        "mrfa::SensorFrame",
        "mrfa::Presence",
        "mrfa::Event",
        "mrfa::ArrayCommand",
        "mrfa::MotorSetpoint",
        "mrfa::WorldRequest",
        "mrfa::WorldResponse",
    ];
    assert_eq!(names, expected);
    let doc = include_str!("../../../docs/wire.md");
    for n in expected {
        assert!(doc.contains(&format!("`{n}`")), "docs/wire.md does not name {n}");
    }
}

#[test]
fn payload_sizes_are_fixed() {
    assert_eq!(core::mem::size_of::<plant_to_agent::ModuleReading>(), 88);
    assert_eq!(core::mem::size_of::<plant_to_agent::SensorFrame>(), 16 + 24 + 64 * 88);
    assert_eq!(core::mem::size_of::<agent_to_plant::MotorSetpoint>(), 64);
    // docs/wire.md states these sizes and offsets.
    assert_eq!(core::mem::size_of::<Header>(), 16);
    assert_eq!(core::mem::size_of::<agent_to_all::Presence>(), 64);
    assert_eq!(core::mem::size_of::<agent_to_all::Event>(), 144);
    assert_eq!(core::mem::size_of::<coordinator_to_agent::ArrayCommand>(), 720 + 24 + 4 * 16);
    assert_eq!(core::mem::size_of::<world::WorldRequest>(), 64);
    assert_eq!(core::mem::size_of::<world::WorldResponse>(), 160);
}

#[test]
fn foreign_and_old_frames_are_rejected() {
    let h = name_hash("a");
    let mut sp = agent_to_plant::MotorSetpoint { header: Header::new(h, 1, 0), id: 1, u: 0.3, ..Default::default() };
    assert_eq!(sp.check(h), Ok(()));
    assert_eq!(sp.check(name_hash("b")), Err(Reject::ForeignArray));
    sp.u = f64::NAN;
    assert_eq!(sp.check(h), Err(Reject::NonFinite));
    sp.header.wire_version = 0;
    assert_eq!(sp.check(h), Err(Reject::WireVersion));
}

#[test]
fn a_request_of_no_kind_and_an_answer_of_no_meaning_are_out_of_range() {
    use codes::{AdminKind, Answer, RequestKind};
    let h = name_hash("a");
    let mut q = world::WorldRequest { header: Header::new(h, 0, 1), kind: RequestKind::Gust.into(), ..Default::default() };
    assert_eq!(q.check(h), Ok(()));
    q.kind = AdminKind::CommitDetach.into();
    assert_eq!(q.check(h), Ok(()));
    for bad in [0, 16, 255] {
        q.kind = bad;
        assert_eq!(q.check(h), Err(Reject::OutOfRange), "kind {bad}");
    }
    let mut r = world::WorldResponse::new(Header::new(h, 0, 1), 1, Answer::HandedOver, "ask again");
    assert_eq!((r.check(h), r.answer()), (Ok(()), Ok(Answer::HandedOver)));
    r.ok = 3;
    assert_eq!(r.check(h), Err(Reject::OutOfRange));
    assert!(!r.done());
}
