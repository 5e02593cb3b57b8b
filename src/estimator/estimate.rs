//! What the estimator returns on every IMU sample once initialized.

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

use super::earth::LocalFrame;

/// The navigation mode (the `state` column of the estimates CSV).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum NavMode {
    /// Collecting IMU data to detect rest (no estimate yet).
    Waiting,
    /// Coarse alignment done; fine alignment with zero-velocity updates.
    Aligning,
    /// Aligned, with absolute aiding (GPS) fused recently.
    Navigating,
    /// Aligned, without absolute aiding.
    DeadReckoning,
}

impl NavMode {
    pub fn name(self) -> &'static str {
        match self {
            NavMode::Waiting => "waiting",
            NavMode::Aligning => "aligning",
            NavMode::Navigating => "navigating",
            NavMode::DeadReckoning => "dead_reckoning",
        }
    }
}

/// The estimate at one IMU sample.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Estimate {
    /// Boot time of the IMU sample, µs.
    pub time_us: u64,
    pub mode: NavMode,
    /// Attitude, body FRD → NED.
    pub q_nb: UnitQuaternion<f64>,
    pub vel_ned_mps: Vector3<f64>,
    /// Position from the local origin, NED m; `None` before the first GPS fix
    /// (the estimator then only tracks motion relative to where it started).
    pub pos_ned_m: Option<Vector3<f64>>,
    /// Position relative to where the estimator started, NED m (always known).
    pub pos_rel_start_ned_m: Vector3<f64>,
    /// The local frame (origin), when known; see [`Estimate::lat_lon_alt`].
    pub frame: Option<LocalFrame>,
    pub gyro_bias_radps: Vector3<f64>,
    pub accel_bias_mps2: Vector3<f64>,
    /// Bias-corrected body rate, body FRD, rad/s.
    pub angular_rate_body_radps: Vector3<f64>,
    /// 1σ of the gyro bias, body, rad/s (the uncertainty of the corrected body rate).
    pub gyro_bias_std_radps: Vector3<f64>,
    pub pos_std_ned_m: Vector3<f64>,
    pub vel_std_ned_mps: Vector3<f64>,
    /// 1σ of roll, pitch, yaw, rad (small-tilt approximation of the
    /// NED-frame attitude covariance rotated into the heading frame).
    pub att_std_rpy_rad: Vector3<f64>,
    /// Covariance of (δθ NED, δv NED, δp NED), the filter's `P` block.
    pub cov_att_vel_pos: SMatrix<f64, 9, 9>,
    /// Incremented on every reset or jump of the estimate (wraps).
    pub reset_counter: u8,
    /// This sample's window was taken as rest (zero-velocity, zero-rate and
    /// tilt updates; see `estimator::airborne` for what vetoes it).
    pub at_rest: bool,
}

impl Estimate {
    /// ZYX Euler angles (roll, pitch, yaw), rad.
    pub fn euler_rad(&self) -> (f64, f64, f64) {
        self.q_nb.euler_angles()
    }

    /// Velocity in body FRD, m/s.
    pub fn vel_body_mps(&self) -> Vector3<f64> {
        self.q_nb.inverse_transform_vector(&self.vel_ned_mps)
    }

    /// WGS-84 latitude, longitude (deg) and altitude AMSL (m), when the
    /// origin is known (computed on demand: the exact ECEF inverse is not free).
    pub fn lat_lon_alt(&self) -> Option<(f64, f64, f64)> {
        let (frame, pos) = (self.frame?, self.pos_ned_m?);
        let g = frame.to_geodetic(&pos);
        Some((g.lat_rad.to_degrees(), g.lon_rad.to_degrees(), g.alt_m))
    }

    /// Rotation matrix body → NED.
    pub fn r_nb(&self) -> Matrix3<f64> {
        self.q_nb.to_rotation_matrix().into_inner()
    }
}
