//! Noise identification from a static recording: the overlapping Allan
//! deviation per axis, streamed in bounded memory ([`oadev`]), the static and
//! sampling checks ([`intake`]), the fit of white noise, bias instability and
//! rate random walk ([`fit`]) and the writers — CSV, SVG plot, `[imu]` config
//! section, JSON ([`report`], [`plot`]). Method and recording how-to:
//! `docs/allan.md`.
//!
//! Entry points: [`run_allan`] over any iterator of samples (the decoder's
//! output), or [`AllanAnalyzer`] to push samples one by one.
//!
//! Why not the `allan` crate (0.4): it computes the overlapping estimator
//! correctly and streams (it is our cross-check in the tests), but it has no
//! octave spacing (one `SingleTau` instance per octave means one ring buffer
//! and one integrator per octave and channel, ~2× the memory), it does not
//! expose the number of terms behind each point (which the fit's degrees of
//! freedom need), and its phase accumulator runs on the raw values (gravity
//! on an accelerometer axis costs digits over hours).

pub mod fit;
pub mod intake;
pub mod oadev;
pub mod plot;
pub mod report;

use crate::sample::{Sample, SensorKind};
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
    fn channels_of(self, s: &Sample, out: &mut [f64; 6]) -> Option<u64> {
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

    fn motion_check(self) -> intake::MotionCheck {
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
/// Samples used to estimate the rate when it is not given.
const RATE_PROBE: usize = 257;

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

/// Streams samples of one sensor into the estimator: timing checks, gap
/// filling, static check. Per sample: no allocation (the phase ring doubles a
/// few times early in the record, then stays).
#[derive(Debug, Clone)]
pub struct AllanAnalyzer {
    opts: AllanOptions,
    rate_hz: f64,
    clock: intake::SampleClock,
    motion: intake::MotionDetector,
    est: OverlappingAdev,
    channels: usize,
    prev: [f64; 6],
    prev_us: u64,
    fill: [f64; 6],
}

impl AllanAnalyzer {
    /// An analyzer for samples at `rate_hz` (the period every sample should follow).
    pub fn new(rate_hz: f64, opts: &AllanOptions) -> AllanAnalyzer {
        let sensor = opts.sensor;
        let max_tau = opts.max_tau_s.unwrap_or(DEFAULT_MAX_TAU_S);
        let m_max = ((max_tau * rate_hz).floor().max(1.0) as u64).max(1);
        AllanAnalyzer {
            opts: opts.clone(),
            rate_hz,
            clock: intake::SampleClock::new(rate_hz, opts.max_fill_samples),
            motion: intake::MotionDetector::new(
                if opts.skip_motion_check {
                    intake::MotionCheck::None
                } else {
                    sensor.motion_check()
                },
                opts.motion,
                rate_hz,
            ),
            est: OverlappingAdev::new(sensor.channels(), m_max),
            channels: sensor.channels(),
            prev: [0.0; 6],
            prev_us: 0,
            fill: [0.0; 6],
        }
    }

    /// Push any sample; samples of other sensors are ignored. Errors when the
    /// static check fails (the first motion window).
    pub fn push(&mut self, s: &Sample) -> Result<(), AllanError> {
        let mut ch = [0.0; 6];
        let Some(t_us) = self.opts.sensor.channels_of(s, &mut ch) else {
            return Ok(());
        };
        self.push_channels(t_us, &ch)
    }

    /// Push the channel values (layout of [`AllanSensor::groups`]) at `t_us`.
    pub fn push_channels(&mut self, t_us: u64, ch: &[f64; 6]) -> Result<(), AllanError> {
        let n = self.channels;
        if ch[..n].iter().any(|v| !v.is_finite()) {
            // A NaN field: counted as a missing sample (the clock sees the next one late).
            return Ok(());
        }
        match self.clock.step(t_us) {
            intake::Step::Skip => return Ok(()),
            intake::Step::Next => {}
            intake::Step::Break => self.est.break_segment(),
            intake::Step::Fill(missing) => {
                let k = missing as f64 + 1.0;
                for j in 1..=missing {
                    let f = j as f64 / k;
                    for ((out, p), c) in self.fill.iter_mut().zip(&self.prev).zip(ch).take(n) {
                        *out = p + f * (c - p);
                    }
                    self.est.push(&self.fill[..n]);
                }
            }
        }
        if let Some(e) = self.motion.push(t_us, ch) {
            return Err(AllanError::Moved {
                at_s: e.at_s,
                boot_s: e.boot_s,
                reason: e.reason,
            });
        }
        self.est.push(&ch[..n]);
        self.prev = *ch;
        self.prev_us = t_us;
        Ok(())
    }

    /// Finish: check the record length against the τ range, fit, report.
    pub fn finish(self) -> Result<AllanReport, AllanError> {
        let sensor = self.opts.sensor;
        let tau0_s = 1.0 / self.rate_hz;
        let n = self.est.samples();
        if n == 0 {
            return Err(AllanError::NoSamples {
                sensor: sensor.kind().name(),
            });
        }
        let duration_s = n as f64 * tau0_s;
        let (tau_needed, hint) = match self.opts.max_tau_s {
            Some(t) => (
                t,
                format!(
                    ", or ask for a τ up to {:.0} s",
                    duration_s / MIN_SPANS_PER_TAU
                ),
            ),
            None => (MIN_TAU_REACHED_S, String::new()),
        };
        if duration_s < MIN_SPANS_PER_TAU * tau_needed {
            return Err(AllanError::TooShort {
                sensor: sensor.kind().name(),
                duration_s,
                tau_s: tau_needed,
                needed_s: MIN_SPANS_PER_TAU * tau_needed,
                spans: MIN_SPANS_PER_TAU,
                hint,
            });
        }
        let curve: Vec<AdevPoint> = self
            .est
            .curve(tau0_s, 1)
            .into_iter()
            .filter(|p| {
                let phase_points = (p.n_terms + 2 * p.m) as f64;
                phase_points >= MIN_SPANS_PER_TAU * p.m as f64
            })
            .collect();
        let fits = (0..self.channels)
            .map(|c| {
                let pts: Vec<fit::CurvePoint> = curve
                    .iter()
                    .map(|p| fit::CurvePoint {
                        tau_s: p.tau_s,
                        m: p.m,
                        n_terms: p.n_terms,
                        adev: p.adev[c],
                    })
                    .collect();
                fit::fit_channel(&pts)
            })
            .collect();
        Ok(AllanReport {
            sensor,
            rate_hz: self.rate_hz,
            tau0_s,
            duration_s,
            timing: self.clock.stats.clone(),
            curve,
            fits,
            memory_bytes: self.est.ring_bytes().0,
        })
    }
}

/// Analyse the samples of `opts.sensor` in `samples` (other kinds are
/// skipped). Streams: memory is bounded by τ_max, not by the record length.
pub fn run_allan(
    samples: impl IntoIterator<Item = Sample>,
    opts: &AllanOptions,
) -> Result<AllanReport, AllanError> {
    let sensor = opts.sensor;
    let mut it = samples.into_iter().filter(|s| s.kind() == sensor.kind());
    let mut probe: Vec<Sample> = Vec::with_capacity(RATE_PROBE);
    let rate_hz = match opts.rate_hz {
        Some(r) if r.is_finite() && r > 0.0 => r,
        Some(r) => {
            return Err(AllanError::Rate {
                sensor: sensor.kind().name(),
                why: format!("rate {r} Hz is not > 0"),
            });
        }
        None => {
            probe.extend(it.by_ref().take(RATE_PROBE));
            if probe.is_empty() {
                return Err(AllanError::NoSamples {
                    sensor: sensor.kind().name(),
                });
            }
            estimate_rate(&probe).map_err(|why| AllanError::Rate {
                sensor: sensor.kind().name(),
                why,
            })?
        }
    };
    let mut a = AllanAnalyzer::new(rate_hz, opts);
    for s in &probe {
        a.push(s)?;
    }
    for s in it {
        a.push(&s)?;
    }
    a.finish()
}

/// Median sample interval of the probe, as a rate.
fn estimate_rate(probe: &[Sample]) -> Result<f64, String> {
    let mut dts: Vec<u64> = probe
        .windows(2)
        .filter_map(|w| w[1].time_us().checked_sub(w[0].time_us()))
        .filter(|&d| d > 0)
        .collect();
    if probe.is_empty() {
        return Err("no samples".to_string());
    }
    if dts.len() < 8 {
        return Err(format!(
            "only {} increasing sample times at the start",
            dts.len()
        ));
    }
    dts.sort_unstable();
    let median = dts[dts.len() / 2] as f64;
    Ok(1e6 / median)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::sample::ImuSample;
    use nalgebra::Vector3;

    fn imu(t_us: u64, g: f64, a: f64) -> Sample {
        Sample::Imu(ImuSample {
            time_us: t_us,
            accel_mps2: Vector3::new(a, 0.0, -9.80665),
            gyro_radps: Vector3::new(g, 0.0, 0.0),
            temperature_c: None,
        })
    }

    #[test]
    fn rate_is_estimated_from_the_median_interval() {
        let s: Vec<Sample> = (0..100u64)
            .map(|i| imu(1_000 + i * 4_000 + (i % 3) * 100, 0.0, 0.0))
            .collect();
        let r = estimate_rate(&s).unwrap();
        assert!((r - 250.0).abs() < 10.0, "{r}");
    }

    #[test]
    fn an_input_without_the_sensor_says_so() {
        let e = run_allan(Vec::<Sample>::new(), &AllanOptions::default()).unwrap_err();
        assert_eq!(e, AllanError::NoSamples { sensor: "imu" });
        let opts = AllanOptions {
            sensor: AllanSensor::Mag,
            ..AllanOptions::default()
        };
        let e = run_allan((0..10u64).map(|i| imu(i * 1000, 0.0, 0.0)), &opts).unwrap_err();
        assert!(e.to_string().contains("no mag samples"), "{e}");
    }

    #[test]
    fn a_wrong_rate_is_warned_about() {
        let s = (0..20_000u64).map(|i| imu(i * 5_000, ((i * 7919) % 13) as f64 * 1e-4, 0.0));
        let opts = AllanOptions {
            rate_hz: Some(100.0),
            ..AllanOptions::default()
        };
        let r = run_allan(s, &opts).unwrap();
        assert!(r.timing.irregular > 9_000, "{:?}", r.timing);
        assert!(report::summary(&r).contains("WARNING"));
    }

    #[test]
    fn short_record_is_refused_with_the_needed_length() {
        let s = (0..1000u64).map(|i| imu(i * 10_000, 0.0, 0.0));
        let e = run_allan(s, &AllanOptions::default()).unwrap_err();
        match e {
            AllanError::TooShort {
                duration_s,
                needed_s,
                ..
            } => {
                assert!((duration_s - 10.0).abs() < 0.1);
                assert_eq!(needed_s, 50.0);
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn other_sensors_and_nan_samples_are_skipped() {
        let mut v = vec![Sample::Baro(crate::sample::BaroSample {
            time_us: 5,
            pressure_pa: 1e5,
            temperature_c: None,
        })];
        v.extend(
            (0..10_000u64).map(|i| imu(i * 10_000, if i == 500 { f64::NAN } else { 0.0 }, 0.0)),
        );
        let r = run_allan(v, &AllanOptions::default()).unwrap();
        assert_eq!(r.timing.gaps, 1);
        assert_eq!(r.timing.filled_samples, 1);
        assert_eq!(r.fits.len(), 6);
    }
}
