//! Aiding sources, one file each (as PX4 EKF2's `aid_sources/`): each has a
//! *control* part (when to start, fuse, stop, reset) and a *measurement
//! model* — pure functions named after what they return (`*_measurement`,
//! the innovation and the Jacobian `H`). All of them fuse through
//! `Core::fuse`, the one shared update routine.

pub mod baro;
pub mod gps;
pub mod gps_speed;
pub mod mag;
pub mod tilt;
pub mod zero_velocity;

/// Lets a pseudo-measurement through at most once per period.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct RateLimit {
    period_us: u64,
    last_us: Option<u64>,
}

impl RateLimit {
    pub fn new(rate_hz: f64) -> RateLimit {
        RateLimit {
            period_us: (1e6 / rate_hz) as u64,
            last_us: None,
        }
    }

    /// True (and the period restarts) when a period has passed since the last `true`.
    pub fn ready(&mut self, time_us: u64) -> bool {
        if self
            .last_us
            .is_some_and(|t| time_us.saturating_sub(t) < self.period_us)
        {
            return false;
        }
        self.last_us = Some(time_us);
        true
    }

    pub fn clear(&mut self) {
        self.last_us = None;
    }
}

/// Wrap an angle to (−π, π].
pub fn wrap_pi(a: f64) -> f64 {
    let mut a = a % std::f64::consts::TAU;
    if a > std::f64::consts::PI {
        a -= std::f64::consts::TAU;
    } else if a <= -std::f64::consts::PI {
        a += std::f64::consts::TAU;
    }
    a
}

#[cfg(test)]
pub(crate) mod jacobian_check {
    //! Finite-difference check of a measurement Jacobian: perturb the nominal
    //! state by `±ε eᵢ` through the same injection the filter uses, and
    //! compare the central difference of the prediction `h(x)` with `H`'s column.
    use nalgebra::{SMatrix, SVector};

    use crate::estimator::state::{ErrVec, N, Nominal};

    pub fn check<const M: usize>(
        x: &Nominal,
        h_of: impl Fn(&Nominal) -> SVector<f64, M>,
        h: &SMatrix<f64, M, N>,
        tol: f64,
    ) {
        let eps = 1e-6;
        for i in 0..N {
            let mut plus = *x;
            let mut minus = *x;
            let mut d = ErrVec::zeros();
            d[i] = eps;
            plus.inject(&d);
            d[i] = -eps;
            minus.inject(&d);
            let col = (h_of(&plus) - h_of(&minus)) / (2.0 * eps);
            for r in 0..M {
                let err = (col[r] - h[(r, i)]).abs();
                assert!(
                    err < tol * (1.0 + h[(r, i)].abs()),
                    "H[{r},{i}] = {} but finite difference gives {}",
                    h[(r, i)],
                    col[r]
                );
            }
        }
    }

    /// A nominal state with every component non-trivial.
    pub fn generic_state() -> Nominal {
        use nalgebra::{UnitQuaternion, Vector3};
        Nominal {
            q_nb: UnitQuaternion::from_euler_angles(0.3, -0.2, 2.1),
            vel_ned_mps: Vector3::new(3.0, -1.0, 0.5),
            pos_ned_m: Vector3::new(10.0, 20.0, -30.0),
            gyro_bias_radps: Vector3::new(0.01, -0.02, 0.005),
            accel_bias_mps2: Vector3::new(0.1, 0.05, -0.1),
            baro_bias_m: 1.5,
            mag_earth_ned_gauss: Vector3::new(0.21, 0.01, 0.43),
            mag_bias_body_gauss: Vector3::new(0.02, -0.01, 0.03),
            gps_err_ned_m: Vector3::new(0.3, -0.4, 0.8),
        }
    }
}
