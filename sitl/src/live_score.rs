//! Live scoring of the estimates the companion sends back (ODOMETRY,
//! VISION_POSITION_ESTIMATE, VISION_SPEED_ESTIMATE) against the truth at the
//! estimate's own `time_usec` (autopilot boot clock), plus the latency from
//! that IMU sample time to the message's arrival, and the PX4 / ArduPilot
//! acceptance checks.
//!
//! Local frames: LOCAL_NED and LOCAL_FRD are both compared as NED (our
//! estimator's FRD local frame is north-aligned). The estimator's local origin
//! is unknown to the autopilot, so live position error is reported after
//! removing its mean (a constant origin offset); `score_csv` gives absolute
//! position error from lat/lon/alt.
//!
//! ODOMETRY is also checked for what a receiver makes of its frames and
//! covariances, from the truth and with conversions of our own:
//! - [`FrameCheck`]: the velocity read as `child_frame_id = BODY_FRD` and
//!   rotated into the local frame by the received `q` against the true NED
//!   velocity, and (to show the check can fail) the same velocity taken
//!   unrotated, on samples where the vehicle moves and its heading is far
//!   from north (a body velocity equals the NED one only at yaw 0);
//! - [`Consistency`]: the truth error of the body velocity and of roll,
//!   pitch, yaw against the standard deviations the covariance diagonal
//!   claims (pose indices 15, 18, 20; velocity 0, 6, 11), and optionally a
//!   log of the received diagonals ([`EstimateScorer::record_covariance`]).

use std::collections::{BTreeMap, VecDeque};
use std::fmt;

use mavlink::dialects::common::{MavFrame, MavMessage, ODOMETRY_DATA};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use crate::acceptance::{AcceptanceStats, EstimateKind, EstimateView, Rules, observe};

/// One truth sample kept for matching, in the current boot's clock.
#[derive(Debug, Clone, Copy)]
pub struct TruthPoint {
    /// Boot time, µs.
    pub boot_us: u64,
    /// NED position from the scenario origin, m.
    pub pos_ned_m: Vector3<f64>,
    /// NED velocity, m/s.
    pub vel_ned_mps: Vector3<f64>,
    /// Attitude body → NED.
    pub q_nb: UnitQuaternion<f64>,
}

/// Running error statistics (root-mean-square and maximum).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Rms {
    sum_sq: f64,
    /// Samples.
    pub n: u64,
    /// Largest magnitude seen.
    pub max: f64,
}

impl Rms {
    /// Add one error magnitude.
    pub fn add(&mut self, e: f64) {
        self.sum_sq += e * e;
        self.n += 1;
        self.max = self.max.max(e.abs());
    }
    /// RMS (NaN without samples).
    pub fn rms(&self) -> f64 {
        if self.n == 0 {
            f64::NAN
        } else {
            (self.sum_sq / self.n as f64).sqrt()
        }
    }
}

/// The live figures of the estimates received.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct EstimateScore {
    /// ODOMETRY received.
    pub odometry: u64,
    /// VISION_POSITION_ESTIMATE received.
    pub vision_position: u64,
    /// VISION_SPEED_ESTIMATE received.
    pub vision_speed: u64,
    /// Estimates whose time_usec matched no truth (future, too old, or before a reboot).
    pub unmatched: u64,
    /// Tilt error, degrees.
    pub tilt_deg: Rms,
    /// Yaw error, degrees.
    pub yaw_deg: Rms,
    /// 3D velocity error, m/s.
    pub vel_mps: Rms,
    /// Position error after removing the mean offset, m (see module doc).
    pub pos_demeaned_m: f64,
    /// Mean position offset (estimator origin − truth origin + bias), NED m.
    pub pos_mean_offset_ned_m: [f64; 3],
    /// Latency IMU sample → arrival, ms: (p50, p99, max).
    pub latency_ms: (f64, f64, f64),
    /// Estimate rate over the run, Hz.
    pub rate_hz: f64,
    /// Changes of reset_counter seen.
    pub reset_counter_changes: u64,
    /// Frames of the ODOMETRY velocity, checked against the truth.
    pub frame_check: FrameCheck,
    /// Truth errors against the covariance the ODOMETRY claims.
    pub consistency: Consistency,
    /// Received ODOMETRY covariance diagonals (only when recording).
    pub covariance_log: Vec<CovarianceRecord>,
    /// PX4's verdicts.
    pub px4: AcceptanceStats,
    /// ArduPilot's verdicts.
    pub ardupilot: AcceptanceStats,
}

/// The body-frame velocity check (see the module doc).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameCheck {
    /// ODOMETRY checked: BODY_FRD velocity, truth horizontal speed > 2 m/s,
    /// true heading more than 45° from north.
    pub n: u64,
    /// |q ⊗ v_body ⊗ q⁻¹ − v_true_ned|, m/s.
    pub rotated_err_mps: Rms,
    /// |v_body − v_true_ned| (the velocity taken as if it were NED), m/s.
    pub unrotated_err_mps: Rms,
    /// Smallest and largest true heading among the checked samples, degrees.
    pub yaw_range_deg: (f64, f64),
    /// Checked samples by `frame_id` (MAVLink name).
    pub frame_ids: BTreeMap<String, u64>,
}

/// Truth errors normalised by the claimed standard deviations, per axis:
/// body velocity x, y, z, then roll, pitch, yaw.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct Consistency {
    /// ODOMETRY with a valid quality and a finite, positive diagonal.
    pub n: u64,
    /// Samples with |error| ≤ 3σ, per axis.
    pub within_3_sigma: [u64; 6],
    /// Sum of (error/σ)², per axis (its mean is ≈ 1 for an honest filter).
    pub sum_z2: [f64; 6],
}

impl Consistency {
    /// Fraction of samples within 3σ on axis `k` (NaN without samples).
    pub fn fraction_within_3_sigma(&self, k: usize) -> f64 {
        self.within_3_sigma[k] as f64 / self.n as f64
    }
    /// Mean (error/σ)² on axis `k`.
    pub fn mean_z2(&self, k: usize) -> f64 {
        self.sum_z2[k] / self.n as f64
    }
}

/// The covariance diagonal of one received ODOMETRY, as sent.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct CovarianceRecord {
    /// The message's `time_usec`.
    pub time_usec: u64,
    /// `pose_covariance[0, 6, 11, 15, 18, 20]`: x, y, z (m²), roll, pitch, yaw (rad²).
    pub pose_diag: [f32; 6],
    /// `velocity_covariance[0, 6, 11]`: body vx, vy, vz (m²/s²).
    pub vel_diag: [f32; 3],
}

/// Upper-triangle indices of the diagonal of a 6×6 (row-major).
const DIAG: [usize; 6] = [0, 6, 11, 15, 18, 20];
/// Most covariance records kept (a long live run must not grow without bound).
const MAX_COV_RECORDS: usize = 200_000;

/// Live scorer state.
#[derive(Debug, Clone, Default)]
pub struct EstimateScorer {
    history: VecDeque<TruthPoint>,
    capacity: usize,
    score: EstimateScore,
    pos_sum: Vector3<f64>,
    pos_sq: f64,
    pos_n: u64,
    latencies_ms: Vec<f32>,
    first_arrival_us: Option<u64>,
    last_arrival_us: u64,
    last_reset_counter: Option<u8>,
    record_cov: bool,
}

impl EstimateScorer {
    /// A scorer keeping `history_s` seconds of truth at `rate_hz`.
    pub fn new(history_s: f64, rate_hz: f64) -> Self {
        Self {
            capacity: (history_s * rate_hz) as usize + 1,
            ..Self::default()
        }
    }

    /// Keep the covariance diagonal of every ODOMETRY in
    /// [`EstimateScore::covariance_log`] (tests; capped).
    pub fn record_covariance(&mut self, on: bool) {
        self.record_cov = on;
    }

    /// Record the truth of one tick (boot clock of the current boot).
    pub fn push_truth(&mut self, p: TruthPoint) {
        if self.history.len() == self.capacity {
            self.history.pop_front();
        }
        self.history.push_back(p);
    }

    /// The autopilot rebooted: the old boot clock means nothing any more.
    pub fn reboot(&mut self) {
        self.history.clear();
        self.score.px4.reset_timing();
        self.score.ardupilot.reset_timing();
    }

    fn truth_at(&self, boot_us: u64) -> Option<TruthPoint> {
        let h = &self.history;
        let i = h.partition_point(|p| p.boot_us <= boot_us);
        if i == 0 || i > h.len() {
            return None;
        }
        let a = h[i - 1];
        if i == h.len() {
            return (a.boot_us == boot_us).then_some(a);
        }
        let b = h[i];
        let w = (boot_us - a.boot_us) as f64 / (b.boot_us - a.boot_us).max(1) as f64;
        Some(TruthPoint {
            boot_us,
            pos_ned_m: a.pos_ned_m.lerp(&b.pos_ned_m, w),
            vel_ned_mps: a.vel_ned_mps.lerp(&b.vel_ned_mps, w),
            q_nb: a.q_nb.slerp(&b.q_nb, w),
        })
    }

    /// Handle one incoming message arriving at boot time `arrival_us`;
    /// returns whether (PX4, ArduPilot) would fuse it (`None`: not an estimate).
    pub fn on_message(&mut self, msg: &MavMessage, arrival_us: u64) -> Option<(bool, bool)> {
        let (view, pos, vel, q, reset) = match msg {
            MavMessage::ODOMETRY(o) => {
                self.score.odometry += 1;
                let qv =
                    Quaternion::new(o.q[0] as f64, o.q[1] as f64, o.q[2] as f64, o.q[3] as f64);
                let pos = Vector3::new(o.x as f64, o.y as f64, o.z as f64);
                let v = Vector3::new(o.vx as f64, o.vy as f64, o.vz as f64);
                let finite = pos.iter().chain(v.iter()).all(|x| x.is_finite())
                    && o.q.iter().all(|x| x.is_finite());
                let q = (finite && qv.norm() > 0.5).then(|| UnitQuaternion::from_quaternion(qv));
                let vel_ned = match (o.child_frame_id, q) {
                    (MavFrame::MAV_FRAME_BODY_FRD, Some(q)) => Some(q * v),
                    (MavFrame::MAV_FRAME_LOCAL_NED | MavFrame::MAV_FRAME_LOCAL_FRD, _) => Some(v),
                    _ => None,
                };
                (
                    EstimateView {
                        kind: EstimateKind::Odometry,
                        time_usec: o.time_usec,
                        frame_id: Some(o.frame_id),
                        child_frame_id: Some(o.child_frame_id),
                        estimator_type: Some(o.estimator_type),
                        quality: Some(o.quality),
                        finite,
                        q_norm: qv.norm(),
                        pose_covariance_known: !o.pose_covariance[0].is_nan(),
                    },
                    finite.then_some(pos),
                    vel_ned.filter(|_| finite),
                    q,
                    Some(o.reset_counter),
                )
            }
            MavMessage::VISION_POSITION_ESTIMATE(v) => {
                self.score.vision_position += 1;
                let pos = Vector3::new(v.x as f64, v.y as f64, v.z as f64);
                let finite = pos.iter().all(|x| x.is_finite())
                    && [v.roll, v.pitch, v.yaw].iter().all(|x| x.is_finite());
                let q = finite.then(|| {
                    UnitQuaternion::from_euler_angles(v.roll as f64, v.pitch as f64, v.yaw as f64)
                });
                (
                    EstimateView {
                        kind: EstimateKind::VisionPosition,
                        time_usec: v.usec,
                        frame_id: None,
                        child_frame_id: None,
                        estimator_type: None,
                        quality: None,
                        finite,
                        q_norm: 1.0,
                        pose_covariance_known: true,
                    },
                    finite.then_some(pos),
                    None,
                    q,
                    Some(v.reset_counter),
                )
            }
            MavMessage::VISION_SPEED_ESTIMATE(v) => {
                self.score.vision_speed += 1;
                let vel = Vector3::new(v.x as f64, v.y as f64, v.z as f64);
                let finite = vel.iter().all(|x| x.is_finite());
                (
                    EstimateView {
                        kind: EstimateKind::VisionSpeed,
                        time_usec: v.usec,
                        frame_id: None,
                        child_frame_id: None,
                        estimator_type: None,
                        quality: None,
                        finite,
                        q_norm: 1.0,
                        pose_covariance_known: true,
                    },
                    None,
                    finite.then_some(vel),
                    None,
                    None,
                )
            }
            _ => return None,
        };
        let px4 = observe(&mut self.score.px4, Rules::Px4, &view, arrival_us);
        let ardupilot = observe(
            &mut self.score.ardupilot,
            Rules::ArduPilot,
            &view,
            arrival_us,
        );
        if let Some(r) = reset {
            if self.last_reset_counter.is_some_and(|l| l != r) {
                self.score.reset_counter_changes += 1;
            }
            self.last_reset_counter = Some(r);
        }
        self.first_arrival_us.get_or_insert(arrival_us);
        self.last_arrival_us = arrival_us;
        let Some(truth) = self.truth_at(view.time_usec) else {
            self.score.unmatched += 1;
            return Some((px4, ardupilot));
        };
        if view.kind != EstimateKind::VisionSpeed {
            self.latencies_ms
                .push(arrival_us.saturating_sub(view.time_usec) as f32 / 1000.0);
        }
        if let Some(q) = q {
            let (tilt, yaw) = attitude_errors_deg(&truth.q_nb, &q);
            self.score.tilt_deg.add(tilt);
            self.score.yaw_deg.add(yaw);
        }
        if let Some(v) = vel {
            self.score.vel_mps.add((v - truth.vel_ned_mps).norm());
        }
        if let MavMessage::ODOMETRY(o) = msg
            && let Some(q) = q
        {
            self.check_odometry(o, &q, &truth);
        }
        if let Some(p) = pos {
            let e = p - truth.pos_ned_m;
            self.pos_sum += e;
            self.pos_sq += e.norm_squared();
            self.pos_n += 1;
        }
        Some((px4, ardupilot))
    }

    fn check_odometry(&mut self, o: &ODOMETRY_DATA, q: &UnitQuaternion<f64>, truth: &TruthPoint) {
        let v_b = Vector3::new(o.vx as f64, o.vy as f64, o.vz as f64);
        let true_yaw_deg = truth.q_nb.euler_angles().2.to_degrees();
        let v_t = truth.vel_ned_mps;
        if o.child_frame_id == MavFrame::MAV_FRAME_BODY_FRD
            && v_b.iter().all(|x| x.is_finite())
            && v_t.xy().norm() > 2.0
            && true_yaw_deg.abs() > 45.0
        {
            let f = &mut self.score.frame_check;
            f.rotated_err_mps.add((q * v_b - v_t).norm());
            f.unrotated_err_mps.add((v_b - v_t).norm());
            f.yaw_range_deg = if f.n == 0 {
                (true_yaw_deg, true_yaw_deg)
            } else {
                (
                    f.yaw_range_deg.0.min(true_yaw_deg),
                    f.yaw_range_deg.1.max(true_yaw_deg),
                )
            };
            f.n += 1;
            *f.frame_ids.entry(format!("{:?}", o.frame_id)).or_default() += 1;
        }
        let pose: [f32; 6] = DIAG.map(|i| o.pose_covariance[i]);
        let vel: [f32; 3] = [0, 1, 2].map(|k| o.velocity_covariance[DIAG[k]]);
        if self.record_cov && self.score.covariance_log.len() < MAX_COV_RECORDS {
            self.score.covariance_log.push(CovarianceRecord {
                time_usec: o.time_usec,
                pose_diag: pose,
                vel_diag: vel,
            });
        }
        let var: [f64; 6] = [
            vel[0] as f64,
            vel[1] as f64,
            vel[2] as f64,
            pose[3] as f64,
            pose[4] as f64,
            pose[5] as f64,
        ];
        if o.quality < 0 || !var.iter().all(|v| v.is_finite() && *v > 0.0) {
            return;
        }
        // Body velocity error in the estimate's own body axes (the axes its
        // velocity covariance is given in).
        let e_v = v_b - q.inverse() * v_t;
        // Attitude error as a small rotation in NED, split like the pose
        // covariance: roll/pitch in the heading frame, yaw about down.
        let d = (q * truth.q_nb.inverse()).scaled_axis();
        let (c, s) = (
            true_yaw_deg.to_radians().cos(),
            true_yaw_deg.to_radians().sin(),
        );
        let e_rp = Vector3::new(c * d.x + s * d.y, -s * d.x + c * d.y, 0.0);
        let err = [e_v.x, e_v.y, e_v.z, e_rp.x, e_rp.y, d.z];
        let k = &mut self.score.consistency;
        k.n += 1;
        for i in 0..6 {
            let z2 = err[i] * err[i] / var[i];
            k.sum_z2[i] += z2;
            if z2 <= 9.0 {
                k.within_3_sigma[i] += 1;
            }
        }
    }

    /// The figures so far.
    pub fn score(&self) -> EstimateScore {
        let mut s = self.score.clone();
        if self.pos_n > 0 {
            let mean = self.pos_sum / self.pos_n as f64;
            s.pos_mean_offset_ned_m = [mean.x, mean.y, mean.z];
            s.pos_demeaned_m = (self.pos_sq / self.pos_n as f64 - mean.norm_squared())
                .max(0.0)
                .sqrt();
        } else {
            s.pos_demeaned_m = f64::NAN;
        }
        let mut l = self.latencies_ms.clone();
        l.sort_by(f32::total_cmp);
        let pct = |p: f64| -> f64 {
            if l.is_empty() {
                f64::NAN
            } else {
                l[((l.len() - 1) as f64 * p).round() as usize] as f64
            }
        };
        s.latency_ms = (pct(0.5), pct(0.99), pct(1.0));
        let n = s.odometry + s.vision_position;
        if let Some(first) = self.first_arrival_us
            && self.last_arrival_us > first
            && n > 1
        {
            s.rate_hz = (n - 1) as f64 / ((self.last_arrival_us - first) as f64 * 1e-6);
        }
        s
    }
}

/// Tilt error (angle between true and estimated body-down directions) and yaw
/// error (wrapped Euler-yaw difference), degrees.
pub fn attitude_errors_deg(truth: &UnitQuaternion<f64>, est: &UnitQuaternion<f64>) -> (f64, f64) {
    let down = Vector3::new(0.0, 0.0, 1.0);
    let dt = truth.inverse() * down;
    let de = est.inverse() * down;
    let tilt = dt.angle(&de).to_degrees();
    let yaw = wrap_deg(est.euler_angles().2.to_degrees() - truth.euler_angles().2.to_degrees());
    (tilt, yaw)
}

/// Wrap an angle to (−180, 180] degrees.
pub fn wrap_deg(a: f64) -> f64 {
    let w = (a + 180.0).rem_euclid(360.0) - 180.0;
    if w == -180.0 { 180.0 } else { w }
}

impl fmt::Display for EstimateScore {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "estimates: {} ODOMETRY, {} VISION_POSITION, {} VISION_SPEED ({:.1} Hz), {} unmatched",
            self.odometry, self.vision_position, self.vision_speed, self.rate_hz, self.unmatched
        )?;
        writeln!(
            f,
            "errors: tilt RMS {:.3}° (max {:.3}°), yaw RMS {:.3}°, velocity RMS {:.3} m/s, position (origin offset removed) RMS {:.3} m",
            self.tilt_deg.rms(),
            self.tilt_deg.max,
            self.yaw_deg.rms(),
            self.vel_mps.rms(),
            self.pos_demeaned_m
        )?;
        writeln!(
            f,
            "latency IMU sample → arrival: p50 {:.1} ms, p99 {:.1} ms, max {:.1} ms; reset_counter changes {}",
            self.latency_ms.0, self.latency_ms.1, self.latency_ms.2, self.reset_counter_changes
        )?;
        let fc = &self.frame_check;
        if fc.n > 0 {
            writeln!(
                f,
                "frames: {} BODY_FRD velocities at heading {:.0}°..{:.0}° {:?}: rotated by q error RMS {:.3} m/s, unrotated {:.3} m/s",
                fc.n,
                fc.yaw_range_deg.0,
                fc.yaw_range_deg.1,
                fc.frame_ids,
                fc.rotated_err_mps.rms(),
                fc.unrotated_err_mps.rms()
            )?;
        }
        let k = &self.consistency;
        if k.n > 0 {
            write!(f, "consistency ({} ODOMETRY): within 3σ / mean z²", k.n)?;
            for (i, name) in ["vx", "vy", "vz", "roll", "pitch", "yaw"]
                .iter()
                .enumerate()
            {
                write!(
                    f,
                    " {name} {:.1}%/{:.2}",
                    100.0 * k.fraction_within_3_sigma(i),
                    k.mean_z2(i)
                )?;
            }
            writeln!(f)?;
        }
        for (name, a) in [("PX4", &self.px4), ("ArduPilot", &self.ardupilot)] {
            write!(
                f,
                "{name}: accepted {}, rejected {}, gaps over limit {}, max gap {:.0} ms",
                a.accepted,
                a.rejected_total(),
                a.gaps_over_limit,
                a.max_gap_us as f64 / 1000.0
            )?;
            for (r, n) in &a.rejected {
                write!(f, "; {r}: {n}")?;
            }
            for (r, n) in &a.warnings {
                write!(f, "; warning {r}: {n}")?;
            }
            writeln!(f)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{MavEstimatorType, ODOMETRY_DATA};

    fn odom(t: u64, q: UnitQuaternion<f64>, v_b: Vector3<f64>, p: Vector3<f64>) -> MavMessage {
        let qq = q.into_inner();
        MavMessage::ODOMETRY(ODOMETRY_DATA {
            time_usec: t,
            x: p.x as f32,
            y: p.y as f32,
            z: p.z as f32,
            q: [qq.w as f32, qq.i as f32, qq.j as f32, qq.k as f32],
            vx: v_b.x as f32,
            vy: v_b.y as f32,
            vz: v_b.z as f32,
            frame_id: MavFrame::MAV_FRAME_LOCAL_FRD,
            child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
            estimator_type: MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
            quality: 90,
            ..ODOMETRY_DATA::default()
        })
    }

    /// A vehicle yawed 90° flying north: the body-frame velocity is on −y; a
    /// correct estimate scores zero velocity error, a NED-velocity-in-body
    /// mistake scores the full speed.
    #[test]
    fn body_frame_velocity_is_rotated_before_comparison() {
        let mut s = EstimateScorer::new(10.0, 100.0);
        let q = UnitQuaternion::from_euler_angles(0.0, 0.0, std::f64::consts::FRAC_PI_2);
        for k in 0..100u64 {
            s.push_truth(TruthPoint {
                boot_us: k * 10_000,
                pos_ned_m: Vector3::new(k as f64 * 0.05, 0.0, 0.0),
                vel_ned_mps: Vector3::new(5.0, 0.0, 0.0),
                q_nb: q,
            });
        }
        let v_b = q.inverse() * Vector3::new(5.0, 0.0, 0.0);
        assert!((v_b - Vector3::new(0.0, -5.0, 0.0)).norm() < 1e-9);
        s.on_message(
            &odom(500_000, q, v_b, Vector3::new(2.5 + 3.0, 0.0, 0.0)),
            520_000,
        );
        s.on_message(
            &odom(510_000, q, v_b, Vector3::new(2.55 + 3.0, 0.0, 0.0)),
            530_000,
        );
        let r = s.score();
        assert!(r.vel_mps.rms() < 1e-5, "{}", r.vel_mps.rms());
        assert!(r.tilt_deg.rms() < 1e-4 && r.yaw_deg.rms() < 1e-4);
        assert!((r.pos_mean_offset_ned_m[0] - 3.0).abs() < 1e-4);
        assert!(r.pos_demeaned_m < 1e-4);
        assert!((r.latency_ms.0 - 20.0).abs() < 1e-3);
        s.on_message(
            &odom(520_000, q, Vector3::new(5.0, 0.0, 0.0), Vector3::zeros()),
            540_000,
        );
        assert!(s.score().vel_mps.max > 7.0);
        assert_eq!(s.score().px4.accepted, 3);
        assert_eq!(s.score().ardupilot.accepted, 3);
    }

    /// reset_counter changes are counted; after a reboot the old boot clock
    /// matches no truth (unmatched), and NaN estimates are refused by both rule sets.
    #[test]
    fn resets_reboots_and_nan_are_accounted() {
        let mut s = EstimateScorer::new(10.0, 100.0);
        let q = UnitQuaternion::identity();
        for k in 0..100u64 {
            s.push_truth(TruthPoint {
                boot_us: 5_000_000 + k * 10_000,
                pos_ned_m: Vector3::zeros(),
                vel_ned_mps: Vector3::zeros(),
                q_nb: q,
            });
        }
        let mut m = odom(5_100_000, q, Vector3::zeros(), Vector3::zeros());
        s.on_message(&m, 5_120_000);
        if let MavMessage::ODOMETRY(o) = &mut m {
            o.time_usec = 5_200_000;
            o.reset_counter = 1;
        }
        s.on_message(&m, 5_220_000);
        assert_eq!(s.score().reset_counter_changes, 1);
        if let MavMessage::ODOMETRY(o) = &mut m {
            o.time_usec = 5_300_000;
            o.vx = f32::NAN;
        }
        s.on_message(&m, 5_320_000);
        assert_eq!(s.score().px4.rejected.get("not_finite"), Some(&1));
        assert_eq!(s.score().ardupilot.rejected.get("not_finite"), Some(&1));
        s.reboot();
        s.push_truth(TruthPoint {
            boot_us: 2_000_000,
            pos_ned_m: Vector3::zeros(),
            vel_ned_mps: Vector3::zeros(),
            q_nb: q,
        });
        let before = s.score().unmatched;
        s.on_message(
            &odom(5_400_000, q, Vector3::zeros(), Vector3::zeros()),
            2_000_000,
        );
        assert_eq!(s.score().unmatched, before + 1);
    }

    #[test]
    fn attitude_errors_separate_tilt_and_yaw() {
        let t = UnitQuaternion::from_euler_angles(0.1, -0.05, 3.1);
        let e = UnitQuaternion::from_euler_angles(0.1, -0.05, -3.1);
        let (tilt, yaw) = attitude_errors_deg(&t, &e);
        assert!(tilt < 1e-9);
        assert!((yaw - (-6.2 + std::f64::consts::TAU).to_degrees()).abs() < 1e-9);
    }
}
