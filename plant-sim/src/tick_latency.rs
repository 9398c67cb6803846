//! Honest tick latency: the wall time from publishing tick k to holding the setpoint computed
//! from frame k of the last module expected to answer it, *whenever* that setpoint arrives
//! (after the deadline too). A tick whose setpoints do not all arrive within the window is
//! *unanswered*: a deadline miss with no latency, ranked as infinitely late in the percentiles,
//! so a percentile that lands on one is undefined (`None`) instead of looking fast.
//!
//! Before this, a tick counted as answered when every module had answered *or had been given
//! up on*, so a tick whose modules were all given up on recorded the ~1 µs it took to notice
//! (p50 1 µs next to 71 % missed deadlines, issue 13). Time is passed in; nothing here reads a
//! clock.

use serde::Serialize;
use std::{collections::VecDeque, time::Instant};

/// One published tick still waiting for answers.
#[derive(Debug)]
struct Pending {
    tick: u64,
    published: Instant,
    deadline: Instant,
    /// Modules whose setpoint computed from this frame has not arrived yet (empty: answered).
    waiting: Vec<u16>,
}

/// Tracks every published tick until all its expected modules answer or the window passes.
#[derive(Debug)]
pub struct TickLatency {
    pending: VecDeque<Pending>,
    /// Emptied `waiting` vectors, reused (no allocation per tick after warm-up).
    spare: Vec<Vec<u16>>,
    window: usize,
    samples_us: Vec<f64>,
    published: u64,
    unanswered: u64,
    late: u64,
}

/// What a run measured (these names are the fields of plant.json and floor.json).
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LatencyStats {
    /// Ticks published.
    pub ticks_published: u64,
    /// Ticks every expected module answered (on time or late).
    pub ticks_answered: u64,
    /// Ticks answered after their deadline.
    pub ticks_late: u64,
    /// Ticks not answered by every expected module within the window (the next `window`
    /// ticks: about a second), or with nobody expected to answer.
    pub ticks_unanswered: u64,
    /// Ticks not answered by their deadline: `ticks_late + ticks_unanswered`.
    pub deadline_misses: u64,
    /// Median over all ticks, unanswered ones ranked infinitely late [µs] (null: undefined).
    pub latency_p50_us: Option<f64>,
    /// 99th percentile, likewise [µs].
    pub latency_p99_us: Option<f64>,
    /// Largest (null when any tick went unanswered) [µs].
    pub latency_max_us: Option<f64>,
    /// Latency of every answered tick, in the order they completed [µs].
    #[serde(skip)]
    pub latencies_us: Vec<f64>,
}

/// A latency percentile for people: an undefined one (its rank is a tick never answered)
/// says so.
pub fn fmt_us(v: Option<f64>) -> String {
    v.map_or_else(|| "undefined (unanswered ticks)".into(), |v| format!("{v:.0}"))
}

impl LatencyStats {
    /// latency_us.txt: one answered tick's latency a line, each exactly as the percentiles saw
    /// it (shortest round-trip form). Rounded to 0.1 µs, the file's median could exceed the
    /// reported p50 of the same sample (244.9 against 244.857 µs: tests/distributed.rs, CI).
    pub fn latencies_text(&self) -> String {
        let lines: Vec<String> = self.latencies_us.iter().map(|l| l.to_string()).collect();
        lines.join("\n")
    }
}

impl TickLatency {
    /// A tracker that gives a tick up as unanswered once `window` newer ticks were published;
    /// `expected_ticks` sizes the sample buffer.
    pub fn new(window: usize, expected_ticks: usize) -> Self {
        let window = window.max(1);
        Self {
            pending: VecDeque::with_capacity(window + 1),
            spare: Vec::with_capacity(window + 1),
            window,
            samples_us: Vec::with_capacity(expected_ticks.min(1 << 24)),
            published: 0,
            unanswered: 0,
            late: 0,
        }
    }

    /// Tick `tick` (increasing) was published at `at`; each of `expected` must answer it, on
    /// time if by `deadline`. A tick nobody is expected to answer is unanswered.
    pub fn publish(&mut self, tick: u64, at: Instant, deadline: Instant, expected: impl IntoIterator<Item = u16>) {
        while self.pending.len() >= self.window {
            self.give_up_oldest();
        }
        let mut waiting = self.spare.pop().unwrap_or_default();
        waiting.clear();
        waiting.extend(expected);
        self.published += 1;
        if waiting.is_empty() {
            self.unanswered += 1;
            self.spare.push(waiting);
            return;
        }
        self.pending.push_back(Pending { tick, published: at, deadline, waiting });
    }

    /// Module `id` delivered its setpoint computed from frame `tick`, received at `at`.
    pub fn answer(&mut self, id: u16, tick: u64, at: Instant) {
        let Ok(i) = self.pending.binary_search_by_key(&tick, |p| p.tick) else { return };
        let p = &mut self.pending[i];
        let Some(j) = p.waiting.iter().position(|&w| w == id) else { return };
        p.waiting.swap_remove(j);
        if p.waiting.is_empty() {
            self.samples_us.push(at.saturating_duration_since(p.published).as_secs_f64() * 1e6);
            if at > p.deadline {
                self.late += 1;
            }
            self.pop_done();
        }
    }

    fn pop_done(&mut self) {
        while self.pending.front().is_some_and(|p| p.waiting.is_empty()) {
            let p = self.pending.pop_front().expect("checked");
            self.spare.push(p.waiting);
        }
    }

    fn give_up_oldest(&mut self) {
        if let Some(p) = self.pending.pop_front() {
            if !p.waiting.is_empty() {
                self.unanswered += 1;
            }
            self.spare.push(p.waiting);
        }
        self.pop_done();
    }

    /// Ends the run: ticks still waiting are unanswered.
    pub fn finish(mut self) -> LatencyStats {
        while !self.pending.is_empty() {
            self.give_up_oldest();
        }
        let answered = self.samples_us.len() as u64;
        let mut sorted = self.samples_us.clone();
        sorted.sort_by(f64::total_cmp);
        let n = answered + self.unanswered;
        let rank = |p: f64| -> Option<f64> {
            if n == 0 {
                return None;
            }
            let i = ((n - 1) as f64 * p).round() as u64;
            (i < answered).then(|| sorted[i as usize])
        };
        LatencyStats {
            ticks_published: self.published,
            ticks_answered: answered,
            ticks_late: self.late,
            ticks_unanswered: self.unanswered,
            deadline_misses: self.late + self.unanswered,
            latency_p50_us: rank(0.5),
            latency_p99_us: rank(0.99),
            latency_max_us: if self.unanswered == 0 { sorted.last().copied() } else { None },
            latencies_us: self.samples_us,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::time::Duration;

    fn us(n: u64) -> Duration {
        Duration::from_micros(n)
    }

    #[test]
    fn the_latency_file_holds_the_latencies_exactly() {
        let s = LatencyStats { latencies_us: vec![244.85700000000003, 0.1 + 0.2, 1e-3, 1000.0], ..Default::default() };
        let back: Vec<f64> = s.latencies_text().lines().map(|l| l.parse().unwrap()).collect();
        assert_eq!(back, s.latencies_us);
    }

    #[test]
    fn a_tick_is_timed_to_its_last_expected_setpoint() {
        let t0 = Instant::now();
        let mut l = TickLatency::new(100, 10);
        l.publish(0, t0, t0 + us(1000), [1, 2, 3]);
        l.answer(1, 0, t0 + us(100));
        l.answer(3, 0, t0 + us(250));
        l.answer(2, 0, t0 + us(400));
        let s = l.finish();
        assert_eq!((s.ticks_published, s.ticks_answered, s.ticks_late, s.ticks_unanswered, s.deadline_misses), (1, 1, 0, 0, 0));
        assert_eq!(s.latencies_us, vec![400.0]);
        assert_eq!((s.latency_p50_us, s.latency_max_us), (Some(400.0), Some(400.0)));
    }

    #[test]
    fn ticks_whose_setpoints_never_come_are_misses_not_fast_ticks() {
        // The measurement bug of issue 13: agents that fall behind used to be "given up on"
        // and their ticks then counted as answered in about a microsecond.
        let t0 = Instant::now();
        let mut l = TickLatency::new(5, 100);
        for k in 0..10u64 {
            let at = t0 + us(1000 * k);
            l.publish(k, at, at + us(1000), [1, 2]);
            l.answer(1, k, at + us(1)); // one module answers at once, the other never
        }
        let s = l.finish();
        assert_eq!((s.ticks_published, s.ticks_answered, s.ticks_unanswered, s.deadline_misses), (10, 0, 10, 10));
        assert_eq!((s.latency_p50_us, s.latency_p99_us, s.latency_max_us), (None, None, None), "no percentile from ticks never answered");
    }

    #[test]
    fn a_setpoint_after_the_deadline_still_times_its_tick_and_counts_as_late() {
        let t0 = Instant::now();
        let mut l = TickLatency::new(100, 10);
        l.publish(0, t0, t0 + us(1000), [1]);
        l.publish(1, t0 + us(1000), t0 + us(2000), [1]);
        l.answer(1, 0, t0 + us(1500)); // tick 0's setpoint lands during tick 1
        l.answer(1, 1, t0 + us(1600));
        let s = l.finish();
        assert_eq!((s.ticks_answered, s.ticks_late, s.deadline_misses), (2, 1, 1));
        assert_eq!(s.latencies_us, vec![1500.0, 600.0]);
    }

    #[test]
    fn a_setpoint_of_another_frame_or_module_answers_nothing() {
        let t0 = Instant::now();
        let mut l = TickLatency::new(100, 10);
        l.publish(3, t0, t0 + us(1000), [1]);
        l.answer(1, 4, t0 + us(10)); // computed from a newer frame: tick 3 stays unanswered
        l.answer(9, 3, t0 + us(10)); // not expected
        l.answer(1, 2, t0 + us(10)); // older than anything pending
        let s = l.finish();
        assert_eq!((s.ticks_answered, s.ticks_unanswered), (0, 1));
    }

    #[test]
    fn a_tick_nobody_is_expected_to_answer_is_unanswered() {
        let t0 = Instant::now();
        let mut l = TickLatency::new(100, 10);
        l.publish(0, t0, t0 + us(1000), []);
        l.publish(1, t0, t0 + us(1000), [2]);
        l.answer(2, 1, t0 + us(300));
        let s = l.finish();
        assert_eq!((s.ticks_published, s.ticks_answered, s.ticks_unanswered), (2, 1, 1));
        // Two ticks, one answered in 300 µs and one never: the median (rank 1 of 0..=1, rounded)
        // is the unanswered one.
        assert_eq!(s.latency_p50_us, None);
    }

    #[test]
    fn percentiles_rank_unanswered_ticks_last() {
        let t0 = Instant::now();
        let mut l = TickLatency::new(1000, 100);
        for k in 0..100u64 {
            let at = t0 + us(1000 * k);
            l.publish(k, at, at + us(1000), [1]);
            if k != 50 && k != 60 {
                l.answer(1, k, at + us(100 + k));
            }
        }
        let s = l.finish();
        assert_eq!((s.ticks_answered, s.ticks_unanswered), (98, 2));
        // Rank 50 of 0..=99: the answered ticks 0..=49 fill ranks 0..=49, then 51 (tick 50 never).
        assert_eq!(s.latency_p50_us, Some(151.0));
        assert_eq!(s.latency_p99_us, None, "ranks 98 and 99 are the unanswered ticks");
        assert_eq!(s.latency_max_us, None);
    }

    #[test]
    fn the_window_gives_old_ticks_up_and_reuses_their_buffers() {
        let t0 = Instant::now();
        let mut l = TickLatency::new(3, 10);
        for k in 0..10u64 {
            l.publish(k, t0, t0, [1, 2, 3]);
        }
        assert_eq!(l.pending.len(), 3);
        assert!(l.spare.len() <= 1, "given-up buffers are reused");
        l.answer(1, 0, t0); // already given up: ignored
        let s = l.finish();
        assert_eq!((s.ticks_published, s.ticks_unanswered), (10, 10));
    }
}
