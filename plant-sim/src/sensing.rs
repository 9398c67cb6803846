//! What the plant hands the modules and what it refuses from them: the sensor frame of a tick
//! and the ESC's staleness rule. The plant-sim process and the in-process swarm harness
//! (`mrfa sim --swarm`) share both, so that they judge the same frames the same way.

use crate::World;
use mrfa_shared::wire::{
    Header, MAX_MODULES,
    plant_to_agent::{ModuleReading, SensorFrame, frame_flags},
};

/// Fills `frame` with every docked module's readings (this draws the sensor noise) and the
/// tick's header, clock and flags.
pub fn fill_frame(plant: &mut dyn World, frame: &mut SensorFrame, header: Header, tick: u64, t_s: f64, lockstep: bool) {
    let count = plant.module_count().min(MAX_MODULES);
    for i in 0..count {
        let s = plant.sense_module(i);
        frame.modules[i] = ModuleReading {
            id: s.id,
            esc_failsafe: s.esc_failsafe as u8,
            _pad: [0; 5],
            z_m: s.z_m,
            vz_m_s: s.vz_m_s,
            euler_rad: s.euler_rad,
            body_rate_rad_s: s.body_rate_rad_s,
            esc_output: s.esc_output,
            esc_input: s.esc_input,
        };
    }
    frame.header = header;
    frame.tick = tick;
    frame.t_s = t_s;
    frame.count = count as u32;
    frame.flags = if lockstep { frame_flags::LOCKSTEP } else { 0 };
}

/// A setpoint computed from the frame of `setpoint_tick`, arriving in tick `now_tick`, is older
/// than the ESC watchdog allows: an agent stopped between computing and sending it (SIGSTOP, a
/// 300 ms hang) delivers it on resume. It must not drive the motor nor feed the watchdog: the
/// leader that took over meanwhile commands the others (S4 broke 3 times in 20 STOPs of
/// `mrfa bench failover --transport zenoh`, ages of 298-314 ticks).
pub fn too_old(now_tick: u64, setpoint_tick: u64, esc_timeout_ticks: u64) -> bool {
    now_tick.saturating_sub(setpoint_tick) > esc_timeout_ticks
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_setpoint_is_stale_only_past_the_esc_timeout() {
        assert!(!too_old(150, 100, 50));
        assert!(too_old(151, 100, 50));
        assert!(!too_old(100, 120, 50), "a setpoint for a later tick is not old");
    }
}
