//! The IMU's sample rate: the median of the last intervals integrated (a
//! dropout or two leaves it where it is, as it would not a mean), and whether
//! it is too slow for a strapdown integration.

/// Below this IMU rate the strapdown integration misses the motion between
/// samples (a 25 Hz stream of a vehicle turning at 1 rad/s moves 2.3°
/// between samples), Hz.
pub const MIN_IMU_RATE_HZ: f64 = 25.0;
/// Intervals kept for the median (a power of two: the ring's index is a mask).
const RING: usize = 64;
/// Judged once this many intervals spanning at least this long were seen.
const MIN_SPAN_S: f64 = 10.0;

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ImuRate {
    /// The last `RING` intervals, s (the oldest overwritten).
    ring: [f64; RING],
    /// Intervals seen, and their total, s.
    intervals: u64,
    span_s: f64,
}

impl Default for ImuRate {
    fn default() -> ImuRate {
        ImuRate {
            ring: [0.0; RING],
            intervals: 0,
            span_s: 0.0,
        }
    }
}

impl ImuRate {
    /// Count an integrated interval; warn once (`warned`) when the stream
    /// proves too slow for a strapdown integration (judged once per 64
    /// intervals).
    pub fn push_and_warn_if_slow(&mut self, dt_s: f64, warned: &mut bool) {
        self.push(dt_s);
        if !*warned && self.ring_completed() && self.too_slow() {
            *warned = true;
            tracing::warn!(
                "IMU samples arrive at {:.1} Hz (median interval), below {MIN_IMU_RATE_HZ} Hz: the \
                 motion between samples is not integrated, so attitude and velocity will be poor \
                 and their σ optimistic; stream the IMU at ≥ 50 Hz (PX4: HIGHRES_IMU, ArduPilot: \
                 SRn_RAW_SENS or `output.request_streams`)",
                self.median_rate_hz().unwrap_or(0.0)
            );
        }
    }

    /// One integrated interval, s (no allocation, no sort: this runs per sample).
    pub fn push(&mut self, dt_s: f64) {
        self.ring[self.intervals as usize & (RING - 1)] = dt_s;
        self.intervals += 1;
        self.span_s += dt_s;
    }

    /// Whether enough intervals were seen to judge the rate, and the newest
    /// one completes a ring of them: the rate is judged once per ring.
    pub fn ring_completed(&self) -> bool {
        self.enough() && (self.intervals as usize).is_multiple_of(RING)
    }

    fn enough(&self) -> bool {
        self.intervals >= RING as u64 && self.span_s >= MIN_SPAN_S
    }

    /// 1 / the median of the last (up to 64) intervals, Hz.
    pub fn median_rate_hz(&self) -> Option<f64> {
        let k = (self.intervals as usize).min(RING);
        if k == 0 {
            return None;
        }
        let mut v = self.ring;
        let (_, median, _) = v[..k].select_nth_unstable_by(k / 2, f64::total_cmp);
        (*median > 0.0).then(|| 1.0 / *median)
    }

    /// Known to be below [`MIN_IMU_RATE_HZ`] (over 64 intervals and 10 s).
    pub fn too_slow(&self) -> bool {
        self.enough() && self.median_rate_hz().is_some_and(|r| r < MIN_IMU_RATE_HZ)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn stream(hz: f64, seconds: f64, dropouts_s: &[f64]) -> ImuRate {
        let mut r = ImuRate::default();
        for d in dropouts_s {
            r.push(*d);
        }
        for _ in 0..(hz * seconds) as usize {
            r.push(1.0 / hz);
        }
        r
    }

    #[test]
    fn the_rate_is_the_median_and_dropouts_do_not_make_a_stream_slow() {
        let fast = stream(50.0, 12.0, &[0.9, 0.9]);
        assert!((fast.median_rate_hz().unwrap() - 50.0).abs() < 1e-9);
        assert!(!fast.too_slow());
        // Dropouts among the last 64 intervals leave the median.
        let mut r = stream(50.0, 12.0, &[]);
        for _ in 0..10 {
            r.push(0.9);
        }
        assert!((r.median_rate_hz().unwrap() - 50.0).abs() < 1e-9);
        assert!(!r.too_slow());
        let slow = stream(10.0, 12.0, &[]);
        assert!((slow.median_rate_hz().unwrap() - 10.0).abs() < 1e-9);
        assert!(slow.too_slow());
        // Not judged on too little: 5 s of 10 Hz, or 64 intervals in 1.3 s.
        assert!(!stream(10.0, 5.0, &[]).too_slow());
        assert!(!stream(50.0, 1.3, &[]).too_slow());
        assert_eq!(ImuRate::default().median_rate_hz(), None);
    }
}
