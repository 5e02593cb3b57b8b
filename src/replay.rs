//! `mavnav replay`: a tlog through exactly the live path (same pipeline,
//! same reorder buffer, same estimator), as fast as the machine allows,
//! writing the estimates CSV and a summary; with `--compare`, RMS
//! differences against the autopilot's own estimate recorded in the tlog.

use std::fmt;
use std::io::BufWriter;
use std::path::Path;

use anyhow::Context;
use nalgebra::{UnitQuaternion, Vector3};

use crate::config::Config;
use crate::estimator::rest::RestVeto;
use crate::estimator::{
    Estimate, Estimator, EstimatorCounters, MIN_IMU_RATE_HZ, NavMode, ResetReason,
};
use crate::output::estimates_csv::EstimatesCsv;
use crate::output::output_file::{self, OutputFile};
use crate::pipeline::{Event, Summary, replay_file};
use crate::sample::AutopilotEstimate;

/// What `replay` reports at the end.
pub struct ReplayReport {
    pub summary: Summary,
    pub estimates: u64,
    pub first_navigating_us: Option<u64>,
    pub resets: u64,
    pub reboots: u64,
    pub aid_lines: Vec<String>,
    /// Every aiding source's status at the end (see `AidStatus`).
    pub aid: [crate::estimator::update::AidStatus; 8],
    pub gps_resets: u64,
    pub baro_resets: u64,
    /// What GPS_RAW_INT `vel` was read as (ground or 3-D speed), and how.
    pub gps_speed: String,
    pub unobservable: Vec<&'static str>,
    /// What the estimator counted (IMU rate, dropped and non-finite samples).
    pub counters: EstimatorCounters,
    pub compare: Option<Comparison>,
}

/// RMS differences between our estimate and the autopilot's.
#[derive(Debug, Clone, Default)]
pub struct Comparison {
    pub attitude_pairs: usize,
    pub roll_rms_deg: f64,
    pub pitch_rms_deg: f64,
    pub yaw_rms_deg: f64,
    pub velocity_pairs: usize,
    pub vel_rms_mps: [f64; 3],
    /// Horizontal position difference RMS after removing the mean offset
    /// (the two estimators anchor their local frames at different fixes).
    pub hpos_rms_m: f64,
}

struct Ours {
    time_us: u64,
    q_nb: UnitQuaternion<f64>,
    vel: Vector3<f64>,
    pos: Option<Vector3<f64>>,
}

/// Replay `file` with `cfg`; write the estimates to `out` when given.
pub fn run_replay(
    file: &Path,
    cfg: &Config,
    raw: bool,
    out: Option<&Path>,
    compare: bool,
) -> anyhow::Result<ReplayReport> {
    let mut est = Estimator::new(&cfg.estimator_options());
    let mut csv = match out {
        Some(p) => Some(EstimatesCsv::new(output_file::create_buffered(p)?)?),
        None => None,
    };
    let mut io_error: Option<std::io::Error> = None;
    let mut ours: Vec<Ours> = Vec::new();
    let mut refs: Vec<AutopilotEstimate> = Vec::new();
    let mut estimates = 0u64;
    let mut first_nav = None;
    let mut reboots = 0u64;
    let mut on_estimate = |e: &Estimate, csv: &mut Option<EstimatesCsv<BufWriter<OutputFile>>>| {
        estimates += 1;
        if first_nav.is_none() && e.mode == NavMode::Navigating {
            first_nav = Some(e.time_us);
        }
        if let Some(w) = csv
            && io_error.is_none()
            && let Err(err) = w.write(e)
        {
            io_error = Some(err);
        }
        if compare {
            ours.push(Ours {
                time_us: e.time_us,
                q_nb: e.q_nb,
                vel: e.vel_ned_mps,
                pos: e.pos_ned_m,
            });
        }
    };
    let summary = replay_file(file, cfg, raw, |ev| match ev {
        Event::Sample(s) => {
            if let Some(e) = est.process(s) {
                on_estimate(&e, &mut csv);
            }
        }
        Event::Reboot { .. } => {
            reboots += 1;
            est.reset(ResetReason::AutopilotReboot);
        }
        Event::Autopilot(a) => {
            if compare {
                refs.push(*a);
            }
        }
    })?;
    if let Some(err) = io_error {
        return Err(err).context("writing the estimates CSV");
    }
    if let (Some(w), Some(out)) = (csv, out) {
        let buffered = w
            .finish()
            .with_context(|| format!("cannot write {}", out.display()))?;
        output_file::commit_buffered(buffered)?;
    }
    let aid_lines = est
        .aid_status()
        .iter()
        .filter(|a| a.fused + a.rejected + a.invalid > 0)
        .map(|a| {
            format!(
                "{:<14} fused {:>7}  rejected {:>6}  last test ratio {:.2}",
                a.name, a.fused, a.rejected, a.test_ratio
            )
        })
        .collect();
    Ok(ReplayReport {
        summary,
        estimates,
        first_navigating_us: first_nav,
        resets: est.counters.resets,
        reboots,
        aid_lines,
        aid: est.aid_status(),
        gps_resets: est.gps_resets(),
        baro_resets: est.baro_resets(),
        gps_speed: est.gps_speed_meaning(),
        unobservable: est.unobservable_states().to_vec(),
        counters: est.counters,
        compare: compare.then(|| compare_with_autopilot(&ours, &refs)),
    })
}

/// Seconds treated as rest, and the quiet seconds each veto overruled.
pub fn rest_line(c: &EstimatorCounters) -> String {
    let vetoed: Vec<String> = RestVeto::ALL
        .iter()
        .filter(|v| c.rest_vetoed_us[v.index()] >= 50_000)
        .map(|v| {
            format!(
                "{} {:.1} s",
                v.describe(),
                c.rest_vetoed_us[v.index()] as f64 * 1e-6
            )
        })
        .collect();
    format!(
        "{:.1} s treated as rest (alignment, zero-velocity, zero-rate, tilt); quiet to the IMU but vetoed: {}",
        c.rest_s(),
        if vetoed.is_empty() {
            "none".to_string()
        } else {
            vetoed.join(", ")
        }
    )
}

fn nearest(ours: &[Ours], t: u64) -> Option<&Ours> {
    let i = ours.partition_point(|o| o.time_us < t);
    let cand = [i.checked_sub(1), Some(i)];
    cand.iter()
        .flatten()
        .filter_map(|&k| ours.get(k))
        .min_by_key(|o| o.time_us.abs_diff(t))
        .filter(|o| o.time_us.abs_diff(t) <= 20_000)
}

fn wrap_deg(a: f64) -> f64 {
    (a + 180.0).rem_euclid(360.0) - 180.0
}

fn compare_with_autopilot(ours: &[Ours], refs: &[AutopilotEstimate]) -> Comparison {
    let mut c = Comparison::default();
    let (mut sr, mut sp, mut sy) = (0.0, 0.0, 0.0);
    let mut sv = [0.0; 3];
    let mut dpos: Vec<Vector3<f64>> = Vec::new();
    for r in refs {
        match r {
            AutopilotEstimate::Attitude { time_us, q_nb } => {
                if let Some(o) = nearest(ours, *time_us) {
                    let (r0, p0, y0) = q_nb.euler_angles();
                    let (r1, p1, y1) = o.q_nb.euler_angles();
                    sr += wrap_deg((r1 - r0).to_degrees()).powi(2);
                    sp += wrap_deg((p1 - p0).to_degrees()).powi(2);
                    sy += wrap_deg((y1 - y0).to_degrees()).powi(2);
                    c.attitude_pairs += 1;
                }
            }
            AutopilotEstimate::LocalPosition {
                time_us,
                pos_ned_m,
                vel_ned_mps,
            } => {
                if let Some(o) = nearest(ours, *time_us) {
                    for (k, s) in sv.iter_mut().enumerate() {
                        *s += (o.vel[k] - vel_ned_mps[k]).powi(2);
                    }
                    c.velocity_pairs += 1;
                    if let Some(p) = o.pos {
                        dpos.push(p - pos_ned_m);
                    }
                }
            }
            AutopilotEstimate::Origin { .. } => {}
        }
    }
    if c.attitude_pairs > 0 {
        let n = c.attitude_pairs as f64;
        c.roll_rms_deg = (sr / n).sqrt();
        c.pitch_rms_deg = (sp / n).sqrt();
        c.yaw_rms_deg = (sy / n).sqrt();
    }
    if c.velocity_pairs > 0 {
        let n = c.velocity_pairs as f64;
        c.vel_rms_mps = sv.map(|s| (s / n).sqrt());
    }
    if !dpos.is_empty() {
        let mean = dpos.iter().sum::<Vector3<f64>>() / dpos.len() as f64;
        let ss: f64 = dpos.iter().map(|d| (d - mean).xy().norm_squared()).sum();
        c.hpos_rms_m = (ss / dpos.len() as f64).sqrt();
    }
    c
}

impl fmt::Display for ReplayReport {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(f, "{}", self.summary)?;
        writeln!(f, "estimator:")?;
        writeln!(f, "  estimates written   {}", self.estimates)?;
        match self.first_navigating_us {
            Some(t) => writeln!(f, "  navigating from     {:.2} s (boot)", t as f64 * 1e-6)?,
            None => writeln!(f, "  never navigating (no GPS fused)")?,
        }
        writeln!(
            f,
            "  resets              {} (autopilot reboots seen: {}); jumps of the estimate (reset_counter steps: resets, GPS and baro-height resets, origin set or moved) {}",
            self.resets, self.reboots, self.counters.jumps
        )?;
        writeln!(
            f,
            "  GPS resets          {} (position reset to GPS after rejecting it for gps.reset_after_s)",
            self.gps_resets
        )?;
        writeln!(
            f,
            "  baro resets         {} (bias, or without GPS height the height, reset after rejecting the baro for baro.reset_after_s)",
            self.baro_resets
        )?;
        let c = &self.counters;
        writeln!(
            f,
            "  IMU                 {} samples, {}; {} gaps > 1 s (each a reset once aligned), {} not after the previous (dropped); {} non-finite samples of any sensor (dropped)",
            c.imu_samples,
            c.imu_rate
                .median_rate_hz()
                .map_or("no interval".to_string(), |r| format!(
                    "{r:.1} Hz (median of the last 64 intervals)"
                )),
            c.imu_gaps,
            c.imu_nonpositive_dt,
            c.nonfinite_inputs
        )?;
        writeln!(f, "  rest                {}", rest_line(c))?;
        if c.imu_rate.too_slow() {
            writeln!(
                f,
                "  WARNING             the IMU is below {MIN_IMU_RATE_HZ} Hz: too slow to integrate the motion between samples (attitude and velocity poor, σ optimistic); stream it at ≥ 50 Hz"
            )?;
        }
        if !self.unobservable.is_empty() {
            writeln!(
                f,
                "  not observable (frozen but attitude, velocity, position): {}",
                self.unobservable.join(", ")
            )?;
        }
        for l in &self.aid_lines {
            writeln!(f, "  {l}")?;
        }
        writeln!(f, "  GPS_RAW_INT vel    {}", self.gps_speed)?;
        if let Some(c) = &self.compare {
            writeln!(
                f,
                "against the autopilot's own estimate (RMS of ours − theirs):"
            )?;
            if c.attitude_pairs == 0 {
                writeln!(f, "  no ATTITUDE in the tlog")?;
            } else {
                writeln!(
                    f,
                    "  attitude ({} pairs): roll {:.2}°  pitch {:.2}°  yaw {:.2}°",
                    c.attitude_pairs, c.roll_rms_deg, c.pitch_rms_deg, c.yaw_rms_deg
                )?;
            }
            if c.velocity_pairs == 0 {
                writeln!(f, "  no LOCAL_POSITION_NED in the tlog")?;
            } else {
                writeln!(
                    f,
                    "  velocity ({} pairs): N {:.3}  E {:.3}  D {:.3} m/s;  horizontal position (mean offset removed) {:.2} m",
                    c.velocity_pairs,
                    c.vel_rms_mps[0],
                    c.vel_rms_mps[1],
                    c.vel_rms_mps[2],
                    c.hpos_rms_m
                )?;
            }
        }
        Ok(())
    }
}
