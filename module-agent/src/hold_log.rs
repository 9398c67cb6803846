//! What the events channel hears about holds, rate-limited. On a loaded machine commands come
//! a tick or two late hundreds of times a flight; announcing each hold as it began flooded the
//! channel (6 692 events in 16 s, issue 12). Now an episode is told once, when it ends, with
//! the ticks it held; episodes ending within [`REPORT_INTERVAL_S`] of the last report are counted
//! and folded into the next one. Failing safe is always told at once. Pure: time is an
//! argument.

use crate::hold::HoldStep;

/// Least time between two hold reports of one agent [s].
pub const REPORT_INTERVAL_S: f64 = 1.0;

#[derive(Debug, Clone, Copy, PartialEq)]
struct Episode {
    since_s: f64,
    command_tick: u64,
    failsafe: bool,
    /// Ticks held so far.
    ticks: u32,
}

/// One agent's hold reporting.
#[derive(Debug, Clone, Default)]
pub struct HoldLog {
    episode: Option<Episode>,
    last_report_s: Option<f64>,
    folded: u32,
    folded_longest: u32,
}

/// A report: the ticks held (the event value) and the text.
pub type Report = (f64, String);

impl HoldLog {
    /// A tick without a valid command at `now_s` (what the hold policy decided): a report when
    /// the hold turns into a fail-safe ramp-down.
    pub fn on_hold(&mut self, now_s: f64, step: &HoldStep) -> Option<Report> {
        if step.started || self.episode.is_none() {
            self.episode = Some(Episode { since_s: now_s, command_tick: step.command_tick, failsafe: false, ticks: 0 });
        }
        let e = self.episode.as_mut()?;
        e.ticks += 1;
        if step.failsafe && !e.failsafe {
            e.failsafe = true;
            let ms = (now_s - e.since_s) * 1e3;
            let text = format!("no valid command since tick {} ({} ticks, {ms:.0} ms): failing safe", e.command_tick, e.ticks);
            return Some((f64::from(e.ticks), text));
        }
        None
    }

    /// A valid command arrived at `now_s`: the open episode (if any) ends, and is reported
    /// unless another report went out less than [`REPORT_INTERVAL_S`] ago.
    pub fn on_command(&mut self, now_s: f64) -> Option<Report> {
        let e = self.episode.take()?;
        if self.last_report_s.is_some_and(|t| now_s - t < REPORT_INTERVAL_S) {
            self.folded += 1;
            self.folded_longest = self.folded_longest.max(e.ticks);
            return None;
        }
        let mut text = format!("held {} ticks: no valid command after tick {}", e.ticks, e.command_tick);
        if self.folded > 0 {
            text += &format!("; {} more since the last report, longest {} ticks", self.folded, self.folded_longest);
        }
        self.last_report_s = Some(now_s);
        self.folded = 0;
        self.folded_longest = 0;
        Some((f64::from(e.ticks), text))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hold(tick: u64, started: bool, failsafe: bool) -> HoldStep {
        HoldStep { u: 0.3, failsafe, command_tick: tick, started }
    }

    #[test]
    fn an_episode_is_told_once_when_it_ends_with_its_duration() {
        let mut log = HoldLog::default();
        assert_eq!(log.on_hold(1.004, &hold(1000, true, false)), None);
        assert_eq!(log.on_hold(1.005, &hold(1000, false, false)), None);
        let (ticks, text) = log.on_command(1.007).unwrap();
        assert_eq!(ticks, 2.0);
        assert_eq!(text, "held 2 ticks: no valid command after tick 1000");
        assert_eq!(log.on_command(1.008), None, "no episode open");
    }

    #[test]
    fn episodes_within_the_interval_are_folded_into_the_next_report() {
        let mut log = HoldLog::default();
        log.on_hold(1.0, &hold(999, true, false));
        assert!(log.on_command(1.002).is_some());
        // 100 short holds in the next second: silent.
        for i in 0..100 {
            let t = 1.01 + i as f64 * 0.009;
            log.on_hold(t, &hold(1000 + i, true, false));
            if i == 50 {
                for k in 1..6 {
                    log.on_hold(t + k as f64 * 0.001, &hold(1000 + i, false, false));
                }
            }
            assert_eq!(log.on_command(t + 0.006), None, "hold {i} told");
        }
        log.on_hold(2.5, &hold(2499, true, false));
        let (_, text) = log.on_command(2.504).unwrap();
        assert_eq!(text, "held 1 ticks: no valid command after tick 2499; 100 more since the last report, longest 6 ticks");
        assert!(text.len() <= 96, "fits an event's text");
    }

    #[test]
    fn failing_safe_is_told_at_once_even_right_after_a_report() {
        let mut log = HoldLog::default();
        log.on_hold(1.0, &hold(999, true, false));
        log.on_command(1.002);
        log.on_hold(1.1, &hold(1099, true, false));
        let (ticks, text) = log.on_hold(1.4, &hold(1099, false, true)).unwrap();
        assert_eq!(ticks, 2.0);
        assert_eq!(text, "no valid command since tick 1099 (2 ticks, 300 ms): failing safe");
        assert_eq!(log.on_hold(1.401, &hold(1099, false, true)), None, "told once");
    }
}
