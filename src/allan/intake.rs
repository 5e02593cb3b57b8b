//! What happens to a sample before it reaches the Allan estimator: the
//! sampling clock (duplicates, time going backwards, jitter, gaps — counted
//! and reported) and the "is it really static?" check (motion windows).

/// Sampling-time bookkeeping, reported with the result.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct TimingStats {
    /// Samples accepted (excluding filled ones).
    pub samples: u64,
    /// Samples skipped because their time did not advance (duplicate or
    /// slightly backwards).
    pub not_advancing: u64,
    /// Backward jumps of more than [`REBOOT_JUMP_US`]: an autopilot reboot;
    /// the record continues in a new segment.
    pub reboots: u64,
    /// Samples whose interval differed from τ0 by more than 25 % without being a gap.
    pub irregular: u64,
    /// Gaps (one or more missing samples).
    pub gaps: u64,
    /// Missing samples filled by linear interpolation (gaps up to the fill limit).
    pub filled_samples: u64,
    /// Gaps too long to fill: the estimator started a new segment there.
    pub segment_breaks: u64,
    /// Longest gap, s, and where it started (s since the first sample).
    pub largest_gap_s: f64,
    pub largest_gap_at_s: f64,
    /// Boot time of the first and last accepted sample, µs.
    pub first_time_us: u64,
    pub last_time_us: u64,
}

/// A backward time jump larger than this (µs) is a reboot, not a stray sample.
pub const REBOOT_JUMP_US: u64 = 1_000_000;

/// What to do with a sample, given its time.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Step {
    /// The first sample, or the next one on time.
    Next,
    /// `n` samples are missing before this one: fill them.
    Fill(u32),
    /// Too many missing: break the segment, then take this sample.
    Break,
    /// Time did not advance: skip it.
    Skip,
}

/// Classifies sample times against the nominal period.
#[derive(Debug, Clone)]
pub struct SampleClock {
    tau0_us: f64,
    max_fill: u32,
    last_us: Option<u64>,
    pub stats: TimingStats,
}

impl SampleClock {
    pub fn new(rate_hz: f64, max_fill: u32) -> SampleClock {
        SampleClock {
            tau0_us: 1e6 / rate_hz,
            max_fill,
            last_us: None,
            stats: TimingStats::default(),
        }
    }

    /// Classify the sample at `t_us` and account for it.
    pub fn step(&mut self, t_us: u64) -> Step {
        let Some(last) = self.last_us else {
            self.last_us = Some(t_us);
            self.stats.first_time_us = t_us;
            self.stats.last_time_us = t_us;
            self.stats.samples = 1;
            return Step::Next;
        };
        if t_us + REBOOT_JUMP_US < last {
            // Boot clock restarted: keep going, but no term may span it.
            self.stats.reboots += 1;
            self.stats.segment_breaks += 1;
            self.last_us = Some(t_us);
            self.stats.last_time_us = t_us;
            self.stats.samples += 1;
            return Step::Break;
        }
        if t_us <= last {
            self.stats.not_advancing += 1;
            return Step::Skip;
        }
        let dt = (t_us - last) as f64;
        self.last_us = Some(t_us);
        self.stats.last_time_us = t_us;
        self.stats.samples += 1;
        // Periods elapsed; 1 = on time. Rounding tolerates jitter up to ±½ τ0.
        let periods = (dt / self.tau0_us).round().max(1.0);
        if (dt - self.tau0_us * periods).abs() > 0.25 * self.tau0_us || dt < 0.5 * self.tau0_us {
            self.stats.irregular += 1;
        }
        if periods < 1.5 {
            return Step::Next;
        }
        let missing = (periods - 1.0).min(u32::MAX as f64) as u32;
        self.stats.gaps += 1;
        let gap_s = dt * 1e-6;
        if gap_s > self.stats.largest_gap_s {
            self.stats.largest_gap_s = gap_s;
            self.stats.largest_gap_at_s = (last - self.stats.first_time_us) as f64 * 1e-6;
        }
        if missing <= self.max_fill {
            self.stats.filled_samples += missing as u64;
            Step::Fill(missing)
        } else {
            self.stats.segment_breaks += 1;
            Step::Break
        }
    }
}

/// Thresholds of the static check, applied per window.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct MotionLimits {
    /// Window length, s.
    pub window_s: f64,
    /// Largest standard deviation of |accel| inside a window, m/s² (vibration, handling).
    pub accel_norm_std_mps2: f64,
    /// Largest standard deviation of |gyro| inside a window, rad/s.
    pub gyro_norm_std_radps: f64,
    /// Largest change of the window-mean accel vector from the first window, m/s²
    /// (0.5 m/s² ≈ 3° of tilt: the vehicle was moved or re-placed).
    pub accel_shift_mps2: f64,
    /// Largest change of the window-mean gyro vector from the first window, rad/s.
    pub gyro_shift_radps: f64,
    /// Largest change of the window-mean magnetic field from the first window, gauss.
    pub mag_shift_gauss: f64,
}

impl Default for MotionLimits {
    fn default() -> MotionLimits {
        MotionLimits {
            window_s: 1.0,
            accel_norm_std_mps2: 0.3,
            gyro_norm_std_radps: 0.05,
            accel_shift_mps2: 0.5,
            gyro_shift_radps: 0.05,
            mag_shift_gauss: 0.05,
        }
    }
}

/// Where and why the record stopped being static.
#[derive(Debug, Clone, PartialEq)]
pub struct MotionEvent {
    /// Start of the offending window, s since the first sample.
    pub at_s: f64,
    /// Same, boot time, s.
    pub boot_s: f64,
    /// What exceeded which limit, in words.
    pub reason: String,
}

/// Which statistics the detector checks for the sensor at hand.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MotionCheck {
    /// gyro in channels 0..3, accel in 3..6.
    Imu,
    /// field in channels 0..3.
    Mag,
    /// No static check (barometric pressure follows the weather).
    None,
}

/// Window statistics for the static check. Allocation-free per sample.
#[derive(Debug, Clone)]
pub struct MotionDetector {
    check: MotionCheck,
    limits: MotionLimits,
    window_len: u64,
    n: u64,
    window_start_us: u64,
    first_time_us: Option<u64>,
    // Σ|v| and Σ|v|² of the two vector groups, Σ of the vectors.
    norm_sum: [f64; 2],
    norm_sq: [f64; 2],
    vec_sum: [[f64; 3]; 2],
    reference: Option<[[f64; 3]; 2]>,
}

impl MotionDetector {
    pub fn new(check: MotionCheck, limits: MotionLimits, rate_hz: f64) -> MotionDetector {
        MotionDetector {
            check,
            limits,
            window_len: (limits.window_s * rate_hz).round().max(2.0) as u64,
            n: 0,
            window_start_us: 0,
            first_time_us: None,
            norm_sum: [0.0; 2],
            norm_sq: [0.0; 2],
            vec_sum: [[0.0; 3]; 2],
            reference: None,
        }
    }

    /// Feed one sample (channel layout as [`MotionCheck`]); returns the first
    /// motion found, at the end of the window that shows it.
    pub fn push(&mut self, t_us: u64, ch: &[f64]) -> Option<MotionEvent> {
        if self.check == MotionCheck::None {
            return None;
        }
        if self.first_time_us.is_none() {
            self.first_time_us = Some(t_us);
        }
        if self.n == 0 {
            self.window_start_us = t_us;
        }
        let groups = if self.check == MotionCheck::Imu { 2 } else { 1 };
        for g in 0..groups {
            let v = [ch[3 * g], ch[3 * g + 1], ch[3 * g + 2]];
            let norm = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            self.norm_sum[g] += norm;
            self.norm_sq[g] += norm * norm;
            for (acc, vi) in self.vec_sum[g].iter_mut().zip(v) {
                *acc += vi;
            }
        }
        self.n += 1;
        if self.n < self.window_len {
            return None;
        }
        let event = self.close_window();
        self.n = 0;
        self.norm_sum = [0.0; 2];
        self.norm_sq = [0.0; 2];
        self.vec_sum = [[0.0; 3]; 2];
        event
    }

    fn close_window(&mut self) -> Option<MotionEvent> {
        let n = self.n as f64;
        let mean: [[f64; 3]; 2] =
            std::array::from_fn(|g| std::array::from_fn(|i| self.vec_sum[g][i] / n));
        let std: [f64; 2] = std::array::from_fn(|g| {
            let m = self.norm_sum[g] / n;
            (self.norm_sq[g] / n - m * m).max(0.0).sqrt()
        });
        let reference = *self.reference.get_or_insert(mean);
        let shift: [f64; 2] = std::array::from_fn(|g| {
            (0..3)
                .map(|i| (mean[g][i] - reference[g][i]).powi(2))
                .sum::<f64>()
                .sqrt()
        });
        let l = &self.limits;
        let reason = match self.check {
            MotionCheck::Imu => {
                if std[0] > l.gyro_norm_std_radps {
                    Some(format!("gyro norm std {:.4} rad/s > limit {} rad/s", std[0], l.gyro_norm_std_radps))
                } else if std[1] > l.accel_norm_std_mps2 {
                    Some(format!("accel norm std {:.4} m/s² > limit {} m/s²", std[1], l.accel_norm_std_mps2))
                } else if shift[0] > l.gyro_shift_radps {
                    Some(format!(
                        "mean gyro moved {:.4} rad/s from the first window > limit {} rad/s (the vehicle rotated)",
                        shift[0], l.gyro_shift_radps
                    ))
                } else if shift[1] > l.accel_shift_mps2 {
                    Some(format!(
                        "mean accel moved {:.4} m/s² from the first window > limit {} m/s² (the vehicle was tilted or moved)",
                        shift[1], l.accel_shift_mps2
                    ))
                } else {
                    None
                }
            }
            MotionCheck::Mag => (shift[0] > l.mag_shift_gauss).then(|| {
                format!(
                    "mean field moved {:.4} gauss from the first window > limit {} gauss (the vehicle rotated, or a magnetic object moved nearby)",
                    shift[0], l.mag_shift_gauss
                )
            }),
            MotionCheck::None => None,
        }?;
        let first = self.first_time_us.unwrap_or(self.window_start_us);
        Some(MotionEvent {
            at_s: (self.window_start_us - first) as f64 * 1e-6,
            boot_s: self.window_start_us as f64 * 1e-6,
            reason,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clock_counts_gaps_fills_and_breaks() {
        let mut c = SampleClock::new(100.0, 3);
        assert_eq!(c.step(1_000_000), Step::Next);
        assert_eq!(c.step(1_010_000), Step::Next);
        assert_eq!(c.step(1_010_000), Step::Skip);
        assert_eq!(c.step(1_040_000), Step::Fill(2));
        assert_eq!(c.step(1_140_000), Step::Break);
        assert_eq!(c.step(1_151_000), Step::Next);
        let s = &c.stats;
        assert_eq!(
            (
                s.samples,
                s.not_advancing,
                s.gaps,
                s.filled_samples,
                s.segment_breaks
            ),
            (5, 1, 2, 2, 1)
        );
        assert!((s.largest_gap_s - 0.1).abs() < 1e-12);
        assert!((s.largest_gap_at_s - 0.04).abs() < 1e-12);
    }

    #[test]
    fn a_reboot_starts_a_new_segment_instead_of_dropping_the_rest() {
        let mut c = SampleClock::new(100.0, 3);
        c.step(50_000_000);
        c.step(50_010_000);
        assert_eq!(c.step(2_000), Step::Break);
        assert_eq!(c.step(12_000), Step::Next);
        assert_eq!(
            (c.stats.reboots, c.stats.segment_breaks, c.stats.samples),
            (1, 1, 4)
        );
    }

    #[test]
    fn clock_flags_jitter_without_calling_it_a_gap() {
        let mut c = SampleClock::new(100.0, 3);
        c.step(0);
        assert_eq!(c.step(13_500), Step::Next);
        assert_eq!(c.stats.irregular, 1);
        assert_eq!(c.stats.gaps, 0);
    }

    #[test]
    fn a_tilt_after_a_minute_is_found_with_its_time() {
        let mut d = MotionDetector::new(MotionCheck::Imu, MotionLimits::default(), 100.0);
        let mut found = None;
        for i in 0..20_000u64 {
            let tilt = if i >= 6_000 { 1.0 } else { 0.0 };
            let ch = [0.001, 0.0, 0.0, tilt, 0.0, -9.8];
            if let Some(e) = d.push(5_000_000 + i * 10_000, &ch) {
                found = Some(e);
                break;
            }
        }
        let e = found.expect("tilt detected");
        assert!((e.at_s - 60.0).abs() < 1e-9, "{e:?}");
        assert!((e.boot_s - 65.0).abs() < 1e-9);
        assert!(e.reason.contains("accel"), "{}", e.reason);
    }
}
