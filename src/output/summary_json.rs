//! `--summary-json PATH`: what a replay or a live run did, for machines
//! (test matrices, the closed-loop harness, fleet logs). One JSON object;
//! the keys are documented in the README ("Machine-readable summary").
//! Written through [`output_file`](super::output_file), so a failed write
//! leaves no partial file.

use std::collections::BTreeMap;
use std::io::Write;
use std::path::Path;

use serde::Serialize;

use super::output_file;
use crate::estimator::EstimatorCounters;
use crate::estimator::options::EstimatorOptions;
use crate::estimator::update::AidStatus;

/// One aiding source's counts.
#[derive(Debug, Clone, Copy, Serialize, PartialEq)]
pub struct AidCounts {
    pub fused: u64,
    pub rejected: u64,
    pub invalid: u64,
}

/// The summary. `None` fields are written as `null`.
#[derive(Debug, Clone, Serialize)]
pub struct SummaryJson {
    pub mavnav_version: &'static str,
    /// "replay" or "run".
    pub command: &'static str,
    /// The file replayed or the link URL.
    pub input: String,
    /// What `--config` named: "px4", "ardupilot", a file, or null (the
    /// embedded default).
    pub config: Option<String>,
    /// The built-in preset in use ("px4" / "ardupilot"), if any, and why.
    pub preset: Option<String>,
    pub preset_why: String,
    /// The autopilot family its HEARTBEAT names ("ArduPilot", "PX4", …).
    pub autopilot: Option<String>,
    /// The GPS latency applied to the delayed-fusion horizon, ms, its σ
    /// (null: not estimated) and where it came from.
    pub gps_latency_ms: f64,
    pub gps_latency_std_ms: Option<f64>,
    pub gps_latency_source: &'static str,
    /// Median rate of the IMU samples integrated, Hz (null: too few).
    pub imu_rate_hz: Option<f64>,
    pub imu_samples: u64,
    pub estimates: u64,
    /// Seconds the filter treated as rest (alignment, zero-velocity,
    /// zero-rate and tilt updates).
    pub rest_s: f64,
    pub estimator_resets: u64,
    /// Steps of ODOMETRY's reset_counter (resets, GPS/baro resets, origin
    /// set or moved).
    pub jumps: u64,
    pub gps_resets: u64,
    pub baro_resets: u64,
    pub autopilot_reboots: u64,
    /// Per aiding source (gps_pos, gps_vel, baro, mag_*, zero_velocity, …).
    pub aid: BTreeMap<&'static str, AidCounts>,
    /// `run` only (null for a replay): IMU sample → estimate sent, ms, on
    /// the autopilot's clock, and that clock's rate against ours.
    pub latency_ms_p50: Option<f64>,
    pub latency_ms_p99: Option<f64>,
    pub autopilot_clock_rate: Option<f64>,
}

impl SummaryJson {
    /// The parts every summary has, from the estimator's counters, its
    /// aiding sources' status and the options it ran with.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        command: &'static str,
        input: String,
        config: Option<String>,
        autopilot: Option<String>,
        opts: &EstimatorOptions,
        counters: &EstimatorCounters,
        aid: &[AidStatus],
        resets: (u64, u64, u64),
    ) -> SummaryJson {
        let preset = config
            .as_deref()
            .filter(|c| matches!(*c, "px4" | "ardupilot"))
            .map(str::to_string);
        let preset_why = match (&preset, &config) {
            (Some(p), _) => format!("--config {p}"),
            (None, Some(f)) => format!("none: the embedded default with {f} over it"),
            (None, None) => "none: the embedded default (no --config)".to_string(),
        };
        let (gps_resets, baro_resets, autopilot_reboots) = resets;
        SummaryJson {
            mavnav_version: env!("CARGO_PKG_VERSION"),
            command,
            input,
            config,
            preset,
            preset_why,
            autopilot,
            gps_latency_ms: opts.gps.delay_ms,
            gps_latency_std_ms: None,
            gps_latency_source: "config (gps.delay_ms); not estimated online",
            imu_rate_hz: counters.imu_rate.median_rate_hz(),
            imu_samples: counters.imu_samples,
            estimates: counters.estimates,
            rest_s: counters.rest_s(),
            estimator_resets: counters.resets,
            jumps: counters.jumps,
            gps_resets,
            baro_resets,
            autopilot_reboots,
            aid: aid
                .iter()
                .filter(|a| !a.name.is_empty())
                .map(|a| {
                    (
                        a.name,
                        AidCounts {
                            fused: a.fused,
                            rejected: a.rejected,
                            invalid: a.invalid,
                        },
                    )
                })
                .collect(),
            latency_ms_p50: None,
            latency_ms_p99: None,
            autopilot_clock_rate: None,
        }
    }

    /// Write to `path` (pretty-printed); the error names the file.
    pub fn write(&self, path: &Path) -> anyhow::Result<()> {
        let mut f = output_file::create_buffered(path)?;
        serde_json::to_writer_pretty(&mut f, self)?;
        f.write_all(b"\n")?;
        output_file::commit_buffered(f)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;

    #[test]
    fn the_summary_names_its_preset_and_counts_and_round_trips_as_json() {
        let cfg = Config::embedded_default();
        let mut c = EstimatorCounters {
            imu_samples: 1000,
            rest_us: 51_500_000,
            jumps: 2,
            ..Default::default()
        };
        for _ in 0..70 {
            c.imu_rate.push(0.005);
        }
        let mut gps = AidStatus::new("gps_pos");
        gps.fused = 10;
        gps.rejected = 1;
        let s = SummaryJson::new(
            "replay",
            "f.tlog".into(),
            Some("ardupilot".into()),
            Some("ArduPilot".into()),
            &cfg.estimator_options(),
            &c,
            &[gps, AidStatus::default()],
            (0, 0, 0),
        );
        let v: serde_json::Value = serde_json::to_value(&s).unwrap();
        assert_eq!(v["preset"], "ardupilot");
        assert_eq!(v["preset_why"], "--config ardupilot");
        assert_eq!(v["autopilot"], "ArduPilot");
        assert_eq!(v["rest_s"], 51.5);
        assert_eq!(v["aid"]["gps_pos"]["rejected"], 1);
        assert_eq!(
            v["aid"].as_object().unwrap().len(),
            1,
            "unnamed slots left out"
        );
        assert!((v["imu_rate_hz"].as_f64().unwrap() - 200.0).abs() < 1e-9);
        assert!(v["gps_latency_std_ms"].is_null());
        let dir = tempfile::tempdir().unwrap();
        let p = dir.path().join("s.json");
        s.write(&p).unwrap();
        let back: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&p).unwrap()).unwrap();
        assert_eq!(back, v);
    }
}
