//! Motor fault detection by the module's own agent, from ESC telemetry (ARCHITECTURE.md §4).
//!
//! The agent knows what it commanded; a healthy motor's output follows that through the
//! first-order lag ẇ = (u − w)/τ_m (MATH.md §14), so the agent predicts ŵ and compares it with
//! the telemetry w over a short window:
//!
//! * **off**: ŵ is clearly non-zero, w stays at 0;
//! * **stuck**: ŵ moves, w does not move at all;
//! * **degraded by η**: w = η ŵ — moves with ŵ, scaled;
//! * **healthy**: w follows ŵ.
//!
//! No decision is taken while ŵ is near 0 (disarmed): there is no evidence either way. So that
//! a cleared fault is noticed, the agent keeps a little evidence flowing while its motor is
//! reported off or stuck ([`probe`]): a dead motor is commanded at least [`PROBE_U`], a stuck
//! one gets a ±[`DITHER_U`] square wave around its value. Both are small against the hover
//! setpoint (≈ 0.29) and the closed loop absorbs them.

use array_coordinator::alloc::MotorHealth;
use std::collections::VecDeque;

/// Samples per decision window (20 ms at 1 kHz: about one motor time constant).
pub const WINDOW: usize = 20;
/// Least command applied to a motor reported off, so that a repair shows in the telemetry.
pub const PROBE_U: f64 = 0.05;
/// Dither applied around a stuck motor's value, so that an unstuck motor shows.
pub const DITHER_U: f64 = 0.02;
/// Mean prediction below which nothing is decided.
const MIN_EVIDENCE: f64 = 0.03;
/// Consecutive samples of a motor reading 0 while it should spin at ≥ [`FAST_OFF_MIN_U`]
/// that prove it off before a whole window is in: a healthy motor's output falls by at most
/// 1 − e^(−dt/τ) ≈ 5 % a tick, so from ≥ 0.1 it cannot read < 0.005 even once. Four ticks
/// instead of twenty: the array loses a motor's thrust uncompensated for 4 ms, not 20.
const FAST_OFF_SAMPLES: usize = 4;
/// Least prediction for the fast "off" verdict.
const FAST_OFF_MIN_U: f64 = 0.1;

/// The command to send to a motor with `health` when the leader asks for `u`, at mission time
/// `t_s` (see the module docs).
pub fn probe(health: MotorHealth, u: f64, t_s: f64) -> f64 {
    match health {
        MotorHealth::Dead => u.max(PROBE_U),
        MotorHealth::Stuck(v) => {
            let phase = (t_s * 5.0).rem_euclid(1.0); // 5 Hz square wave
            (v + if phase < 0.5 { DITHER_U } else { -DITHER_U }).clamp(0.0, 1.0)
        }
        _ => u,
    }
}

/// Fault detector of one motor.
#[derive(Debug, Clone)]
pub struct FaultDetector {
    /// exp(−dt/τ_m).
    decay: f64,
    predicted: f64,
    window: VecDeque<(f64, f64)>,
    health: MotorHealth,
    /// Tick of the last sample.
    last_tick: Option<u64>,
}

impl FaultDetector {
    /// A detector for a motor with lag `tau_s`, sampled every `dt_s`.
    pub fn new(tau_s: f64, dt_s: f64) -> Self {
        let decay = if tau_s > 0.0 { (-dt_s / tau_s).exp() } else { 0.0 };
        Self { decay, predicted: 0.0, window: VecDeque::with_capacity(WINDOW + 1), health: MotorHealth::Healthy, last_tick: None }
    }

    /// The current verdict.
    pub fn health(&self) -> MotorHealth {
        self.health
    }

    /// One sample: `telemetry` is the output read at control tick `tick`, `commanded` what the
    /// motor was told over the previous tick (None: the ESC had no fresh setpoint; no
    /// evidence). Returns the new verdict when it changed. A sample that does not follow the
    /// last one (frames skipped after a stall) starts the window again: the motor moved over
    /// ticks this detector did not see.
    pub fn update(&mut self, tick: u64, telemetry: f64, commanded: Option<f64>) -> Option<MotorHealth> {
        let follows = self.last_tick.is_none_or(|t| tick == t + 1);
        self.last_tick = Some(tick);
        let Some(u) = commanded.filter(|_| follows) else {
            // The ESC timed out, nothing was commanded or ticks were missed: track the
            // telemetry, decide nothing.
            self.predicted = telemetry;
            self.window.clear();
            return None;
        };
        // The output read now resulted from `u` acting over the last tick (the plant integrates
        // the same lag exactly).
        let u = u.clamp(0.0, 1.0);
        self.predicted = u + (self.predicted - u) * self.decay;
        self.window.push_back((telemetry, self.predicted));
        if self.window.len() > WINDOW {
            self.window.pop_front();
        }
        let verdict = match self.fast_off() {
            Some(v) => v,
            None if self.window.len() < WINDOW => return None,
            None => self.decide()?,
        };
        if verdict == self.health {
            return None;
        }
        // A stuck value or a factor that drifts by a little is the same fault.
        let same = match (verdict, self.health) {
            (MotorHealth::Stuck(a), MotorHealth::Stuck(b)) => (a - b).abs() < 0.01,
            (MotorHealth::Degraded(a), MotorHealth::Degraded(b)) => (a - b).abs() < 0.03,
            _ => false,
        };
        if same {
            return None;
        }
        self.health = verdict;
        Some(verdict)
    }

    /// [`FAST_OFF_SAMPLES`] readings of 0 against a clearly spinning prediction: off.
    fn fast_off(&self) -> Option<MotorHealth> {
        let n = self.window.len();
        let recent = self.window.range(n.saturating_sub(FAST_OFF_SAMPLES)..);
        (n >= FAST_OFF_SAMPLES && recent.into_iter().all(|&(w, hat)| w < 0.005 && hat >= FAST_OFF_MIN_U)).then_some(MotorHealth::Dead)
    }

    fn decide(&self) -> Option<MotorHealth> {
        let n = self.window.len() as f64;
        let mean_w = self.window.iter().map(|s| s.0).sum::<f64>() / n;
        let mean_hat = self.window.iter().map(|s| s.1).sum::<f64>() / n;
        if mean_hat < MIN_EVIDENCE {
            return None;
        }
        let (mut moved_w, mut moved_hat) = (0.0, 0.0);
        for (a, b) in self.window.iter().zip(self.window.iter().skip(1)) {
            moved_w += (b.0 - a.0).abs();
            moved_hat += (b.1 - a.1).abs();
        }
        let max_w = self.window.iter().map(|s| s.0).fold(0.0, f64::max);
        if max_w < 0.005 {
            return Some(MotorHealth::Dead);
        }
        if moved_hat > 5e-4 && moved_w < 0.05 * moved_hat {
            let last = self.window.back().map_or(0.0, |s| s.0);
            return Some(MotorHealth::Stuck((last * 1000.0).round() / 1000.0));
        }
        let ratio = mean_w / mean_hat;
        let follows = (moved_w - ratio * moved_hat).abs() <= 0.25 * ratio * moved_hat + 2e-4;
        if !follows {
            return None;
        }
        // Bands wide enough for a setpoint applied a tick late in real time.
        if (ratio - 1.0).abs() < 0.04 {
            Some(MotorHealth::Healthy)
        } else if ratio < 0.93 {
            Some(MotorHealth::Degraded((ratio * 100.0).round() / 100.0))
        } else {
            None
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Drives a detector against a simulated motor (exact lag) with a fault from tick 100.
    fn run(fault: impl Fn(f64, f64) -> f64) -> Vec<(usize, MotorHealth)> {
        let (tau, dt): (f64, f64) = (0.02, 0.001);
        let decay = (-dt / tau).exp();
        let mut d = FaultDetector::new(tau, dt);
        let (mut w_true, mut changes) = (0.0, Vec::new());
        let mut u_prev = 0.0;
        for k in 0..400 {
            let t = k as f64 * dt;
            // Telemetry at t_k: the output after u_prev acted over the last tick.
            let tele = if k >= 100 { fault(w_true, u_prev) } else { w_true };
            if let Some(h) = d.update(k as u64, tele, Some(u_prev)) {
                changes.push((k, h));
            }
            let cmd = probe(d.health(), 0.3 + 0.02 * (t * 7.0).sin(), t);
            w_true = cmd + (w_true - cmd) * decay;
            u_prev = cmd;
        }
        changes
    }

    #[test]
    fn a_healthy_motor_is_never_flagged() {
        assert!(run(|w, _| w).is_empty());
    }

    #[test]
    fn a_healthy_motor_cut_to_zero_is_not_read_as_off() {
        // The steepest healthy fall: full thrust, then 0 (a disarm, a landing cut).
        let (tau, dt): (f64, f64) = (0.02, 0.001);
        let decay = (-dt / tau).exp();
        let mut d = FaultDetector::new(tau, dt);
        let (mut w, mut u_prev) = (0.0, 0.0);
        for k in 0..600u64 {
            assert_eq!(d.update(k, w, Some(u_prev)), None, "tick {k}: a healthy motor flagged at w = {w}");
            let cmd = if k < 300 { 1.0 } else { 0.0 };
            w = cmd + (w - cmd) * decay;
            u_prev = cmd;
        }
    }

    #[test]
    fn off_stuck_and_degraded_are_told_apart_within_a_window() {
        let off = run(|_, _| 0.0);
        assert_eq!(off[0].1, MotorHealth::Dead);
        assert_eq!(off[0].0, 100 + FAST_OFF_SAMPLES - 1, "off is told in four samples: {off:?}");
        let stuck = run(|_, _| 0.4);
        assert!(matches!(stuck[0].1, MotorHealth::Stuck(v) if approx::abs_diff_eq!(v, 0.4, epsilon = 1e-9)), "{stuck:?}");
        let degraded = run(|w, _| 0.6 * w);
        assert!(
            matches!(degraded.last().unwrap().1, MotorHealth::Degraded(e) if approx::abs_diff_eq!(e, 0.6, epsilon = 0.02)),
            "{degraded:?}"
        );
    }

    #[test]
    fn skipped_frames_are_not_read_as_a_weak_motor() {
        // A healthy motor whose agent, after stalls, sees only every 4th frame for a while (it
        // drains to the newest): the output moved over ticks the detector did not see.
        let (tau, dt): (f64, f64) = (0.02, 0.001);
        let decay = (-dt / tau).exp();
        let mut d = FaultDetector::new(tau, dt);
        let (mut w, mut u_prev) = (0.0, 0.0);
        for k in 0..2000u64 {
            let seen = !(500..900).contains(&k) || k % 4 == 0;
            if seen {
                assert_eq!(d.update(k, w, Some(u_prev)), None, "tick {k}: a healthy motor flagged");
            }
            let cmd = if (k / 15) % 2 == 0 { 0.25 } else { 0.35 };
            w = cmd + (w - cmd) * decay;
            u_prev = cmd;
        }
    }

    #[test]
    fn nothing_is_decided_without_evidence() {
        let mut d = FaultDetector::new(0.02, 0.001);
        for k in 0..100 {
            assert_eq!(d.update(k, 0.0, Some(0.0)), None);
        }
        assert_eq!(d.health(), MotorHealth::Healthy);
    }
}
