//! How long a silent member is still believed alive (pure, on the mission clock).
//!
//! A hung agent and a live one that the machine did not schedule look the same while they are
//! silent; they differ in what came before. On a loaded machine (two CPU hogs beside a Zenoh
//! array on 2 vCPUs, issue 12) every process is descheduled now and then: presences stamped
//! every 2 ms come with gaps of 8–16 ms between their stamps, from every peer, and each time
//! the peer turns out alive. Judging the leader by the plain 12 ms member timeout there elected
//! 2–6 times a flight (each election a second one when the most central module came back).
//! A quiet machine shows gaps of 2–4 ms, and a hang is a silence far longer than any seen.
//!
//! So, like the accrual failure detectors of Cassandra and Akka (Hayashibara et al., 2004) and
//! TCP's retransmission timeout, the suspicion timeout follows the silences this agent has
//! recently seen live peers come back from — the gaps between consecutive stamps of a peer's
//! presences, so neither this agent's own absence (a backlog drained at one instant has
//! regular stamps) nor a slow link (delayed, not sparser) counts: [`SUSPICION_FACTOR`] × the
//! longest of the last 1–2 s + [`SUSPICION_SLACK_S`], never below the member timeout, never above [`SUSPICION_CAP_TIMEOUTS`] of it. A
//! silence at least as long as that cap is an outage (a kill, a restart, a partition), not
//! jitter, and is not learnt from.
//!
//! What it stretches: whether the leader this agent follows is still believed (a claim over it
//! waits), and whom the leader keeps in the allocation. What it does not: the lease and the
//! takeover wait (ARCHITECTURE.md §3), which stay on the member timeout — a claim that waits
//! longer never lets two controllers overlap — and a process the transport reports dead
//! (SIGKILL), which is dropped at once whatever the suspicion.

use mrfa_shared::ModuleId;

/// Suspicion timeout = this × the longest recent gap a live peer came back from …
pub const SUSPICION_FACTOR: f64 = 2.0;
/// … + this: the delivery of the presence that ends a gap, on top of the gap itself (a
/// leader's 17 ms gap after gaps of 10 ms was seen as 20+ ms of silence and replaced when the
/// slack was 0: `mrfa fly flyable --transport zenoh` beside two CPU hogs).
pub const SUSPICION_SLACK_S: f64 = 0.004;
/// The suspicion timeout never exceeds this many member timeouts (36 ms at the default 12 ms:
/// a hung leader is still replaced well inside the 300 ms hold and the 60 ms STOP target).
pub const SUSPICION_CAP_TIMEOUTS: f64 = 3.0;
/// Silences are remembered per bucket of this length; the two newest buckets count (1–2 s).
pub const SUSPICION_BUCKET_S: f64 = 1.0;

/// The two longest silences of distinct peers in one bucket: (peer, silence [s]), longest first.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
struct Top2([(ModuleId, f64); 2]);

impl Top2 {
    fn add(&mut self, id: ModuleId, silence_s: f64) {
        let t = &mut self.0;
        if t[0].0 == id || t[0].1 == 0.0 {
            t[0] = (id, t[0].1.max(silence_s));
        } else if t[1].0 == id || silence_s > t[1].1 {
            t[1] = (id, t[1].1.max(silence_s));
        }
        if t[1].1 > t[0].1 {
            t.swap(0, 1);
        }
    }
}

/// The longest recent silences (two buckets of [`SUSPICION_BUCKET_S`]).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Suspicion {
    /// Bucket index of `current` (mission time / bucket length).
    bucket: i64,
    /// Longest silences in the current bucket.
    current: Top2,
    /// Longest silences in the bucket before it.
    previous: Top2,
}

fn bucket_of(now_s: f64) -> i64 {
    (now_s / SUSPICION_BUCKET_S).floor() as i64
}

impl Suspicion {
    /// Peer `id` was silent for `silence_s` until a presence of it arrived at `now_s`. A
    /// silence of at least `cap_s` (an outage) is ignored.
    pub fn observe(&mut self, now_s: f64, id: ModuleId, silence_s: f64, cap_s: f64) {
        if !(silence_s.is_finite() && silence_s > 0.0 && silence_s < cap_s) {
            return;
        }
        let b = bucket_of(now_s);
        if b > self.bucket {
            self.previous = if b == self.bucket + 1 { self.current } else { Top2::default() };
            self.current = Top2::default();
            self.bucket = b;
        }
        if b == self.bucket {
            self.current.add(id, silence_s);
        } else if b == self.bucket - 1 {
            self.previous.add(id, silence_s);
        }
    }

    /// The recent silence the machine is judged by at `now_s` [s]: over the last one to two
    /// buckets, the longest of the *second* peer to show one. A stalled machine stalls
    /// everyone; one peer behind a lossy link (a module losing 94 % of its frames) is that
    /// peer's problem, and must not slow the detection of a hung leader (`mrfa sim --swarm
    /// --seed 960`: a leader hung 35 ms before it was replaced, and the array, uncontrollable
    /// meanwhile, could not recover before the ground).
    pub fn recent_max_s(&self, now_s: f64) -> f64 {
        let b = bucket_of(now_s);
        let mut merged = Top2::default();
        let buckets: &[Top2] = if b <= self.bucket {
            &[self.current, self.previous]
        } else if b == self.bucket + 1 {
            &[self.current]
        } else {
            &[]
        };
        for t in buckets {
            for &(id, s) in &t.0 {
                if s > 0.0 {
                    merged.add(id, s);
                }
            }
        }
        merged.0[1].1
    }

    /// How long a silent member is believed at `now_s`, for member timeout `base_s`, at most
    /// `cap_s` [s].
    pub fn timeout_s(&self, now_s: f64, base_s: f64, cap_s: f64) -> f64 {
        let recent = self.recent_max_s(now_s);
        if recent == 0.0 {
            return base_s;
        }
        (SUSPICION_FACTOR * recent + SUSPICION_SLACK_S).min(cap_s).max(base_s)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const T: f64 = 0.012;
    const CAP: f64 = SUSPICION_CAP_TIMEOUTS * T;

    /// The same silence from peers 1 and 2 (the machine-wide evidence).
    fn both(s: &mut Suspicion, now_s: f64, silence_s: f64) {
        s.observe(now_s, 1, silence_s, CAP);
        s.observe(now_s, 2, silence_s, CAP);
    }

    #[test]
    fn a_quiet_machine_keeps_the_member_timeout() {
        let mut s = Suspicion::default();
        for k in 0..1000 {
            both(&mut s, k as f64 * 0.002, 0.003);
        }
        assert_eq!(s.timeout_s(2.0, T, CAP), T, "2 × 3 ms + 4 ms is under the member timeout");
    }

    #[test]
    fn silences_peers_came_back_from_stretch_it_up_to_the_cap() {
        let mut s = Suspicion::default();
        both(&mut s, 5.0, 0.009);
        assert!(approx::abs_diff_eq!(s.timeout_s(5.1, T, CAP), 0.022, epsilon = 1e-12), "2 × 9 ms + 4 ms");
        both(&mut s, 5.2, 0.015);
        assert!(approx::abs_diff_eq!(s.timeout_s(5.3, T, CAP), 0.034, epsilon = 1e-12), "2 × 15 ms + 4 ms");
        both(&mut s, 5.4, 0.030);
        assert_eq!(s.timeout_s(5.5, T, CAP), CAP, "capped at three member timeouts");
        assert_eq!(s.timeout_s(5.5, T, T), T, "a cap of one member timeout turns it off");
    }

    #[test]
    fn one_slow_peer_is_not_a_stalled_machine() {
        let mut s = Suspicion::default();
        for k in 0..20 {
            s.observe(0.1 + k as f64 * 0.005, 5, 0.030, CAP); // #5 behind a lossy link
        }
        s.observe(0.3, 3, 0.004, CAP);
        assert!(approx::abs_diff_eq!(s.recent_max_s(0.4), 0.004, epsilon = 1e-12), "the second peer's longest silence");
        assert_eq!(s.timeout_s(0.4, T, CAP), T);
        s.observe(0.5, 3, 0.014, CAP); // …until a second peer shows a long one too
        approx::assert_abs_diff_eq!(s.timeout_s(0.6, T, CAP), 0.032, epsilon = 1e-12);
    }

    #[test]
    fn the_two_longest_are_of_distinct_peers() {
        let mut t = Top2::default();
        t.add(1, 0.010);
        t.add(1, 0.020);
        assert_eq!(t.0, [(1, 0.020), (0, 0.0)], "one peer fills one place");
        t.add(2, 0.005);
        t.add(3, 0.015);
        assert_eq!(t.0, [(1, 0.020), (3, 0.015)]);
        t.add(3, 0.025);
        assert_eq!(t.0, [(3, 0.025), (1, 0.020)]);
        t.add(2, 0.001);
        assert_eq!(t.0, [(3, 0.025), (1, 0.020)]);
    }

    #[test]
    fn an_outage_is_not_learnt_from() {
        let mut s = Suspicion::default();
        both(&mut s, 3.0, 0.300); // modules restarted 300 ms after a kill
        both(&mut s, 3.0, CAP);
        both(&mut s, 3.0, f64::NAN);
        both(&mut s, 3.0, -1.0);
        assert_eq!(s.recent_max_s(3.0), 0.0);
        assert_eq!(s.timeout_s(3.0, T, CAP), T);
    }

    #[test]
    fn it_forgets_after_one_to_two_buckets() {
        let mut s = Suspicion::default();
        both(&mut s, 10.2, 0.015);
        assert!(approx::abs_diff_eq!(s.timeout_s(10.9, T, CAP), 0.034, epsilon = 1e-12), "same bucket");
        assert!(approx::abs_diff_eq!(s.timeout_s(11.8, T, CAP), 0.034, epsilon = 1e-12), "next bucket: still remembered");
        assert_eq!(s.timeout_s(12.1, T, CAP), T, "two buckets later: forgotten");
        both(&mut s, 11.5, 0.008); // a later observation moves the buckets on
        approx::assert_abs_diff_eq!(s.recent_max_s(11.6), 0.015, epsilon = 1e-12);
        both(&mut s, 12.3, 0.004);
        assert!(approx::abs_diff_eq!(s.recent_max_s(12.4), 0.008, epsilon = 1e-12), "10.2's silence has aged out, 11.5's has not");
        both(&mut s, 20.0, 0.005);
        assert!(approx::abs_diff_eq!(s.recent_max_s(20.0), 0.005, epsilon = 1e-12), "a jump of many buckets forgets everything");
    }

    #[test]
    fn a_late_observation_of_the_previous_bucket_counts() {
        let mut s = Suspicion::default();
        both(&mut s, 7.1, 0.004);
        both(&mut s, 6.9, 0.011); // drained after a frame of the next bucket
        approx::assert_abs_diff_eq!(s.recent_max_s(7.2), 0.011, epsilon = 1e-12);
    }
}
