//! Protocol codes: the values frames carry (what a setpoint is, motor health, world and admin
//! request kinds, faults, answers: one byte each; event kinds: two), each a `#[repr(u8)]` (or
//! `#[repr(u16)]`) enum with `TryFrom`.
//!
//! The frames keep these fields as plain `u8`: a zero-copy payload is read from memory another
//! process wrote, and a byte outside an enum's range would be undefined behaviour if the field
//! were the enum itself. [`Frame::check`](super::Frame::check) converts every code a frame
//! carries and drops (and counts, `Reject::OutOfRange`) a frame whose code is none of these, so a
//! receiver's `try_from` after the check cannot fail.

/// A byte that is none of a code's values.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct UnknownCode {
    /// The code's name (`Hold`, `RequestKind`, …).
    pub code: &'static str,
    /// The value.
    pub value: u16,
}

impl core::fmt::Display for UnknownCode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} {} is not defined", self.code, self.value)
    }
}

impl std::error::Error for UnknownCode {}

/// One protocol code: the enum, its `TryFrom<repr>` and `From<_> for repr`, and `ALL`
/// (`repr` is `u8` unless named: `wire_code! { u16: Name { … } }`).
macro_rules! wire_code {
    ($(#[$meta:meta])* $name:ident { $($body:tt)+ }) => {
        wire_code! { u8: $(#[$meta])* $name { $($body)+ } }
    };
    ($repr:ident: $(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $value:literal,)+ }) => {
        $(#[$meta])*
        #[repr($repr)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $value,)+
        }

        impl $name {
            /// Every value, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];
        }

        impl TryFrom<$repr> for $name {
            type Error = UnknownCode;
            fn try_from(value: $repr) -> Result<Self, UnknownCode> {
                match value {
                    $($value => Ok($name::$variant),)+
                    _ => Err(UnknownCode { code: stringify!($name), value: value.into() }),
                }
            }
        }

        impl From<$name> for $repr {
            fn from(code: $name) -> $repr {
                code as $repr
            }
        }
    };
}

wire_code! {
    /// What a `MotorSetpoint` is (its `hold` field).
    Hold {
        /// From a command of the leader.
        Command = 0,
        /// No valid command: the agent holds the average of its recent setpoints.
        Hold = 1,
        /// Hold timed out: failing safe (ramp down).
        Failsafe = 2,
        /// Lockstep acknowledgement of a sensor frame; not a setpoint (the ESC ignores it).
        Ack = 3,
    }
}

wire_code! {
    /// Motor health as a module's own agent reports it (`Presence::motor_health`, with
    /// `health_value`).
    HealthCode {
        /// Works.
        Healthy = 0,
        /// No output.
        Dead = 1,
        /// Frozen at `health_value`.
        Stuck = 2,
        /// Thrust scaled by `health_value`.
        Degraded = 3,
    }
}

wire_code! {
    /// Request kinds on the world channel (`WorldRequest::kind`: CLI and launcher → plant and
    /// supervisor).
    RequestKind {
        /// Start the mission clock.
        Start = 1,
        /// Pause the mission clock.
        Pause = 2,
        /// Resume it.
        Resume = 3,
        /// Stop the plant (it writes its logs and exits).
        Stop = 4,
        /// Dock a module.
        Attach = 5,
        /// Release a module.
        Detach = 6,
        /// Inject a motor fault (`fault` a [`FaultCode`], `value`).
        Fault = 7,
        /// Apply a gust (`value` = force N along x for 0.1 s).
        Gust = 8,
        /// Supervisor only: signal an agent (`fault` = signal code of `events::Signal`).
        Kill = 9,
        /// Supervisor only: start a killed agent again.
        Restart = 10,
        /// Supervisor only: cut a computer off the network (`id` = n for host hn, 0 for the
        /// leader's host).
        Cut = 11,
        /// Supervisor only: bring a cut computer back (`id` as for `Cut`).
        Heal = 12,
        /// The array picks up a payload: `value` = mass [kg] at (`x_m`, `y_m`), lattice frame.
        Payload = 13,
        /// The array drops its payload.
        PayloadDrop = 14,
        /// Plant only: answer with the mission time now (`WorldResponse::t_s`). The launcher
        /// reads the clock this way rather than taking every sensor frame.
        Clock = 15,
    }
}

wire_code! {
    /// Request kinds on the admin channel (`WorldRequest::kind`: launcher → agents; the leader
    /// answers).
    AdminKind {
        /// May module `id` dock at (`cell_q`, `cell_r`) with `kappa`? (The leader validates.)
        CheckAttach = 1,
        /// Graceful detach of `id`, phase 1: check ACAI without it, drop its column.
        PrepareDetach = 2,
        /// Phase 2: the plant released the body; everyone forgets the module.
        CommitDetach = 3,
    }
}

wire_code! {
    /// A motor fault to inject (`WorldRequest::fault` of a `RequestKind::Fault`).
    FaultCode {
        /// Clear the fault.
        Clear = 0,
        /// Motor off.
        Off = 1,
        /// Frozen at `value` ∈ [0, 1].
        Stuck = 2,
        /// Thrust scaled by `value` ∈ (0, 1].
        Degraded = 3,
    }
}

wire_code! {
    /// How a request was answered (`WorldResponse::ok`).
    Answer {
        /// Refused (the message says why).
        Refused = 0,
        /// Done.
        Done = 1,
        /// Handed over: leadership moved, ask the new leader.
        HandedOver = 2,
    }
}

wire_code! {
    u16:
    /// What an `Event` reports (its `kind` field).
    EventKind {
        /// A module claimed leadership (value = term; epoch in the frame).
        Elected = 1,
        /// A leader stood down.
        StoodDown = 2,
        /// The coordinator rebuilt its model and allocation.
        Reallocated = 3,
        /// Frames were dropped (value = count so far).
        Rejected = 4,
        /// A module became ready.
        Ready = 5,
        /// An agent held its setpoint (no valid command): an episode's end with the ticks it
        /// held (value; rate-limited, later short holds folded in) or the start of a fail-safe.
        Holding = 6,
        /// The leader's membership lost module `id` (value: 1 = transport says dead, 0 = stale).
        MemberLost = 7,
        /// The leader's membership (re)gained module `id`.
        MemberJoined = 8,
        /// A module's own agent changed its motor health (value: health code).
        Health = 9,
        /// What the live motors can still do after a reallocation (value: ACAI; text says
        /// "full control", "yaw lost, landing" or "uncontrollable …").
        Control = 10,
        /// Plant: a scheduled scenario event is due; the mission clock is paused (value: index).
        EventDue = 11,
        /// Launcher: an action was executed (value: 1 done, 0 refused; text: what).
        Action = 12,
        /// A request was refused by the leader (value: request id; text: why).
        Refused = 13,
        /// The leader's online estimate of the array's mass and centre of mass moved (value:
        /// mass [kg]; text: mass, payload and CoM about the reference point).
        Estimate = 14,
    }
}

impl EventKind {
    /// The name events.jsonl and recordings give this kind.
    pub fn name(self) -> &'static str {
        match self {
            EventKind::Elected => "elected",
            EventKind::StoodDown => "stood_down",
            EventKind::Reallocated => "reallocated",
            EventKind::Rejected => "rejected",
            EventKind::Ready => "ready",
            EventKind::Holding => "holding",
            EventKind::MemberLost => "member_lost",
            EventKind::MemberJoined => "member_joined",
            EventKind::Health => "motor_health",
            EventKind::Control => "control",
            EventKind::EventDue => "event_due",
            EventKind::Action => "action",
            EventKind::Refused => "refused",
            EventKind::Estimate => "estimate",
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_code_round_trips_and_the_next_byte_is_refused() {
        fn check<C: Copy + PartialEq + core::fmt::Debug + TryFrom<u8, Error = UnknownCode> + Into<u8>>(all: &[C], name: &str) {
            for &c in all {
                assert_eq!(C::try_from(c.into()), Ok(c));
            }
            let past = all.iter().map(|&c| c.into()).max().unwrap() + 1;
            let e = C::try_from(past).unwrap_err();
            assert_eq!(e.to_string(), format!("{name} {past} is not defined"));
        }
        check(Hold::ALL, "Hold");
        check(HealthCode::ALL, "HealthCode");
        check(RequestKind::ALL, "RequestKind");
        check(AdminKind::ALL, "AdminKind");
        check(FaultCode::ALL, "FaultCode");
        check(Answer::ALL, "Answer");
        assert!(RequestKind::try_from(0).is_err() && AdminKind::try_from(0).is_err());
        for &k in EventKind::ALL {
            assert_eq!(EventKind::try_from(u16::from(k)), Ok(k));
        }
        assert_eq!(EventKind::try_from(15).unwrap_err().to_string(), "EventKind 15 is not defined");
        assert!(EventKind::try_from(0).is_err() && EventKind::try_from(u16::MAX).is_err());
        let names: std::collections::BTreeSet<&str> = EventKind::ALL.iter().map(|k| k.name()).collect();
        assert_eq!(names.len(), EventKind::ALL.len(), "one name per kind");
    }
}
