//! Zero-velocity and zero-angular-rate pseudo-measurements while at rest:
//! the notes' initialization trick (`V_m = 0` with a very small σ), used for
//! fine alignment after a static start and again whenever the vehicle rests
//! (after landing). The zero-rate update observes the gyro bias directly:
//! at rest the gyro measures `b_g + R_nbᵀ ω_ie`.

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::RateLimit;
use crate::estimator::core::Core;
use crate::estimator::options::ZuptOptions;
use crate::estimator::state::{ATT, BG, N, Nominal, VEL, skew};
use crate::estimator::update::{AidStatus, Gate, Measurement, Outcome};

/// `z = 0 = v + w`.
pub fn zero_velocity_measurement(x: &Nominal, sigma_mps: f64) -> Measurement<3> {
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, VEL)
        .copy_from(&Matrix3::identity());
    Measurement {
        innovation: -x.vel_ned_mps,
        h,
        r: SMatrix::<f64, 3, 3>::identity() * (sigma_mps * sigma_mps),
    }
}

/// Predicted gyro output at rest: `b_g + R_nbᵀ ω_ie`.
pub fn predict_gyro_at_rest(x: &Nominal, earth_rate_n: &Vector3<f64>) -> Vector3<f64> {
    x.gyro_bias_radps + x.q_nb.inverse_transform_vector(earth_rate_n)
}

/// `z = mean gyro = b_g + R̂ᵀ ω_ie + w`; `H_bg = I`, `H_θ = R̂ᵀ [ω_ie]×`.
pub fn zero_rate_measurement(
    mean_gyro: &Vector3<f64>,
    x: &Nominal,
    earth_rate_n: &Vector3<f64>,
    sigma_radps: f64,
) -> Measurement<3> {
    let rt = x.q_nb.to_rotation_matrix().into_inner().transpose();
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, BG)
        .copy_from(&Matrix3::identity());
    h.fixed_view_mut::<3, 3>(0, ATT)
        .copy_from(&(rt * skew(earth_rate_n)));
    Measurement {
        innovation: mean_gyro - predict_gyro_at_rest(x, earth_rate_n),
        h,
        r: SMatrix::<f64, 3, 3>::identity() * (sigma_radps * sigma_radps),
    }
}

#[derive(Debug, Clone)]
pub struct ZeroVelocityAid {
    pub velocity: AidStatus,
    pub angular_rate: AidStatus,
    opts: ZuptOptions,
    gate: Gate,
    limit: RateLimit,
}

impl ZeroVelocityAid {
    pub fn new(opts: &ZuptOptions) -> ZeroVelocityAid {
        ZeroVelocityAid {
            velocity: AidStatus::new("zero_velocity"),
            angular_rate: AidStatus::new("zero_rate"),
            opts: opts.clone(),
            // Rest is already established by the detector: a wide gate only
            // guards against a numerically absurd innovation.
            gate: Gate::from_sigma(10.0),
            limit: RateLimit::new(opts.rate_hz),
        }
    }

    pub fn clear(&mut self) {
        self.limit.clear();
    }

    /// Fuse at `rate_hz` while at rest. `mean_gyro` is the rest window's
    /// mean. A rejected zero velocity skips the zero rate.
    pub fn on_rest(
        &mut self,
        core: &mut Core,
        time_us: u64,
        mean_gyro: &Vector3<f64>,
    ) -> Option<Outcome> {
        if !self.opts.enabled {
            return None;
        }
        if !self.limit.ready(time_us) {
            return None;
        }
        let m = zero_velocity_measurement(&core.x, self.opts.velocity_noise_mps);
        let o = core.fuse(&m, &self.gate, &[], &mut self.velocity, time_us);
        if o == Outcome::Rejected {
            // Moving after all: the rate is not the gyro bias.
            return Some(o);
        }
        let m = zero_rate_measurement(
            mean_gyro,
            &core.x,
            &core.earth_rate_n,
            self.opts.angular_rate_noise_radps,
        );
        core.fuse(&m, &self.gate, &[], &mut self.angular_rate, time_us);
        Some(o)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::aid::jacobian_check::{check, generic_state};

    #[test]
    fn zero_velocity_and_rate_jacobians_match_finite_differences() {
        let x = generic_state();
        let m = zero_velocity_measurement(&x, 0.01);
        check(&x, |x| x.vel_ned_mps, &m.h, 1e-6);
        let we = Vector3::new(5e-5, 0.0, -5e-5);
        let m = zero_rate_measurement(&Vector3::zeros(), &x, &we, 0.001);
        check(&x, |x| predict_gyro_at_rest(x, &we), &m.h, 1e-5);
    }
}
