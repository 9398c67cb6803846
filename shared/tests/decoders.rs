//! Property tests of the postcard decoders (issue 11 item 5): whatever bytes arrive, decoding
//! never panics; a frame that decodes re-encodes to bytes that decode to the same frame; every
//! valid frame survives a round trip; a truncated or padded encoding is an error naming the
//! frame type; a frame that passes the receiver's check never carries a protocol code out of
//! range, and one whose only fault is such a code is refused as `OutOfRange` (counted).

use mrfa_shared::{
    codec::{Codec, CodecError},
    wire::{
        Frame, Header, MAX_MODULES, Reject,
        agent_to_all::{Event, EventKind, Presence},
        agent_to_plant::MotorSetpoint,
        coordinator_to_agent::{ArrayCommand, MAX_RAMPS, RampEntry},
        plant_to_agent::{ModuleReading, SensorFrame},
        world::{WorldRequest, WorldResponse},
    },
};
use proptest::prelude::*;

fn header() -> impl Strategy<Value = Header> {
    (any::<u32>(), any::<u16>(), any::<u64>()).prop_map(|(hash, sender, seq)| Header::new(hash, sender, seq))
}

fn reading() -> impl Strategy<Value = ModuleReading> {
    (any::<u16>(), 0u8..2, any::<[f64; 4]>(), any::<[f64; 3]>(), any::<[f64; 3]>()).prop_map(|(id, fs, a, e, w)| ModuleReading {
        id,
        esc_failsafe: fs,
        z_m: a[0],
        vz_m_s: a[1],
        euler_rad: e,
        body_rate_rad_s: w,
        esc_output: a[2],
        esc_input: a[3],
        ..Default::default()
    })
}

fn sensors() -> impl Strategy<Value = SensorFrame> {
    (header(), any::<u64>(), any::<f64>(), any::<u32>(), prop::collection::vec(reading(), 0..=MAX_MODULES)).prop_map(
        |(h, tick, t_s, flags, rs)| {
            let mut f = SensorFrame { header: h, tick, t_s, flags, count: rs.len() as u32, ..Default::default() };
            f.modules[..rs.len()].copy_from_slice(&rs);
            f
        },
    )
}

fn command() -> impl Strategy<Value = ArrayCommand> {
    (
        header(),
        any::<[u64; 3]>(),
        any::<f64>(),
        any::<u16>(),
        prop::collection::vec((any::<u16>(), any::<f64>()), 0..=MAX_MODULES),
        any::<[f64; 3]>(),
        (0u16..=1, any::<[f64; 3]>(), prop::collection::vec((1u16..=64, 0u8..=1, any::<f64>()), 0..=MAX_RAMPS)),
    )
        .prop_map(|(h, n, t_s, leader, members, payload, (landing, landing_plan, ramps))| {
            let mut c = ArrayCommand {
                header: h,
                epoch: n[0],
                membership_version: n[1],
                tick: n[2],
                t_s,
                leader_id: leader,
                count: members.len() as u32,
                payload,
                landing,
                landing_plan,
                ..Default::default()
            };
            for (i, (id, u)) in members.into_iter().enumerate() {
                c.ids[i] = id;
                c.u[i] = u;
            }
            for (slot, (id, out, since_s)) in c.ramps.iter_mut().zip(ramps) {
                *slot = RampEntry { since_s, id, out, _pad: [0; 5] };
            }
            c
        })
}

fn setpoint() -> impl Strategy<Value = MotorSetpoint> {
    (header(), any::<[u64; 3]>(), any::<f64>(), any::<[u16; 2]>(), any::<u8>()).prop_map(|(h, n, u, ids, hold)| MotorSetpoint {
        header: h,
        epoch: n[0],
        tick: n[1],
        command_tick: n[2],
        u,
        id: ids[0],
        leader_id: ids[1],
        hold,
        ..Default::default()
    })
}

fn presence() -> impl Strategy<Value = Presence> {
    (header(), any::<[u16; 3]>(), any::<[u8; 2]>(), any::<[i32; 2]>(), any::<[f64; 3]>(), any::<u64>()).prop_map(|(h, s, b, c, f, e)| {
        Presence {
            header: h,
            id: s[0],
            kappa: b[0],
            motor_health: b[1],
            cell_q: c[0],
            cell_r: c[1],
            leader_seen: s[1],
            flags: s[2],
            health_value: f[0],
            mass_kg: f[1],
            epoch_seen: e,
            t_s: f[2],
        }
    })
}

fn event() -> impl Strategy<Value = Event> {
    (header(), any::<f64>(), any::<[u16; 3]>(), any::<u64>(), any::<f64>(), ".{0,120}").prop_map(|(h, t_s, s, epoch, value, text)| Event {
        kind: s[0],
        ..Event::new(h, t_s, EventKind::Ready, s[1], s[2], epoch, value, &text)
    })
}

fn request() -> impl Strategy<Value = WorldRequest> {
    (header(), any::<u64>(), any::<f64>(), any::<[u8; 3]>(), any::<u16>(), any::<[i32; 2]>(), any::<[f64; 2]>()).prop_map(
        |(h, rid, value, b, id, c, xy)| WorldRequest {
            header: h,
            request_id: rid,
            value,
            kind: b[0],
            kappa: b[1],
            id,
            cell_q: c[0],
            cell_r: c[1],
            fault: b[2],
            x_m: xy[0],
            y_m: xy[1],
            ..Default::default()
        },
    )
}

fn response() -> impl Strategy<Value = WorldResponse> {
    (header(), any::<u64>(), any::<bool>(), -1e9..1e9f64, ".{0,200}")
        .prop_map(|(h, rid, ok, t, m)| WorldResponse::new(h, rid, ok.into(), &m).at(t))
}

/// Bytes that decode give a frame whose encoding decodes to the same bytes again.
fn stable<T: Codec>(bytes: &[u8]) {
    if let Ok(f) = T::decode(bytes) {
        let again = f.encode();
        let g = T::decode(&again).unwrap_or_else(|e| panic!("{}: re-encoding does not decode: {e}", T::NAME));
        assert_eq!(g.encode(), again, "{}", T::NAME);
    }
}

/// A valid frame round-trips; every strict prefix and the frame with a byte appended are
/// errors that name the frame type.
fn exact<T: Codec>(f: &T) {
    let bytes = f.encode();
    let back = T::decode(&bytes).unwrap_or_else(|e| panic!("{}: {e}", T::NAME));
    assert_eq!(back.encode(), bytes, "{}", T::NAME);
    for cut in 0..bytes.len() {
        let e = T::decode(&bytes[..cut]).expect_err("a truncated frame decoded");
        assert!(matches!(&e, CodecError::Malformed { frame, .. } if *frame == T::NAME), "{e}");
    }
    let mut longer = bytes.clone();
    longer.push(0);
    let e = T::decode(&longer).expect_err("a frame with a trailing byte decoded");
    assert!(e.to_string().contains(T::NAME) && e.to_string().contains("after the frame"), "{e}");
}

proptest! {
    #![proptest_config(ProptestConfig { cases: 256, ..ProptestConfig::default() })]

    #[test]
    fn arbitrary_bytes_never_panic_and_what_decodes_is_stable(bytes in prop::collection::vec(any::<u8>(), 0..6000)) {
        stable::<SensorFrame>(&bytes);
        stable::<ArrayCommand>(&bytes);
        stable::<MotorSetpoint>(&bytes);
        stable::<Presence>(&bytes);
        stable::<Event>(&bytes);
        stable::<WorldRequest>(&bytes);
        stable::<WorldResponse>(&bytes);
    }

    #[test]
    fn valid_frames_round_trip_and_truncated_or_padded_ones_are_refused(
        s in sensors(), c in command(), m in setpoint(), p in presence(), e in event(), q in request(), r in response()
    ) {
        exact(&s);
        exact(&c);
        exact(&m);
        exact(&p);
        exact(&e);
        exact(&q);
        exact(&r);
    }

    #[test]
    fn a_checked_frame_never_carries_an_out_of_range_code(
        m in setpoint(), p in presence(), q in request(), r in response(), ok in any::<u8>(), c in command(), landing in 0u16..4,
        e in event(), kind in 0u16..20
    ) {
        // Decoded from the wire, then checked by a receiver of the sender's array.
        fn checked<T: Codec + Frame>(f: &T) -> Result<(), Reject> {
            let g = T::decode(&f.encode()).expect("a valid frame decodes");
            g.check(g.header().array_hash)
        }
        let r = WorldResponse { ok, ..r };
        let c = ArrayCommand { landing, ..c };
        let e = Event { kind, ..e };
        let cases: [(bool, bool, Result<(), Reject>); 6] = [
            (c.landing <= 1 && c.ramps.iter().all(|e| e.out <= 1), c.content_valid(), checked(&c)),
            (m.hold <= 3, m.content_valid(), checked(&m)),
            (matches!(p.kappa, 1 | 2) && p.motor_health <= 3, p.content_valid(), checked(&p)),
            ((1..=14).contains(&q.kind) && q.fault <= 3 && (q.kind != 5 || matches!(q.kappa, 1 | 2)), q.content_valid(), checked(&q)),
            (r.ok <= 2, r.content_valid(), checked(&r)),
            ((1..=14).contains(&e.kind), e.content_valid(), checked(&e)),
        ];
        for (i, (in_range, finite, got)) in cases.into_iter().enumerate() {
            if got.is_ok() {
                prop_assert!(in_range, "frame {} accepted with a code out of range", i);
            }
            if finite && !in_range {
                prop_assert_eq!(got, Err(Reject::OutOfRange), "frame {}", i);
            }
        }
    }
}
