//! Our side of MAVLink TIMESYNC, and the mapping from the companion's
//! monotonic clock to the autopilot's boot clock.
//!
//! Scheme: mavnav stamps everything it sends with the **autopilot's boot
//! time** (an estimate's `time_usec` is its IMU sample's boot time). So when
//! the autopilot asks (`TIMESYNC` with `tc1 = 0`), we answer with our best
//! estimate of *its* boot clock now; its offset filter (PX4: Timesync.cpp)
//! then converges to ≈ 0 and maps our stamps onto its clock unchanged.
//!
//! The two clocks need not run at the same rate: a simulator in lockstep, or
//! PX4's SITL on a loaded machine, runs a few per cent slower than wall time
//! (and crystals differ by tens of ppm). So the mapping is a line, offset and
//! rate, as TIMESYNC-style filters keep it:
//!
//!   off(t) = local − boot = a + b·(t − t₀),   boot_now = local − off(local)
//!
//! fitted by least squares to the lower envelope of the observed offsets
//! `arrival_local − sample_boot_time`: each half-second bucket keeps its
//! least-delayed sample (a transport delay is never negative, so the minimum
//! is the sample nearest the true clock, robust to queueing jitter), and the
//! last [`BUCKETS`] buckets (8 s) are fitted. `b` is the clock skew; the
//! autopilot's clock rate against ours is `1 − b`. A bucket far above the
//! line (a stalled link) is left out of the fit; a sample below the line
//! pulls the offset down at once (a clock step, or a better sample); a bucket
//! far below it restarts the fit (the autopilot's clock stepped), and so do
//! [`PAUSE_BUCKETS`] buckets in a row far above it: PX4's lockstep SITL
//! pauses its clock now and then (75–310 ms jumps, measured), and a link
//! stall's burst brings fresh samples back to the floor within a bucket. A
//! restarted fit keeps the last fitted rate until it has its own.
//!
//! Fixed-size state: observing a sample allocates nothing.

use mavlink::dialects::common::TIMESYNC_DATA;

/// Width of one lower-envelope bucket, µs.
pub const BUCKET_US: u64 = 500_000;
/// Buckets fitted (8 s of history).
pub const BUCKETS: usize = 16;
/// A bucket minimum this far above the fitted line is a stalled link: not fitted, µs.
const STALL_US: f64 = 20_000.0;
/// A bucket minimum this far below the fitted line: the clock stepped, µs.
const STEP_US: f64 = 50_000.0;
/// Rates outside these are not a clock but a fit gone wrong (a simulator
/// may run 50 times slower or 100 times faster than wall time).
const MIN_RATE: f64 = 0.02;
const MAX_RATE: f64 = 100.0;
/// This many buckets in a row above the line by more than [`STALL_US`]:
/// the autopilot's clock paused (it stepped back against ours).
pub const PAUSE_BUCKETS: usize = 3;
/// The fit needs this much history to estimate a rate, µs.
const MIN_RATE_SPAN_US: f64 = 1_500_000.0;

/// The least-delayed sample of one bucket: local time and offset, µs.
#[derive(Debug, Clone, Copy)]
struct Point {
    local_us: i64,
    off_us: i64,
}

/// The fitted line: offset `a_us` at `t0_us` (local), slope `skew`.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Line {
    t0_us: i64,
    a_us: f64,
    skew: f64,
    /// Whether the skew was fitted (else it is taken as 0: too little history).
    rated: bool,
}

impl Line {
    fn at(&self, local_us: i64) -> f64 {
        self.a_us + self.skew * (local_us - self.t0_us) as f64
    }
}

/// Maps local monotonic microseconds to the autopilot's boot microseconds
/// (offset and rate; see the module's comment).
#[derive(Debug, Clone)]
pub struct BootClock {
    ring: [Point; BUCKETS],
    /// Points in the ring (≤ BUCKETS); the newest is at `head − 1`.
    len: usize,
    head: usize,
    /// The bucket being filled: its start and least-delayed sample so far.
    bucket_start_us: Option<i64>,
    current: Option<Point>,
    line: Option<Line>,
    /// The last fitted rate's skew, kept across a restarted fit.
    last_skew: Option<f64>,
    /// Buckets in a row above the line by more than [`STALL_US`].
    above_in_a_row: usize,
    /// Times the fit restarted because the autopilot's clock stepped.
    pub steps: u64,
}

impl Default for BootClock {
    fn default() -> Self {
        BootClock::new()
    }
}

impl BootClock {
    pub fn new() -> BootClock {
        BootClock {
            ring: [Point {
                local_us: 0,
                off_us: 0,
            }; BUCKETS],
            len: 0,
            head: 0,
            bucket_start_us: None,
            current: None,
            line: None,
            last_skew: None,
            above_in_a_row: 0,
            steps: 0,
        }
    }

    /// A sample stamped `boot_us` arrived at local time `local_us`.
    pub fn observe(&mut self, local_us: u64, boot_us: u64) {
        let (Ok(local), Ok(boot)) = (i64::try_from(local_us), i64::try_from(boot_us)) else {
            return; // not a time either clock can reach
        };
        let p = Point {
            local_us: local,
            off_us: local - boot,
        };
        let mut start = *self.bucket_start_us.get_or_insert(local);
        if local - start >= BUCKET_US as i64 {
            if let Some(done) = self.current.take() {
                self.push(done);
            }
            start = local;
            self.bucket_start_us = Some(start);
        }
        // Least delayed once the drift at the fitted rate is taken out: over
        // a bucket a 5 % rate difference moves the offset by 25 ms, far more
        // than the delays being compared.
        let skew = self.line.map_or(0.0, |l| l.skew);
        let detrended = |q: &Point| q.off_us as f64 - skew * (q.local_us - start) as f64;
        if self.current.is_none_or(|c| detrended(&p) < detrended(&c)) {
            self.current = Some(p);
        }
    }

    /// A finished bucket's minimum: into the ring, and refit.
    fn push(&mut self, p: Point) {
        // Only a fitted rate can tell a step from a fast clock's drift.
        let mut keep_newest = None;
        if let Some(l) = self.line.filter(|l| l.rated) {
            let residual = p.off_us as f64 - l.at(p.local_us);
            self.above_in_a_row = if residual > STALL_US {
                self.above_in_a_row + 1
            } else {
                0
            };
            if residual < -STEP_US {
                self.steps += 1;
                self.len = 0;
            } else if self.above_in_a_row >= PAUSE_BUCKETS {
                // The clock paused: the fit starts again from the buckets
                // after the pause (this one and the ones before it).
                self.steps += 1;
                keep_newest = Some(PAUSE_BUCKETS - 1);
                self.above_in_a_row = 0;
            }
        }
        if let Some(n) = keep_newest {
            self.len = self.len.min(n);
        }
        self.ring[self.head] = p;
        self.head = (self.head + 1) % BUCKETS;
        self.len = (self.len + 1).min(BUCKETS);
        self.line = self.fit();
        if let Some(l) = self.line.filter(|l| l.rated) {
            self.last_skew = Some(l.skew);
        }
    }

    fn points(&self) -> impl Iterator<Item = &Point> {
        (0..self.len).map(move |k| &self.ring[(self.head + BUCKETS - 1 - k) % BUCKETS])
    }

    /// Least squares over the ring, once more without the buckets far above
    /// the first line (stalls). With too short a history the rate is taken
    /// as equal (skew 0) and the offset is the lowest minimum.
    fn fit(&self) -> Option<Line> {
        let newest = self.points().next()?;
        let t0 = newest.local_us;
        let span = self
            .points()
            .map(|p| (t0 - p.local_us) as f64)
            .fold(0.0, f64::max);
        if self.len < 3 || span < MIN_RATE_SPAN_US {
            // Too short for a rate: the last one fitted, if any.
            let skew = self.last_skew.unwrap_or(0.0);
            let a = self
                .points()
                .map(|p| p.off_us as f64 - skew * (p.local_us - t0) as f64)
                .fold(f64::INFINITY, f64::min);
            return Some(Line {
                t0_us: t0,
                a_us: a,
                skew,
                rated: self.last_skew.is_some(),
            });
        }
        let mut line = Self::least_squares(self.points(), t0)?;
        self.lower_to_envelope(&mut line);
        let kept = self
            .points()
            .filter(|p| p.off_us as f64 - line.at(p.local_us) <= STALL_US);
        if let Some(refit) = Self::least_squares(kept, t0) {
            line = refit;
            self.lower_to_envelope(&mut line);
        }
        (MIN_RATE..=MAX_RATE)
            .contains(&(1.0 - line.skew))
            .then_some(line)
    }

    /// Move the line down onto the lowest bucket: a delay is never
    /// negative, so the least-delayed bucket is the nearest to the clock,
    /// and a stall of several buckets (all late) cannot lift the line.
    fn lower_to_envelope(&self, line: &mut Line) {
        let lowest = self
            .points()
            .map(|p| p.off_us as f64 - line.at(p.local_us))
            .fold(f64::INFINITY, f64::min);
        if lowest.is_finite() {
            line.a_us += lowest;
        }
    }

    fn least_squares<'a>(pts: impl Iterator<Item = &'a Point>, t0: i64) -> Option<Line> {
        let (mut n, mut sx, mut sy, mut sxx, mut sxy) = (0.0, 0.0, 0.0, 0.0, 0.0);
        // Offsets relative to the first point keep the sums well conditioned.
        let mut y0 = None;
        for p in pts {
            let x = (p.local_us - t0) as f64;
            let y = (p.off_us - *y0.get_or_insert(p.off_us)) as f64;
            n += 1.0;
            sx += x;
            sy += y;
            sxx += x * x;
            sxy += x * y;
        }
        let den = n * sxx - sx * sx;
        if n < 2.0 || den.abs() < 1e-9 {
            return None;
        }
        let skew = (n * sxy - sx * sy) / den;
        let a = (sy - skew * sx) / n + y0? as f64;
        Some(Line {
            t0_us: t0,
            a_us: a,
            skew,
            rated: true,
        })
    }

    /// Forget everything (autopilot reboot).
    pub fn reset(&mut self) {
        let steps = self.steps;
        *self = BootClock::new();
        self.steps = steps;
    }

    /// The offset `local − boot` at `local_us`: the fitted line, or the
    /// bucket being filled where its least-delayed sample lies below the
    /// line (carried forward at the fitted rate).
    fn offset_at(&self, local_us: i64) -> Option<f64> {
        let skew = self.line.map_or(0.0, |l| l.skew);
        let from_current = self
            .current
            .map(|c| c.off_us as f64 + skew * (local_us - c.local_us) as f64);
        match (self.line.map(|l| l.at(local_us)), from_current) {
            (Some(l), Some(c)) => Some(l.min(c)),
            (l, c) => l.or(c),
        }
    }

    /// The autopilot's boot time now, µs, once a sample has been seen.
    pub fn boot_now_us(&self, local_us: u64) -> Option<u64> {
        let local = i64::try_from(local_us).ok()?;
        let off = self.offset_at(local)?;
        Some((local as f64 - off).round().max(0.0) as u64)
    }

    /// The autopilot's clock rate against ours (boot seconds per local
    /// second), once a rate could be fitted.
    pub fn rate(&self) -> Option<f64> {
        self.line.filter(|l| l.rated).map(|l| 1.0 - l.skew)
    }
}

/// The answer to a TIMESYNC request, or `None` if `msg` is itself an answer.
pub fn answer(msg: &TIMESYNC_DATA, boot_now_us: u64) -> Option<TIMESYNC_DATA> {
    if msg.tc1 != 0 {
        return None;
    }
    Some(TIMESYNC_DATA {
        tc1: boot_now_us as i64 * 1000,
        ts1: msg.ts1,
        target_system: 0,
        target_component: 0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A deterministic delay in [0, max_us): a small LCG.
    fn jitter(k: u64, max_us: u64) -> u64 {
        (k.wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407)
            >> 33)
            % max_us
    }

    /// 200 Hz samples for `secs` from an autopilot whose clock runs at
    /// `rate` × ours, 1000 s behind it, each delayed 0.5–`max_delay` ms;
    /// returns the clock and the last local time.
    fn run(rate: f64, secs: f64, max_delay_us: u64) -> (BootClock, u64) {
        let mut c = BootClock::new();
        let n = (secs * 200.0) as u64;
        let mut local = 0;
        for k in 0..n {
            let boot = (k as f64 * 5000.0 * rate) as u64;
            let sent_local = 1_000_000_000 + k * 5000;
            local = sent_local + 500 + jitter(k, max_delay_us);
            c.observe(local, boot);
        }
        (c, local)
    }

    /// The boot time the autopilot's clock shows at local `t` (see `run`).
    fn true_boot(rate: f64, local: u64) -> f64 {
        (local as f64 - 1e9) * rate
    }

    #[test]
    fn minimum_delay_sample_sets_the_offset() {
        let mut c = BootClock::new();
        // Boot time 1000 s behind local; delays 3, 1, 7 ms.
        for (k, delay) in [3000u64, 1000, 7000].iter().enumerate() {
            let boot = 10_000 + k as u64 * 5000;
            c.observe(boot + 1_000_000_000 + delay, boot);
        }
        assert_eq!(c.boot_now_us(1_000_100_000), Some(100_000 - 1000));
        assert_eq!(c.rate(), None, "no rate from 10 ms of history");
    }

    #[test]
    fn follows_a_clock_that_runs_slow_or_fast() {
        for rate in [0.95, 0.999_95, 1.0, 1.25] {
            let (c, local) = run(rate, 20.0, 5000);
            let now = local + 3000;
            let err = c.boot_now_us(now).unwrap() as f64 - true_boot(rate, now);
            // The least delay is 0.5 ms: the mapping is that much late at most.
            assert!(
                (-1500.0..=0.0).contains(&err),
                "rate {rate}: error {err} µs"
            );
            let fitted = c.rate().unwrap();
            assert!((fitted - rate).abs() < 2e-4, "rate {rate}: fitted {fitted}");
        }
    }

    #[test]
    fn a_stalled_link_does_not_move_the_mapping() {
        let rate = 0.97;
        let mut c = BootClock::new();
        let mut local = 0;
        for k in 0..4000u64 {
            let boot = (k as f64 * 5000.0 * rate) as u64;
            // 1.2 s of every sample 150 ms late (a queue; fewer than
            // PAUSE_BUCKETS buckets, else it is the clock pausing), 10 s in.
            let stall = if (2000..2240).contains(&k) {
                150_000
            } else {
                0
            };
            local = 1_000_000_000 + k * 5000 + 500 + jitter(k, 3000) + stall;
            c.observe(local, boot);
            if k == 2239 {
                let err = c.boot_now_us(local).unwrap() as f64 - true_boot(rate, local);
                assert!(err > -3000.0, "in the stall: {err} µs");
            }
        }
        let err = c.boot_now_us(local).unwrap() as f64 - true_boot(rate, local);
        // Within a millisecond either way (the slope fitted without the stall).
        assert!((-1500.0..=1000.0).contains(&err), "{err} µs");
        assert_eq!(c.steps, 0);
    }

    #[test]
    fn a_clock_step_is_followed_at_once_and_restarts_the_fit() {
        let rate = 0.95;
        let mut c = BootClock::new();
        let mut local = 0;
        for k in 0..4000u64 {
            // 10 s in, the autopilot's clock jumps 2 s ahead.
            let jump = if k >= 2000 { 2_000_000.0 } else { 0.0 };
            let boot = (k as f64 * 5000.0 * rate + jump) as u64;
            local = 1_000_000_000 + k * 5000 + 500 + jitter(k, 3000);
            c.observe(local, boot);
            if k == 2001 {
                let err = c.boot_now_us(local).unwrap() as f64 - true_boot(rate, local) - jump;
                assert!(
                    err.abs() < 3500.0,
                    "just after the jump (one sample's delay): {err} µs"
                );
            }
        }
        let err = c.boot_now_us(local).unwrap() as f64 - true_boot(rate, local) - 2e6;
        assert!((-1500.0..=0.0).contains(&err), "{err} µs");
        assert_eq!(c.steps, 1);
        assert!((c.rate().unwrap() - rate).abs() < 5e-4);
    }

    /// PX4's lockstep SITL pauses its clock now and then: arrival − stamp
    /// jumps up 75–310 ms and stays. The mapping follows within two
    /// seconds of each pause, instead of running ahead for 8 s.
    #[test]
    fn a_paused_autopilot_clock_is_followed() {
        let rate = 0.985;
        let mut c = BootClock::new();
        let mut paused_us = 0u64;
        let mut worst_after = 0.0f64;
        for k in 0..12_000u64 {
            // Paused 100 ms every 12 s, 310 ms once.
            if k > 0 && k % 2400 == 0 {
                paused_us += if k == 7200 { 310_000 } else { 100_000 };
            }
            let local = 1_000_000_000 + k * 5000 + 500 + jitter(k, 3000);
            let boot = ((k * 5000) as f64 * rate) as u64 - (paused_us as f64 * rate) as u64;
            c.observe(local, boot);
            let since_pause = k % 2400;
            if k > 2400 && since_pause > 400 {
                let truth = (local as f64 - 1e9 - paused_us as f64) * rate;
                let err = c.boot_now_us(local).unwrap() as f64 - truth;
                worst_after = worst_after.max(err.abs());
            }
        }
        assert!(
            worst_after < 5000.0,
            "{worst_after} µs more than 2 s after a pause"
        );
        assert_eq!(c.steps, 4);
        assert!((c.rate().unwrap() - rate).abs() < 1e-3);
    }

    #[test]
    fn reset_forgets_the_mapping() {
        let (mut c, local) = run(0.95, 5.0, 1000);
        assert!(c.boot_now_us(local).is_some());
        c.reset();
        assert_eq!(c.boot_now_us(local), None);
        assert_eq!(c.rate(), None);
    }

    #[test]
    fn answers_requests_only() {
        let req = TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            target_system: 1,
            target_component: 1,
        };
        let a = answer(&req, 5).unwrap();
        assert_eq!((a.tc1, a.ts1), (5000, 42));
        assert!(answer(&a, 5).is_none());
    }
}
