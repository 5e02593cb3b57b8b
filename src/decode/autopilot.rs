//! The autopilot's own estimate, for comparison in replay reports (never fed
//! to our estimator): `ATTITUDE` (ZYX Euler, rad), `ATTITUDE_QUATERNION`
//! (w, x, y, z; body FRD → NED), `LOCAL_POSITION_NED` (m, m/s NED) and
//! `GPS_GLOBAL_ORIGIN` (degE7, mm MSL).

use mavlink::dialects::common::{
    ATTITUDE_DATA, ATTITUDE_QUATERNION_DATA, GPS_GLOBAL_ORIGIN_DATA, LOCAL_POSITION_NED_DATA,
};
use nalgebra::{Quaternion, UnitQuaternion, Vector3};

use super::check::{Rejected, check_range, check_vec};
use crate::sample::AutopilotEstimate;

pub fn from_attitude(m: &ATTITUDE_DATA) -> Result<AutopilotEstimate, Rejected> {
    let e = Vector3::new(m.roll as f64, m.pitch as f64, m.yaw as f64);
    check_vec("roll/pitch/yaw", &e, 10.0)?;
    // nalgebra's from_euler_angles(roll, pitch, yaw) = Rz(yaw)·Ry(pitch)·Rx(roll): MAVLink's ZYX convention.
    Ok(AutopilotEstimate::Attitude {
        time_us: m.time_boot_ms as u64 * 1000,
        q_nb: UnitQuaternion::from_euler_angles(e.x, e.y, e.z),
    })
}

pub fn from_attitude_quaternion(
    m: &ATTITUDE_QUATERNION_DATA,
) -> Result<AutopilotEstimate, Rejected> {
    let q = Quaternion::new(m.q1 as f64, m.q2 as f64, m.q3 as f64, m.q4 as f64);
    let n = q.norm();
    if !n.is_finite() || !(0.5..=1.5).contains(&n) {
        return Err(Rejected {
            field: "q1..q4",
            why: "not a unit quaternion",
        });
    }
    Ok(AutopilotEstimate::Attitude {
        time_us: m.time_boot_ms as u64 * 1000,
        q_nb: UnitQuaternion::from_quaternion(q),
    })
}

pub fn from_local_position(m: &LOCAL_POSITION_NED_DATA) -> Result<AutopilotEstimate, Rejected> {
    let pos = Vector3::new(m.x as f64, m.y as f64, m.z as f64);
    let vel = Vector3::new(m.vx as f64, m.vy as f64, m.vz as f64);
    check_vec("x/y/z", &pos, 1e7)?;
    check_vec("vx/vy/vz", &vel, 1000.0)?;
    Ok(AutopilotEstimate::LocalPosition {
        time_us: m.time_boot_ms as u64 * 1000,
        pos_ned_m: pos,
        vel_ned_mps: vel,
    })
}

pub fn from_origin(m: &GPS_GLOBAL_ORIGIN_DATA) -> Result<AutopilotEstimate, Rejected> {
    let (lat_deg, lon_deg) = (m.latitude as f64 / 1e7, m.longitude as f64 / 1e7);
    check_range("latitude", lat_deg, -90.0, 90.0)?;
    check_range("longitude", lon_deg, -180.0, 180.0)?;
    Ok(AutopilotEstimate::Origin {
        lat_deg,
        lon_deg,
        alt_msl_m: m.altitude as f64 / 1000.0,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn yaw_90_rotates_north_to_east() {
        let m = ATTITUDE_DATA {
            time_boot_ms: 5,
            yaw: std::f32::consts::FRAC_PI_2,
            ..Default::default()
        };
        let AutopilotEstimate::Attitude { time_us, q_nb } = from_attitude(&m).unwrap() else {
            panic!()
        };
        assert_eq!(time_us, 5000);
        // Body x (forward) points east in NED.
        let v = q_nb * Vector3::x();
        assert!((v - Vector3::y()).norm() < 1e-6, "{v}");
    }

    #[test]
    fn quaternion_is_w_first() {
        let h = std::f32::consts::FRAC_1_SQRT_2;
        let m = ATTITUDE_QUATERNION_DATA {
            time_boot_ms: 1,
            q1: h,
            q4: h,
            ..Default::default()
        };
        let AutopilotEstimate::Attitude { q_nb, .. } = from_attitude_quaternion(&m).unwrap() else {
            panic!()
        };
        assert!((q_nb * Vector3::x() - Vector3::y()).norm() < 1e-6);
    }
}
