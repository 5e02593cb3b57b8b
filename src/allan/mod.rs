//! Noise identification from a static recording: the overlapping Allan
//! deviation per axis, streamed in bounded memory ([`oadev`]), the static and
//! sampling checks ([`intake`]), the fit of white noise, bias instability and
//! rate random walk ([`fit`]) and the writers — CSV, SVG plot, `[imu]` config
//! section, JSON ([`report`], [`plot`]). Method and recording how-to:
//! `docs/allan.md`.
//!
//! Entry points (in `analyzer`): [`run_allan`] over any iterator of samples
//! (the decoder's output), or [`AllanAnalyzer`] to push samples one by one.
//! This file holds the shared vocabulary: sensors, options, errors, report.
//!
//! Why not the `allan` crate (0.4): it computes the overlapping estimator
//! correctly and streams (it is our cross-check in the tests), but it has no
//! octave spacing (one `SingleTau` instance per octave means one ring buffer
//! and one integrator per octave and channel, ~2× the memory), it does not
//! expose the number of terms behind each point (which the fit's degrees of
//! freedom need), and its phase accumulator runs on the raw values (gravity
//! on an accelerometer axis costs digits over hours).

mod analyzer;
pub mod fit;
pub mod from_tlog;
pub mod intake;
pub mod oadev;
pub mod plot;
pub mod report;

use crate::sample::{Sample, SensorKind};
pub use analyzer::{AllanAnalyzer, run_allan};
pub use fit::{ChannelFit, Term};
pub use intake::{MotionEvent, MotionLimits, TimingStats};
pub use oadev::{AdevPoint, OverlappingAdev};

/// Which sensor to analyse.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum AllanSensor {
    /// Gyroscope and accelerometer (6 channels).
    #[default]
    Imu,
    /// Barometric pressure (1 channel, Pa).
    Baro,
    /// Magnetometer (3 channels, gauss).
    Mag,
}

impl AllanSensor {
    /// The sample kind it reads.
    pub fn kind(self) -> SensorKind {
        match self {
            AllanSensor::Imu => SensorKind::Imu,
            AllanSensor::Baro => SensorKind::Baro,
            AllanSensor::Mag => SensorKind::Mag,
        }
    }

    /// Channel groups: name, unit (as in CSV column suffixes), axis names.
    pub fn groups(self) -> &'static [Group] {
        match self {
            AllanSensor::Imu => &[
                Group {
                    name: "gyro",
                    unit: "rad/s",
                    suffix: "radps",
                    axes: &["x", "y", "z"],
                },
                Group {
                    name: "accel",
                    unit: "m/s²",
                    suffix: "mps2",
                    axes: &["x", "y", "z"],
                },
            ],
            AllanSensor::Mag => &[Group {
                name: "mag",
                unit: "gauss",
                suffix: "gauss",
                axes: &["x", "y", "z"],
            }],
            AllanSensor::Baro => &[Group {
                name: "baro",
                unit: "Pa",
                suffix: "pa",
                axes: &["pressure"],
            }],
        }
    }

    /// Number of channels.
    pub fn channels(self) -> usize {
        self.groups().iter().map(|g| g.axes.len()).sum()
    }

    /// The channel values of a sample of this sensor, or `None` for other kinds.
    pub(crate) fn channels_of(self, s: &Sample, out: &mut [f64; 6]) -> Option<u64> {
        match (self, s) {
            (AllanSensor::Imu, Sample::Imu(i)) => {
                out[..3].copy_from_slice(i.gyro_radps.as_slice());
                out[3..6].copy_from_slice(i.accel_mps2.as_slice());
                Some(i.time_us)
            }
            (AllanSensor::Mag, Sample::Mag(m)) => {
                out[..3].copy_from_slice(m.field_gauss.as_slice());
                Some(m.time_us)
            }
            (AllanSensor::Baro, Sample::Baro(b)) => {
                out[0] = b.pressure_pa;
                Some(b.time_us)
            }
            _ => None,
        }
    }

    pub(crate) fn motion_check(self) -> intake::MotionCheck {
        match self {
            AllanSensor::Imu => intake::MotionCheck::Imu,
            AllanSensor::Mag => intake::MotionCheck::Mag,
            AllanSensor::Baro => intake::MotionCheck::None,
        }
    }
}

/// A group of channels reported together (`gyro`, `accel`, …).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Group {
    pub name: &'static str,
    pub unit: &'static str,
    /// Unit as an identifier, for CSV column names (`gyro_x_radps`).
    pub suffix: &'static str,
    pub axes: &'static [&'static str],
}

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
