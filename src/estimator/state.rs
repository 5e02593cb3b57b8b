//! The filter's state: the nominal (full) state and the layout of the error
//! state whose covariance the Kalman filter carries.
//!
//! Error-state convention (multiplicative, Hamilton quaternions, as Solà,
//! "Quaternion kinematics for the error-state Kalman filter", 2017, §7 with a
//! *global* attitude error): the true attitude is `q_nb = Exp(δθ) ⊗ q̂_nb`,
//! i.e. `R_nb = (I + [δθ]×) R̂_nb`, with `δθ` expressed in NED. A yaw error is
//! then just `δθ_d`, whatever the tilt. The other states are additive.

use nalgebra::{Matrix3, SMatrix, SVector, UnitQuaternion, Vector3};

/// Error-state dimension.
pub const N: usize = 25;
/// Attitude error δθ, NED, rad.
pub const ATT: usize = 0;
/// Velocity error, NED, m/s.
pub const VEL: usize = 3;
/// Position error, NED, m.
pub const POS: usize = 6;
/// Gyro bias error, body FRD, rad/s.
pub const BG: usize = 9;
/// Accelerometer bias error, body FRD, m/s².
pub const BA: usize = 12;
/// Barometer bias error, m (baro altitude minus true altitude).
pub const BBARO: usize = 15;
/// Earth magnetic field error, NED, gauss.
pub const MAG_N: usize = 16;
/// Magnetometer body (hard-iron) bias error, body FRD, gauss.
pub const MAG_B: usize = 19;
/// Time-correlated GPS position error, NED, m: a first-order Gauss–Markov
/// shaping state (receivers' errors wander over tens of seconds; fusing them
/// as white noise makes the filter overconfident). A noise model, not a
/// quantity of interest: it is left out of the observability analysis.
pub const GPS_ERR: usize = 22;

/// The core (inertial) states whose dynamics couple; the others are random walks.
pub const CORE: usize = 15;

pub type Cov = SMatrix<f64, N, N>;
pub type ErrVec = SVector<f64, N>;

/// Names of the error states, for logs and the observability report.
pub const STATE_NAMES: [&str; N] = [
    "att_n",
    "att_e",
    "att_d",
    "vel_n",
    "vel_e",
    "vel_d",
    "pos_n",
    "pos_e",
    "pos_d",
    "gyro_bias_x",
    "gyro_bias_y",
    "gyro_bias_z",
    "accel_bias_x",
    "accel_bias_y",
    "accel_bias_z",
    "baro_bias",
    "mag_earth_n",
    "mag_earth_e",
    "mag_earth_d",
    "mag_bias_x",
    "mag_bias_y",
    "mag_bias_z",
    "gps_err_n",
    "gps_err_e",
    "gps_err_d",
];

/// The nominal state.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Nominal {
    /// Attitude, body FRD → NED.
    pub q_nb: UnitQuaternion<f64>,
    /// Velocity, NED, m/s.
    pub vel_ned_mps: Vector3<f64>,
    /// Position, NED m from the local origin.
    pub pos_ned_m: Vector3<f64>,
    /// Gyro bias, body FRD, rad/s.
    pub gyro_bias_radps: Vector3<f64>,
    /// Accelerometer bias, body FRD, m/s².
    pub accel_bias_mps2: Vector3<f64>,
    /// Barometer bias, m.
    pub baro_bias_m: f64,
    /// Earth magnetic field, NED, gauss.
    pub mag_earth_ned_gauss: Vector3<f64>,
    /// Magnetometer hard-iron bias, body FRD, gauss.
    pub mag_bias_body_gauss: Vector3<f64>,
    /// Time-correlated GPS position error, NED, m.
    pub gps_err_ned_m: Vector3<f64>,
}

impl Default for Nominal {
    fn default() -> Self {
        Nominal {
            q_nb: UnitQuaternion::identity(),
            vel_ned_mps: Vector3::zeros(),
            pos_ned_m: Vector3::zeros(),
            gyro_bias_radps: Vector3::zeros(),
            accel_bias_mps2: Vector3::zeros(),
            baro_bias_m: 0.0,
            mag_earth_ned_gauss: Vector3::zeros(),
            mag_bias_body_gauss: Vector3::zeros(),
            gps_err_ned_m: Vector3::zeros(),
        }
    }
}

impl Nominal {
    /// Inject an error-state correction (Solà eq. 282, global-error form).
    pub fn inject(&mut self, dx: &ErrVec) {
        let dtheta = dx.fixed_rows::<3>(ATT).into_owned();
        self.q_nb = UnitQuaternion::from_scaled_axis(dtheta) * self.q_nb;
        self.vel_ned_mps += dx.fixed_rows::<3>(VEL);
        self.pos_ned_m += dx.fixed_rows::<3>(POS);
        self.gyro_bias_radps += dx.fixed_rows::<3>(BG);
        self.accel_bias_mps2 += dx.fixed_rows::<3>(BA);
        self.baro_bias_m += dx[BBARO];
        self.mag_earth_ned_gauss += dx.fixed_rows::<3>(MAG_N);
        self.mag_bias_body_gauss += dx.fixed_rows::<3>(MAG_B);
        self.gps_err_ned_m += dx.fixed_rows::<3>(GPS_ERR);
    }

    pub fn is_finite(&self) -> bool {
        // Folded without branches over plain slices: this runs on every IMU
        // sample (nalgebra's matrix iterators cost several times more).
        let fin = |s: &[f64]| s.iter().fold(true, |ok, v| ok & v.is_finite());
        fin(self.q_nb.coords.as_slice())
            & fin(self.vel_ned_mps.as_slice())
            & fin(self.pos_ned_m.as_slice())
            & fin(self.gyro_bias_radps.as_slice())
            & fin(self.accel_bias_mps2.as_slice())
            & self.baro_bias_m.is_finite()
            & fin(self.mag_earth_ned_gauss.as_slice())
            & fin(self.mag_bias_body_gauss.as_slice())
            & fin(self.gps_err_ned_m.as_slice())
    }
}

/// Which error states are estimated; the others are *frozen*: kept in the
/// covariance (their uncertainty still counts in every update) but their
/// Kalman gain rows are zeroed (a Schmidt "consider" update, valid because the
/// covariance update is in Joseph form, which holds for any gain).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct StateMask(pub [bool; N]);

impl StateMask {
    pub fn all() -> StateMask {
        StateMask([true; N])
    }

    pub fn set_block(&mut self, start: usize, len: usize, on: bool) {
        for i in start..start + len {
            self.0[i] = on;
        }
    }

    pub fn is_on(&self, i: usize) -> bool {
        self.0[i]
    }
}

/// The covariance of (δθ, δv, δp), `P[0..9, 0..9]`, copied column by column
/// from the column-major storage (nalgebra's generic view copy goes element
/// by element through a strided iterator; this runs on every IMU sample).
pub fn nav_block(p: &Cov) -> SMatrix<f64, 9, 9> {
    let mut out = SMatrix::<f64, 9, 9>::zeros();
    for (j, col) in out.as_mut_slice().chunks_exact_mut(9).enumerate() {
        col.copy_from_slice(&p.as_slice()[j * N..j * N + 9]);
    }
    out
}

/// `(cos ψ, sin ψ)` of the yaw ψ of the ZYX Euler angles of `r_nb`
/// (`ψ = atan2(R₁₀, R₀₀)`, and 0 at gimbal lock, as nalgebra's
/// `euler_angles`), from the first column: no atan2 and sin/cos on the
/// per-IMU-sample path.
pub fn yaw_cos_sin(r_nb: &Matrix3<f64>) -> (f64, f64) {
    let h = (r_nb[(0, 0)] * r_nb[(0, 0)] + r_nb[(1, 0)] * r_nb[(1, 0)]).sqrt();
    if r_nb[(2, 0)].abs() < 1.0 && h > 0.0 {
        (r_nb[(0, 0)] / h, r_nb[(1, 0)] / h)
    } else {
        (1.0, 0.0)
    }
}

/// `[v]×`, the skew-symmetric cross-product matrix.
pub fn skew(v: &Vector3<f64>) -> Matrix3<f64> {
    Matrix3::new(0.0, -v.z, v.y, v.z, 0.0, -v.x, -v.y, v.x, 0.0)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn nav_block_is_the_top_left_of_p() {
        let p = Cov::from_fn(|i, j| (i * 100 + j) as f64);
        assert_eq!(nav_block(&p), p.fixed_view::<9, 9>(0, 0).into_owned());
    }

    #[test]
    fn yaw_cos_sin_is_that_of_the_euler_yaw() {
        for k in 0..200 {
            let (roll, pitch, yaw) = (
                0.031 * k as f64 - 3.0,
                0.0151 * k as f64 - 1.5,
                0.0313 * k as f64 - 3.1,
            );
            let r = UnitQuaternion::from_euler_angles(roll, pitch, yaw)
                .to_rotation_matrix()
                .into_inner();
            let (_, _, psi) = UnitQuaternion::from_euler_angles(roll, pitch, yaw).euler_angles();
            let (c, s) = yaw_cos_sin(&r);
            assert!(
                (c - psi.cos()).abs() < 1e-12 && (s - psi.sin()).abs() < 1e-12,
                "{k}"
            );
        }
        // Gimbal lock (pitch ±90°): nalgebra's yaw is 0.
        let r = UnitQuaternion::from_euler_angles(0.3, std::f64::consts::FRAC_PI_2, 1.0)
            .to_rotation_matrix()
            .into_inner();
        let (_, _, psi) = nalgebra::Rotation3::from_matrix_unchecked(r).euler_angles();
        let (c, s) = yaw_cos_sin(&r);
        assert!((c - psi.cos()).abs() < 1e-6 && (s - psi.sin()).abs() < 1e-6);
    }
}
