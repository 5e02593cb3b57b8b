//! What the estimator counts (for summaries and the status line), and why
//! it resets.

use super::imu_rate::ImuRate;
use super::rest::RestVeto;

/// Counters of what the estimator saw and did (for summaries).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EstimatorCounters {
    pub imu_samples: u64,
    pub imu_nonpositive_dt: u64,
    pub imu_gaps: u64,
    pub nonfinite_inputs: u64,
    pub resets: u64,
    /// Steps of `reset_counter`: every reset or jump of the estimate an
    /// ODOMETRY consumer sees (full resets, GPS and baro-height resets, the
    /// origin set or moved).
    pub jumps: u64,
    pub estimates: u64,
    /// Local-origin moves on long flights (`filter.reanchor_distance_m`).
    pub reanchors: u64,
    /// Local-origin moves to the autopilot's (`filter.follow_autopilot_origin`).
    pub autopilot_origin_moves: u64,
    /// The rate of the IMU samples integrated (gaps over 1 s and
    /// non-increasing stamps excluded).
    pub imu_rate: ImuRate,
    /// IMU time treated as rest (alignment, zero-velocity, zero-rate and
    /// tilt updates), µs.
    pub rest_us: u64,
    /// IMU time the rest test found quiet but a veto overruled, µs, per
    /// [`RestVeto::ALL`].
    pub rest_vetoed_us: [u64; RestVeto::COUNT],
}

impl EstimatorCounters {
    /// Seconds treated as rest.
    pub fn rest_s(&self) -> f64 {
        self.rest_us as f64 * 1e-6
    }
}

/// Why the estimator was reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResetReason {
    AutopilotReboot,
    ImuGap,
    NonFinite,
    Requested,
}

impl ResetReason {
    pub fn describe(self) -> &'static str {
        match self {
            ResetReason::AutopilotReboot => "autopilot reboot (boot time jumped backwards)",
            ResetReason::ImuGap => "IMU gap longer than 1 s",
            ResetReason::NonFinite => "non-finite state or covariance (guarded)",
            ResetReason::Requested => "requested",
        }
    }
}

#[cfg(test)]
mod tests {
    use crate::estimator::aid::jacobian_check::imu_at_rest;
    use crate::estimator::state::{BG, N};
    use crate::estimator::{Estimator, ResetReason};
    use crate::sample::{BaroSample, Sample};

    #[test]
    fn a_negative_variance_resets_the_estimator_with_its_reason() {
        let opts = crate::config::Config::embedded_default().estimator_options();
        let mut est = Estimator::new(&opts);
        est.process(&imu_at_rest(1_000_000));
        est.process(&imu_at_rest(1_005_000));
        assert_eq!(est.counters.resets, 0);
        // Finite, but not a variance: P has lost its structure. (The guard
        // runs after every sample; an IMU sample while waiting returns
        // before the filter runs, so a barometer sample brings it here.)
        est.filter.p_mut()[(BG, BG)] = -1e-12;
        est.process(&Sample::Baro(BaroSample {
            time_us: 1_010_000,
            pressure_pa: 95_000.0,
            temperature_c: None,
        }));
        assert_eq!(est.counters.resets, 1);
        assert_eq!(est.last_reset(), Some(ResetReason::NonFinite));
        assert!((0..N).all(|i| est.filter.variance(i) >= 0.0));
    }
}
