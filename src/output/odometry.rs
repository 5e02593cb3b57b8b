//! The estimate as MAVLink messages an autopilot fuses: `ODOMETRY` (#331),
//! or `VISION_POSITION_ESTIMATE` + `VISION_SPEED_ESTIMATE`. Pure conversions
//! (no I/O), so they are unit-tested here and shared by `run` and tests.
//!
//! - `time_usec` is the autopilot boot time of the estimate's IMU sample: we
//!   speak the autopilot's own clock (see `crate::live::timesync` for how its
//!   TIMESYNC mapping converges to identity).
//! - Frames: PX4 preset `frame_id = MAV_FRAME_LOCAL_NED`; ArduPilot preset
//!   `MAV_FRAME_LOCAL_FRD` (its handler accepts only LOCAL_FRD with
//!   BODY_FRD; it reads the axes as NED). `child_frame_id = MAV_FRAME_BODY_FRD`
//!   in both, so the velocity is sent in body axes.
//!   What LOCAL_FRD means here: MAVLink defines it as an earth-fixed frame
//!   whose forward axis is the vehicle's heading (at its origin); AP_VisualOdom
//!   takes x, y, z as north, east, down (after `VISO_ORIENT`), so under that id
//!   we send the same north-aligned NED axes, and `q` is body → NED in both
//!   presets. `tests/loopback.rs` (figure-eight, both flavours) checks it:
//!   the mock rotates the body velocity by the received `q` and gets its true
//!   NED velocity.
//! - Covariances: 21-element upper triangle, row-major, of the 6×6 matrix
//!   (x, y, z, roll, pitch, yaw) and (vx, vy, vz, rollspeed, pitchspeed,
//!   yawspeed); NaN in the first element when unknown.
//! - Output modes, because autopilot and companion usually share the GPS
//!   (feeding it back counts it twice): `full`, `velocity_attitude`
//!   (position NaN), `attitude` (position and velocity NaN).

use mavlink::dialects::common::{
    MavEstimatorType, MavFrame, ODOMETRY_DATA, VISION_POSITION_ESTIMATE_DATA,
    VISION_SPEED_ESTIMATE_DATA,
};
use nalgebra::{Matrix3, Matrix6, Rotation3, Vector3};

use crate::estimator::{Estimate, NavMode};

/// Which autopilot's conventions to follow for the frame ids.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum FramePreset {
    Px4,
    ArduPilot,
}

/// What the estimate carries to the autopilot (`output.mode`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputMode {
    Full,
    VelocityAttitude,
    Attitude,
}

/// Upper triangle, row-major, of a symmetric 6×6 (diagonal at 0, 6, 11, 15, 18, 20).
pub fn upper_triangle(m: &Matrix6<f64>) -> [f32; 21] {
    let mut out = [0f32; 21];
    let mut k = 0;
    for i in 0..6 {
        for j in i..6 {
            out[k] = m[(i, j)] as f32;
            k += 1;
        }
    }
    out
}

/// Jacobian from the NED-frame attitude error to (roll, pitch, yaw) errors,
/// small-tilt approximation: roll/pitch errors are the error rotated into
/// the heading frame, the yaw error is its down component.
fn euler_jacobian(e: &Estimate) -> Matrix3<f64> {
    let (_, _, yaw) = e.euler_rad();
    let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), yaw).into_inner();
    let mut j = rz.transpose();
    j.set_row(2, &Vector3::new(0.0, 0.0, 1.0).transpose());
    j
}

/// Pose covariance (x, y, z, roll, pitch, yaw) from the filter's `P`.
pub fn pose_covariance(e: &Estimate) -> Matrix6<f64> {
    let c = &e.cov_att_vel_pos;
    let p_pp = c.fixed_view::<3, 3>(6, 6).into_owned();
    let p_pa = c.fixed_view::<3, 3>(6, 0).into_owned();
    let p_aa = c.fixed_view::<3, 3>(0, 0).into_owned();
    let j = euler_jacobian(e);
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0).copy_from(&p_pp);
    m.fixed_view_mut::<3, 3>(0, 3)
        .copy_from(&(p_pa * j.transpose()));
    m.fixed_view_mut::<3, 3>(3, 0)
        .copy_from(&(j * p_pa.transpose()));
    m.fixed_view_mut::<3, 3>(3, 3)
        .copy_from(&(j * p_aa * j.transpose()));
    m
}

/// Velocity covariance in body axes, and the body-rate variance from the gyro bias.
pub fn velocity_covariance_body(e: &Estimate) -> Matrix6<f64> {
    let r = e.r_nb();
    let p_vv = e.cov_att_vel_pos.fixed_view::<3, 3>(3, 3).into_owned();
    let mut m = Matrix6::zeros();
    m.fixed_view_mut::<3, 3>(0, 0)
        .copy_from(&(r.transpose() * p_vv * r));
    for i in 0..3 {
        m[(3 + i, 3 + i)] = e.gyro_bias_std_radps[i].powi(2);
    }
    m
}

/// 0–100 from the covariance, −1 ("failed": ArduPilot's VISO_QUAL_MIN and
/// PX4's EKF2_EV_QMIN, 0 by default, refuse it) when the estimate is not
/// valid: waiting, aligning, or dead reckoning before the first GPS fix
/// (the position is relative to where the IMU started, and jumps when the
/// origin is set). `100 / (1 + (σ_h/2 m)² + (σ_v/0.5 m/s)² + (σ_yaw/5°)²)`
/// otherwise, so a dead-reckoning estimate loses quality as its σ grows.
pub fn quality(e: &Estimate) -> i8 {
    if matches!(e.mode, NavMode::Waiting | NavMode::Aligning)
        || (e.mode == NavMode::DeadReckoning && e.pos_ned_m.is_none())
    {
        return -1;
    }
    let sh = e.pos_std_ned_m.x.hypot(e.pos_std_ned_m.y);
    let sv = e.vel_std_ned_mps.norm();
    let sy = e.att_std_rpy_rad.z.to_degrees();
    let q = 100.0 / (1.0 + (sh / 2.0).powi(2) + (sv / 0.5).powi(2) + (sy / 5.0).powi(2));
    q.round().clamp(0.0, 100.0) as i8
}

/// Position to send: local NED from the origin, or from the start before the first fix.
fn position(e: &Estimate) -> Vector3<f64> {
    e.pos_ned_m.unwrap_or(e.pos_rel_start_ned_m)
}

pub fn odometry(
    e: &Estimate,
    preset: FramePreset,
    mode: OutputMode,
    est_type: MavEstimatorType,
) -> ODOMETRY_DATA {
    let p = position(e);
    let v_b = e.vel_body_mps();
    let q = e.q_nb.quaternion();
    let nan = f32::NAN;
    let send_pos = mode == OutputMode::Full;
    let send_vel = mode != OutputMode::Attitude;
    let mut pose_cov = upper_triangle(&pose_covariance(e));
    if !send_pos {
        for idx in [0usize, 6, 11] {
            pose_cov[idx] = nan;
        }
    }
    let mut vel_cov = upper_triangle(&velocity_covariance_body(e));
    if !send_vel {
        vel_cov[0] = nan;
    }
    let w = e.angular_rate_body_radps;
    ODOMETRY_DATA {
        time_usec: e.time_us,
        x: if send_pos { p.x as f32 } else { nan },
        y: if send_pos { p.y as f32 } else { nan },
        z: if send_pos { p.z as f32 } else { nan },
        q: [q.w as f32, q.i as f32, q.j as f32, q.k as f32],
        vx: if send_vel { v_b.x as f32 } else { nan },
        vy: if send_vel { v_b.y as f32 } else { nan },
        vz: if send_vel { v_b.z as f32 } else { nan },
        rollspeed: w.x as f32,
        pitchspeed: w.y as f32,
        yawspeed: w.z as f32,
        pose_covariance: pose_cov,
        velocity_covariance: vel_cov,
        frame_id: match preset {
            FramePreset::Px4 => MavFrame::MAV_FRAME_LOCAL_NED,
            FramePreset::ArduPilot => MavFrame::MAV_FRAME_LOCAL_FRD,
        },
        child_frame_id: MavFrame::MAV_FRAME_BODY_FRD,
        reset_counter: e.reset_counter,
        estimator_type: est_type,
        quality: quality(e),
    }
}

/// `VISION_POSITION_ESTIMATE`: NED position and Euler angles, pose covariance.
pub fn vision_position(e: &Estimate) -> VISION_POSITION_ESTIMATE_DATA {
    let p = position(e);
    let (roll, pitch, yaw) = e.euler_rad();
    VISION_POSITION_ESTIMATE_DATA {
        usec: e.time_us,
        x: p.x as f32,
        y: p.y as f32,
        z: p.z as f32,
        roll: roll as f32,
        pitch: pitch as f32,
        yaw: yaw as f32,
        covariance: upper_triangle(&pose_covariance(e)),
        reset_counter: e.reset_counter,
    }
}

/// `VISION_SPEED_ESTIMATE`: NED velocity with its 3×3 covariance (row-major).
pub fn vision_speed(e: &Estimate) -> VISION_SPEED_ESTIMATE_DATA {
    let v = e.vel_ned_mps;
    let c = e.cov_att_vel_pos.fixed_view::<3, 3>(3, 3);
    let mut cov = [0f32; 9];
    for i in 0..3 {
        for j in 0..3 {
            cov[i * 3 + j] = c[(i, j)] as f32;
        }
    }
    VISION_SPEED_ESTIMATE_DATA {
        usec: e.time_us,
        x: v.x as f32,
        y: v.y as f32,
        z: v.z as f32,
        covariance: cov,
        reset_counter: e.reset_counter,
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use nalgebra::{SMatrix, UnitQuaternion};

    fn estimate(yaw_deg: f64) -> Estimate {
        let mut cov = SMatrix::<f64, 9, 9>::zeros();
        for i in 0..9 {
            cov[(i, i)] = [1e-4, 2e-4, 3e-4, 0.01, 0.02, 0.03, 0.25, 0.36, 0.49][i];
        }
        Estimate {
            time_us: 123_456_789,
            mode: NavMode::Navigating,
            q_nb: UnitQuaternion::from_euler_angles(0.0, 0.0, yaw_deg.to_radians()),
            vel_ned_mps: Vector3::new(5.0, 0.0, -1.0),
            pos_ned_m: Some(Vector3::new(10.0, 20.0, -5.0)),
            pos_rel_start_ned_m: Vector3::new(11.0, 21.0, -5.0),
            frame: None,
            gyro_bias_radps: Vector3::zeros(),
            accel_bias_mps2: Vector3::zeros(),
            angular_rate_body_radps: Vector3::new(0.1, 0.2, 0.3),
            gyro_bias_std_radps: Vector3::new(1e-3, 1e-3, 2e-3),
            pos_std_ned_m: Vector3::new(0.5, 0.6, 0.7),
            vel_std_ned_mps: Vector3::new(0.1, 0.14, 0.17),
            att_std_rpy_rad: Vector3::new(0.01, 0.014, 0.017),
            cov_att_vel_pos: cov,
            reset_counter: 3,
            at_rest: false,
        }
    }

    #[test]
    fn velocity_goes_in_body_axes_when_the_vehicle_is_yawed() {
        // Flying north at 5 m/s with the nose east: body velocity is to the left (−y).
        let o = odometry(
            &estimate(90.0),
            FramePreset::Px4,
            OutputMode::Full,
            MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
        );
        assert!(
            (o.vx - 0.0).abs() < 1e-5 && (o.vy + 5.0).abs() < 1e-5 && (o.vz + 1.0).abs() < 1e-5,
            "{o:?}"
        );
        assert_eq!(o.frame_id, MavFrame::MAV_FRAME_LOCAL_NED);
        assert_eq!(o.child_frame_id, MavFrame::MAV_FRAME_BODY_FRD);
        assert_eq!(o.time_usec, 123_456_789);
        assert_eq!(o.reset_counter, 3);
        // Velocity variance rotates too: body x is east (0.02), body y is north (0.01).
        assert!((o.velocity_covariance[0] - 0.02).abs() < 1e-6);
        assert!((o.velocity_covariance[6] - 0.01).abs() < 1e-6);
        let a = odometry(
            &estimate(0.0),
            FramePreset::ArduPilot,
            OutputMode::Full,
            MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
        );
        assert_eq!(a.frame_id, MavFrame::MAV_FRAME_LOCAL_FRD);
    }

    #[test]
    fn covariance_diagonal_is_the_filter_p() {
        let o = odometry(
            &estimate(0.0),
            FramePreset::Px4,
            OutputMode::Full,
            MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
        );
        let d = [0usize, 6, 11, 15, 18, 20];
        let expect = [0.25, 0.36, 0.49, 1e-4, 2e-4, 3e-4];
        for (k, &i) in d.iter().enumerate() {
            assert!(
                (o.pose_covariance[i] as f64 - expect[k]).abs() < 1e-7,
                "{i}"
            );
        }
        assert!((o.velocity_covariance[15] as f64 - 1e-6).abs() < 1e-10);
    }

    #[test]
    fn modes_blank_what_is_not_sent_and_aligning_has_no_quality() {
        let o = odometry(
            &estimate(0.0),
            FramePreset::Px4,
            OutputMode::Attitude,
            MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
        );
        assert!(o.x.is_nan() && o.vx.is_nan());
        assert!(o.q[0].is_finite());
        let mut e = estimate(0.0);
        e.mode = NavMode::Aligning;
        assert_eq!(quality(&e), -1);
        e.mode = NavMode::Navigating;
        assert!(quality(&e) > 50);
        // Dead reckoning: before the first fix (no origin) refused, after
        // an outage graded by σ.
        e.mode = NavMode::DeadReckoning;
        assert!(quality(&e) > 50);
        e.pos_ned_m = None;
        assert_eq!(quality(&e), -1);
    }

    #[test]
    fn upper_triangle_layout() {
        let m = Matrix6::from_fn(|i, j| (10 * i + j) as f64);
        let t = upper_triangle(&m);
        assert_eq!(t[0], 0.0);
        assert_eq!(t[1], 1.0);
        assert_eq!(t[6], 11.0);
        assert_eq!(t[20], 55.0);
    }
}
