//! Pacing and averaging of a sensor stream before it is fused: a rate limit
//! for pseudo-measurements, and windows that average a stream down to a
//! fusion rate.

/// Lets a pseudo-measurement through at most once per period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateLimit {
    period_us: u64,
    last_us: Option<u64>,
}

impl RateLimit {
    pub fn new(rate_hz: f64) -> RateLimit {
        RateLimit {
            period_us: (1e6 / rate_hz) as u64,
            last_us: None,
        }
    }

    /// True (and the period restarts) when a period has passed since the last `true`.
    pub fn ready(&mut self, time_us: u64) -> bool {
        if self
            .last_us
            .is_some_and(|t| time_us.saturating_sub(t) < self.period_us)
        {
            return false;
        }
        self.last_us = Some(time_us);
        true
    }

    pub fn clear(&mut self) {
        self.last_us = None;
    }
}

/// Averages a stream of samples down to a fusion rate (the magnetometer and
/// the barometer): each window's mean is fused once, valid at the mean of
/// its sample times.
///
/// A window closes with the sample after which the next one (expected one
/// sample interval `Δt` later) would end more than half an interval past the
/// period: `t − t_start + 1.5·Δt ≥ period`. So at 50 Hz a 10 Hz window holds
/// 5 samples (100 ms), a 25 Hz window 2, and a few ms of jitter do not turn
/// 5 into 6 (at `1.0·Δt` they would, half the time: 9 Hz). A stream slower
/// than the rate gives one-sample windows, fused as they come (a rule on
/// `t − t_start` alone held each one for the next, halving a 10 Hz stream);
/// so does the first sample, whose interval is not known yet.
///
/// A break in the stream — time going backwards, or a gap longer than the
/// period — closes the samples pending before it as a window of their own
/// (never averaged with one from after the break), and the sample after it
/// opens the next. A window holds at most [`MAX_WINDOW_SAMPLES`], so a clock
/// stuck on one time stamp does not stop the fusion.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SampleWindow<T> {
    period_us: u64,
    zero: T,
    sum: T,
    /// Sum of the sample times relative to the window start, µs.
    sum_dt_us: u64,
    count: u32,
    start_us: Option<u64>,
    last_us: Option<u64>,
}

/// The most samples one window averages (1 kHz into 10 Hz is 100).
pub const MAX_WINDOW_SAMPLES: u32 = 256;

/// The mean of one closed window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct WindowMean<T> {
    pub value: T,
    /// The mean of the sample times, µs.
    pub time_us: u64,
    pub count: u32,
}

impl<T> SampleWindow<T>
where
    T: Copy + std::ops::AddAssign + std::ops::Div<f64, Output = T>,
{
    /// `zero` is the additive identity of `T`.
    pub fn new(rate_hz: f64, zero: T) -> SampleWindow<T> {
        SampleWindow {
            period_us: (1e6 / rate_hz) as u64,
            zero,
            sum: zero,
            sum_dt_us: 0,
            count: 0,
            start_us: None,
            last_us: None,
        }
    }

    /// Add a sample; the mean of the window this sample closes (or, after a
    /// break in the stream, of the samples pending before it).
    pub fn push(&mut self, value: T, time_us: u64) -> Option<WindowMean<T>> {
        let previous = self.last_us.replace(time_us);
        let broken = previous.is_some_and(|t| time_us < t || time_us - t > self.period_us);
        if broken && self.count > 0 {
            let before = self.take_mean();
            self.add(value, time_us);
            return Some(before);
        }
        self.add(value, time_us);
        let close = match previous {
            None => true,
            Some(t) => {
                let interval_us = time_us.saturating_sub(t);
                let elapsed_us = time_us.saturating_sub(self.start_us.unwrap_or(time_us));
                elapsed_us.saturating_add(interval_us.saturating_add(interval_us / 2))
                    >= self.period_us
                    || self.count >= MAX_WINDOW_SAMPLES
            }
        };
        close.then(|| self.take_mean())
    }

    fn add(&mut self, value: T, time_us: u64) {
        let start = *self.start_us.get_or_insert(time_us);
        self.sum += value;
        self.sum_dt_us += time_us.saturating_sub(start);
        self.count += 1;
    }

    /// The mean of the pending samples (at least one); the window restarts.
    fn take_mean(&mut self) -> WindowMean<T> {
        let start = self.start_us.unwrap_or(0);
        let mean = WindowMean {
            value: self.sum / f64::from(self.count),
            time_us: start + self.sum_dt_us / u64::from(self.count),
            count: self.count,
        };
        self.restart();
        mean
    }

    /// Drop the samples collected (keeps the interval to the last one).
    pub fn restart(&mut self) {
        self.sum = self.zero;
        self.sum_dt_us = 0;
        self.count = 0;
        self.start_us = None;
    }

    /// Forget everything (a reset of the estimator).
    pub fn clear(&mut self) {
        self.restart();
        self.last_us = None;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The windows of a stream: (samples, mean time) of each closed one.
    fn windows_of(rate_hz: f64, times_us: impl Iterator<Item = u64>) -> Vec<(u32, u64)> {
        let mut w = SampleWindow::new(rate_hz, 0.0);
        times_us
            .filter_map(|t| w.push(1.0, t))
            .map(|m| (m.count, m.time_us))
            .collect()
    }

    fn windows(rate_hz: f64, stream_hz: f64, n: u64) -> Vec<(u32, u64)> {
        let dt_us = (1e6 / stream_hz) as u64;
        windows_of(rate_hz, (0..n).map(|i| 1_000_000 + i * dt_us))
    }

    #[test]
    fn a_50_hz_stream_is_averaged_to_the_fusion_rate() {
        // 10 Hz: after the first sample (a window of its own: no interval
        // known), 5 samples (20, 40, … 100 ms), valid at their mean, 60 ms.
        let w = windows(10.0, 50.0, 501);
        assert_eq!(w[0], (1, 1_000_000));
        assert!(w[1..].iter().all(|&(n, _)| n == 5), "{w:?}");
        assert_eq!(w.len(), 101);
        assert_eq!(w[1].1, 1_060_000);
        assert_eq!(w[2].1, 1_160_000);
        // 25 Hz: pairs.
        let w = windows(25.0, 50.0, 501);
        assert!(
            w[1..].iter().all(|&(n, _)| n == 2) && w.len() == 251,
            "{w:?}"
        );
    }

    #[test]
    fn jitter_does_not_lower_the_fusion_rate() {
        // 50 Hz with ±3 ms of random jitter, 100 s: still 10 windows a
        // second, of 4–6 samples (closing at `1.0·Δt` past the period gives
        // 6-sample windows almost half the time: 912 windows; at `2.0·Δt`,
        // 4-sample ones: 1118).
        let mut x: u64 = 12345;
        let times = (0..5000u64).map(move |i| {
            x = x
                .wrapping_mul(6_364_136_223_846_793_005)
                .wrapping_add(1_442_695_040_888_963_407);
            let jitter_ms = ((x >> 33) % 7) as i64 - 3;
            (1_000_000 + i as i64 * 20_000 + jitter_ms * 1000) as u64
        });
        let w = windows_of(10.0, times);
        assert!((985..=1015).contains(&w.len()), "{} windows", w.len());
        assert!(w[1..].iter().all(|&(n, _)| (4..=6).contains(&n)), "{w:?}");
    }

    #[test]
    fn a_stream_slower_than_the_rate_is_fused_sample_by_sample() {
        // 10 Hz at a 25 Hz or a 10 Hz fusion rate: one sample per window,
        // none held back (the old rule on the window's span alone fused
        // pairs: 5 Hz).
        for rate in [25.0, 10.0] {
            let w = windows(rate, 10.0, 100);
            assert!(w.iter().all(|&(n, _)| n == 1) && w.len() == 100, "{w:?}");
            assert_eq!(w[7].1, 1_700_000);
        }
    }

    #[test]
    fn a_gap_closes_the_pending_samples_without_the_one_after_it() {
        let mut w = SampleWindow::new(10.0, 0.0);
        assert!(w.push(1.0, 1_000_000).is_some());
        assert!(w.push(2.0, 1_020_000).is_none());
        assert!(w.push(4.0, 1_040_000).is_none());
        // 10 s later: the two pending samples are a window of their own.
        let m = w.push(100.0, 11_040_000).unwrap();
        assert_eq!((m.value, m.count, m.time_us), (3.0, 2, 1_030_000));
        // The sample after the gap opens the next window.
        assert!(w.push(102.0, 11_060_000).is_none());
        assert!(w.push(104.0, 11_080_000).is_none());
        assert!(w.push(106.0, 11_100_000).is_none());
        let m = w.push(108.0, 11_120_000).unwrap();
        assert_eq!((m.value, m.count, m.time_us), (104.0, 5, 11_080_000));
    }

    #[test]
    fn time_going_backwards_closes_the_pending_samples() {
        let mut w = SampleWindow::new(25.0, 0.0);
        assert!(w.push(1.0, 1_000_000).is_some());
        assert!(w.push(3.0, 1_010_000).is_none());
        let m = w.push(5.0, 900_000).unwrap();
        assert_eq!((m.value, m.count, m.time_us), (3.0, 1, 1_010_000));
        // From the new time on, windows as usual.
        let m = w.push(7.0, 920_000).unwrap();
        assert_eq!((m.value, m.count, m.time_us), (6.0, 2, 910_000));
        w.clear();
        let m = w.push(9.0, 5_000_000).unwrap();
        assert_eq!(
            m.count, 1,
            "cleared: the first sample is a window of its own"
        );
    }

    #[test]
    fn a_clock_stuck_on_one_time_stamp_does_not_stop_the_fusion() {
        let mut w = SampleWindow::new(10.0, 0.0);
        let n = (0..1000)
            .filter(|_| w.push(1.0, 7_000_000).is_some_and(|m| m.value == 1.0))
            .count();
        // The first sample alone, then one window per MAX_WINDOW_SAMPLES.
        assert_eq!(n, 1 + 999 / MAX_WINDOW_SAMPLES as usize);
        // Near the end of the clock's range nothing overflows.
        let mut w = SampleWindow::new(10.0, 0.0);
        for t in [u64::MAX - 30_000, u64::MAX - 10_000, u64::MAX] {
            let _ = w.push(1.0, t);
        }
    }
}
