//! The streaming front of the analysis: samples of one sensor in, through the
//! sampling clock, gap filling and static check, into the estimator; the
//! record-length check, fits and report at the end.

use super::analysis::{
    AllanError, AllanOptions, AllanReport, DEFAULT_MAX_TAU_S, MIN_SPANS_PER_TAU, MIN_TAU_REACHED_S,
};
use super::oadev::{AdevPoint, OverlappingAdev};
use super::{fit, intake};
use crate::sample::Sample;

/// Samples used to estimate the rate when it is not given.
const RATE_PROBE: usize = 257;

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

    /// Push the channel values (layout of [`AllanSensor::groups`](super::AllanSensor::groups)) at `t_us`.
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
    use crate::allan::{AllanSensor, report};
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
