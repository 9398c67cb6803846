//! Protocol codes: the one-byte values frames carry (what a setpoint is, motor health, world
//! and admin request kinds, faults, answers), each a `#[repr(u8)]` enum with `TryFrom<u8>`.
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
    /// The byte.
    pub value: u8,
}

impl core::fmt::Display for UnknownCode {
    fn fmt(&self, f: &mut core::fmt::Formatter<'_>) -> core::fmt::Result {
        write!(f, "{} {} is not defined", self.code, self.value)
    }
}

impl std::error::Error for UnknownCode {}

/// One protocol code: the enum, its `TryFrom<u8>` and `From<_> for u8`, and `ALL`.
macro_rules! wire_code {
    ($(#[$meta:meta])* $name:ident { $($(#[$vmeta:meta])* $variant:ident = $value:literal,)+ }) => {
        $(#[$meta])*
        #[repr(u8)]
        #[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
        pub enum $name {
            $($(#[$vmeta])* $variant = $value,)+
        }

        impl $name {
            /// Every value, in code order.
            pub const ALL: &'static [$name] = &[$($name::$variant,)+];
        }

        impl TryFrom<u8> for $name {
            type Error = UnknownCode;
            fn try_from(value: u8) -> Result<Self, UnknownCode> {
                match value {
                    $($value => Ok($name::$variant),)+
                    _ => Err(UnknownCode { code: stringify!($name), value }),
                }
            }
        }

        impl From<$name> for u8 {
            fn from(code: $name) -> u8 {
                code as u8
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
    }
}
