//! What an analysis is asked (options and the record-length limits), what
//! it refuses with, and what it returns.

use crate::allan::fit::ChannelFit;
use crate::allan::intake::{MotionLimits, TimingStats};
use crate::allan::oadev::AdevPoint;
use crate::allan::sensor::AllanSensor;

/// Options of an analysis (what `mavnav allan` flags set).
#[derive(Debug, Clone, PartialEq)]
pub struct AllanOptions {
    pub sensor: AllanSensor,
    /// Sample rate, Hz; `None` = the median interval of the first samples.
    pub rate_hz: Option<f64>,
    /// Largest τ to compute, s. `None` = up to [`DEFAULT_MAX_TAU_S`] or what
    /// the record supports; `Some` = the user asked for it: a record too short
    /// for it is refused. Memory: 16 bytes × channels × rate × τ_max.
    pub max_tau_s: Option<f64>,
    /// Gaps of up to this many missing samples are filled by linear
    /// interpolation; longer ones split the record into segments.
    pub max_fill_samples: u32,
    /// Static-check thresholds.
    pub motion: MotionLimits,
    /// Skip the static check (for a sensor on a turntable or known-static rig
    /// with a noisy environment).
    pub skip_motion_check: bool,
}

impl Default for AllanOptions {
    fn default() -> AllanOptions {
        AllanOptions {
            sensor: AllanSensor::Imu,
            rate_hz: None,
            max_tau_s: None,
            max_fill_samples: 5,
            motion: MotionLimits::default(),
            skip_motion_check: false,
        }
    }
}

/// τ_max when none is asked for, s.
pub const DEFAULT_MAX_TAU_S: f64 = 2000.0;
/// A τ is reported only when the record spans at least this many τ
/// (≈ 4 independent differences: about ±35 % on that point).
pub const MIN_SPANS_PER_TAU: f64 = 5.0;
/// Without an explicit τ_max the record must still reach τ = 10 s, where the
/// bias instability starts to show: at least 5 × 10 s.
pub const MIN_TAU_REACHED_S: f64 = 10.0;

/// Refusals, each saying what to do.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum AllanError {
    #[error(
        "no {sensor} samples in the input (check the stream carries them, or pick another --sensor)"
    )]
    NoSamples { sensor: &'static str },
    #[error("cannot tell the {sensor} sample rate: {why} (pass the rate explicitly)")]
    Rate { sensor: &'static str, why: String },
    #[error(
        "the vehicle moved {at_s:.1} s into the record (boot time {boot_s:.3} s): {reason}; \
         record again without touching it, trim the record to before that point, or raise the limit"
    )]
    Moved {
        at_s: f64,
        boot_s: f64,
        reason: String,
    },
    #[error(
        "record too short: {duration_s:.1} s of {sensor} data, τ = {tau_s} s needs at least {needed_s:.0} s \
         ({spans} × τ); record longer{hint}"
    )]
    TooShort {
        sensor: &'static str,
        duration_s: f64,
        tau_s: f64,
        needed_s: f64,
        spans: f64,
        hint: String,
    },
}

/// The result of an analysis.
#[derive(Debug, Clone, PartialEq)]
pub struct AllanReport {
    pub sensor: AllanSensor,
    pub rate_hz: f64,
    pub tau0_s: f64,
    /// Record duration covered by samples, s.
    pub duration_s: f64,
    pub timing: TimingStats,
    /// The curve: τ, terms, one ADEV per channel.
    pub curve: Vec<AdevPoint>,
    /// Fit per channel (channel order of [`AllanSensor::groups`]); `None` when
    /// the curve has fewer than 3 usable octaves.
    pub fits: Vec<Option<ChannelFit>>,
    /// Phase ring size at the end, bytes.
    pub memory_bytes: usize,
}

impl AllanReport {
    /// Fit of `group`/`axis`, e.g. `("gyro", "z")`.
    pub fn fit(&self, group: &str, axis: &str) -> Option<&ChannelFit> {
        let mut i = 0;
        for g in self.sensor.groups() {
            for a in g.axes {
                if g.name == group && *a == axis {
                    return self.fits.get(i)?.as_ref();
                }
                i += 1;
            }
        }
        None
    }
}
