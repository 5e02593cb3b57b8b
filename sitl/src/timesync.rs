//! PX4's TIMESYNC offset filter, re-implemented from the behaviour of PX4's
//! `src/lib/timesync/Timesync.cpp` (not copied): a double-exponential
//! smoother of the observed offset between the remote clock and ours, with
//! gains scheduled from fast to slow over the first 500 accepted exchanges;
//! only exchanges with a round trip under 10 ms are used; five consecutive
//! samples more than 100 ms from a converged estimate reset the filter (a
//! clock jump on the remote side). PX4 maps a remote `time_usec` onto its own
//! clock only once converged (≥ 500 accepted samples); before that it stamps
//! the arrival time instead.

/// Gains at the start and end of the convergence window.
const ALPHA_INITIAL: f64 = 0.05;
const BETA_INITIAL: f64 = 0.05;
const ALPHA_FINAL: f64 = 0.003;
const BETA_FINAL: f64 = 0.003;
/// Accepted exchanges before the estimate is trusted.
pub const CONVERGENCE_WINDOW: u32 = 500;
/// Largest usable round-trip time, µs.
pub const MAX_RTT_US: u64 = 10_000;
const MAX_DEVIATION_US: u64 = 100_000;
const MAX_CONSECUTIVE_HIGH_DEVIATION: u32 = 5;

/// What one exchange did to the filter.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SyncOutcome {
    /// Used to update the offset.
    Accepted,
    /// Round trip too long.
    HighRtt,
    /// Far from the converged estimate (counted towards a reset).
    HighDeviation,
    /// Five far samples in a row: the filter restarted.
    Reset,
}

/// PX4-style time synchroniser state.
#[derive(Debug, Clone, Default)]
pub struct Px4Timesync {
    sequence: u32,
    offset_us: f64,
    skew: f64,
    high_deviation: u32,
    /// Exchanges refused for a high round-trip time.
    pub high_rtt_count: u64,
    /// Filter resets after clock jumps.
    pub resets: u64,
    /// Last round-trip time, µs.
    pub last_rtt_us: u64,
}

impl Px4Timesync {
    /// Whether the offset is trusted (PX4 `sync_converged`).
    pub fn converged(&self) -> bool {
        self.sequence >= CONVERGENCE_WINDOW
    }

    /// Accepted exchanges so far (saturates at the window in meaning, not in value).
    pub fn accepted(&self) -> u32 {
        self.sequence
    }

    /// Estimated offset, µs: local = remote + offset.
    pub fn offset_us(&self) -> i64 {
        self.offset_us as i64
    }

    /// Handle a TIMESYNC response to one of our requests: `now_us` our clock at
    /// arrival, `remote_ns` = tc1 (remote clock), `originate_ns` = ts1 (our
    /// clock when we sent the request).
    pub fn update(&mut self, now_us: u64, remote_ns: i64, originate_ns: i64) -> SyncOutcome {
        let originate_us = originate_ns / 1000;
        let remote_us = remote_ns / 1000;
        // Offset assuming a symmetric round trip.
        let observed = (originate_us + now_us as i64 - 2 * remote_us) / 2;
        let rtt = (now_us as i64 - originate_us).max(0) as u64;
        self.last_rtt_us = rtt;
        if rtt >= MAX_RTT_US {
            self.high_rtt_count += 1;
            return SyncOutcome::HighRtt;
        }
        let deviation = (self.offset_us as i64 - observed).unsigned_abs();
        if self.converged() && deviation > MAX_DEVIATION_US {
            self.high_deviation += 1;
            if self.high_deviation > MAX_CONSECUTIVE_HIGH_DEVIATION {
                self.reset();
                self.resets += 1;
                return SyncOutcome::Reset;
            }
            return SyncOutcome::HighDeviation;
        }
        let (alpha, beta) = if self.converged() {
            (ALPHA_FINAL, BETA_FINAL)
        } else {
            // Sigmoid schedule over the convergence window.
            let progress = self.sequence as f64 / CONVERGENCE_WINDOW as f64;
            let p = 1.0 - (0.5 * (1.0 - 1.0 / (1.0 - progress))).exp();
            (
                p * ALPHA_FINAL + (1.0 - p) * ALPHA_INITIAL,
                p * BETA_FINAL + (1.0 - p) * BETA_INITIAL,
            )
        };
        if self.sequence == 0 {
            self.offset_us = observed as f64;
        } else {
            let prev = self.offset_us;
            self.offset_us = alpha * observed as f64 + (1.0 - alpha) * (self.offset_us + self.skew);
            self.skew = beta * (self.offset_us - prev) + (1.0 - beta) * self.skew;
        }
        self.sequence += 1;
        self.high_deviation = 0;
        SyncOutcome::Accepted
    }

    /// PX4 `sync_stamp`: a remote stamp on our clock once converged, else `now_us`.
    pub fn sync_stamp(&self, remote_us: u64, now_us: u64) -> u64 {
        if self.converged() {
            (remote_us as i64 + self.offset_us as i64).max(0) as u64
        } else {
            now_us
        }
    }

    /// Forget everything (also done on an autopilot reboot).
    pub fn reset(&mut self) {
        let (rtt, resets, high) = (self.last_rtt_us, self.resets, self.high_rtt_count);
        *self = Self::default();
        self.last_rtt_us = rtt;
        self.resets = resets;
        self.high_rtt_count = high;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A remote clock 3.2 s behind ours, 1 ms symmetric round trips: the filter
    /// converges after exactly 500 exchanges to the true offset.
    #[test]
    fn converges_after_500_good_exchanges() {
        let mut ts = Px4Timesync::default();
        let offset = 3_200_000i64;
        let mut now = 10_000_000u64;
        for i in 0..600 {
            let sent = now;
            let remote_at_reply = (sent as i64 + 500 - offset) * 1000;
            now += 1000;
            assert_eq!(
                ts.update(now, remote_at_reply, sent as i64 * 1000),
                SyncOutcome::Accepted
            );
            assert_eq!(ts.converged(), i + 1 >= 500);
            now += 99_000;
        }
        assert!((ts.offset_us() - offset).abs() < 5, "{}", ts.offset_us());
        assert_eq!(ts.sync_stamp(1_000_000, now), (1_000_000 + offset) as u64);
    }

    #[test]
    fn slow_round_trips_are_not_used() {
        let mut ts = Px4Timesync::default();
        assert_eq!(
            ts.update(20_000, 5_000_000, 5_000_000),
            SyncOutcome::HighRtt
        );
        assert_eq!(ts.accepted(), 0);
        assert_eq!(ts.sync_stamp(123, 456), 456);
    }

    #[test]
    fn clock_jump_resets_after_five_far_samples() {
        let mut ts = Px4Timesync::default();
        let mut now = 1_000_000u64;
        for _ in 0..500 {
            ts.update(now + 1000, (now as i64 + 500) * 1000, now as i64 * 1000);
            now += 100_000;
        }
        assert!(ts.converged());
        let mut outcomes = vec![];
        for _ in 0..6 {
            // Remote clock jumped 10 s ahead.
            outcomes.push(ts.update(
                now + 1000,
                (now as i64 + 10_000_500) * 1000,
                now as i64 * 1000,
            ));
            now += 100_000;
        }
        assert_eq!(outcomes[..5], [SyncOutcome::HighDeviation; 5]);
        assert_eq!(outcomes[5], SyncOutcome::Reset);
        assert!(!ts.converged());
    }
}
