//! What the estimator returns on every IMU sample once initialized.

use nalgebra::{Matrix3, SMatrix, UnitQuaternion, Vector3};

use super::earth::LocalFrame;
use super::filter::Filter;
use super::predict;
use super::state::{BG, POS, VEL, nav_block};
use crate::sample::ImuSample;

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

/// What the output needs besides the filter.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OutputContext {
    pub mode: NavMode,
    pub at_rest: bool,
    /// The IMU's own filter delay (`imu.lag_ms`), s.
    pub lag_s: f64,
    /// Interval before the sample `s`, s.
    pub last_imu_dt_s: f64,
    pub reset_counter: u8,
}

/// The estimate at the IMU sample `s`, predicted over the IMU's own lag.
pub fn predicted(filter: &Filter, s: &ImuSample, c: OutputContext) -> Estimate {
    let x = filter.x();
    // Output predictor over the IMU's own lag (`imu.lag_ms`): the state
    // is the vehicle's at t − τ; carry it to t with the current rate and
    // specific force, q ⊗ Exp(ω τ), v + (R f + g) τ, p + v τ + ½ a τ².
    // Integrating each sample over the interval before it already leads
    // by half an interval, so τ = lag − Δt/2 (11 ms of filter delay is
    // 8.5 ms at 200 Hz, 1 ms at 50 Hz); with instantaneous, unfiltered
    // samples (lag 0) τ < 0 takes the lead back out.
    let rate_b = s.gyro_radps - x.gyro_bias_radps;
    let tau = c.lag_s - 0.5 * c.last_imu_dt_s;
    let (q_nb, vel, dpos) = if tau != 0.0 {
        let a_n = x.q_nb * (s.accel_mps2 - x.accel_bias_mps2) + filter.gravity_n();
        (
            x.q_nb * predict::exp_small(&(rate_b * tau)),
            x.vel_ned_mps + a_n * tau,
            x.vel_ned_mps * tau + a_n * (0.5 * tau * tau),
        )
    } else {
        (x.q_nb, x.vel_ned_mps, Vector3::zeros())
    };
    let diag_sqrt = |i: usize| Vector3::new(filter.std(i), filter.std(i + 1), filter.std(i + 2));
    let frame = filter.frame();
    Estimate {
        time_us: s.time_us,
        mode: c.mode,
        q_nb,
        vel_ned_mps: vel,
        pos_ned_m: frame.map(|_| x.pos_ned_m + dpos),
        pos_rel_start_ned_m: x.pos_ned_m + dpos + filter.start_offset_ned_m(),
        frame,
        gyro_bias_radps: x.gyro_bias_radps,
        accel_bias_mps2: x.accel_bias_mps2,
        angular_rate_body_radps: rate_b,
        gyro_bias_std_radps: diag_sqrt(BG),
        pos_std_ned_m: diag_sqrt(POS),
        vel_std_ned_mps: diag_sqrt(VEL),
        att_std_rpy_rad: filter.att_std_rpy(&q_nb),
        cov_att_vel_pos: nav_block(filter.p()),
        reset_counter: c.reset_counter,
        at_rest: c.at_rest,
    }
}
