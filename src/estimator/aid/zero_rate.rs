//! Zero-angular-rate pseudo-measurement while at rest: it observes the gyro
//! bias directly, since at rest the gyro measures `b_g + R_nbᵀ ω_ie`. It runs
//! on the windows whose zero velocity was fused (paced by it: at most at
//! `zupt.rate_hz`); a rejected zero velocity means the rate is not the bias.

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::source::{AidContext, AidEvent, AidInput, AidSource};
use crate::estimator::filter::Filter;
use crate::estimator::options::EstimatorOptions;
use crate::estimator::state::{ATT, BG, N, Nominal, skew};
use crate::estimator::update::{AidStatus, Gate, Measurement, Outcome};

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
pub struct ZeroRateAid {
    pub angular_rate: AidStatus,
    enabled: bool,
    noise_radps: f64,
    gate: Gate,
}

impl AidSource for ZeroRateAid {
    /// The `[zupt]` section: enabled with the zero velocity.
    fn from_options(o: &EstimatorOptions) -> ZeroRateAid {
        ZeroRateAid {
            angular_rate: AidStatus::new("zero_rate"),
            enabled: o.zupt.enabled,
            noise_radps: o.zupt.angular_rate_noise_radps,
            // As the zero velocity's: rest is established already.
            gate: Gate::from_sigma(10.0),
        }
    }

    fn takes(&self, input: &AidInput) -> bool {
        input.quiet().is_some()
    }

    /// At rest, and this window's zero velocity was fused (not rejected).
    fn starting_conditions_passing(&self, input: &AidInput, ctx: &AidContext) -> bool {
        self.enabled
            && input.quiet().is_some_and(|q| q.at_rest)
            && ctx.zero_velocity.is_some_and(|o| o != Outcome::Rejected)
    }

    fn fuse(
        &mut self,
        filter: &mut Filter,
        input: &AidInput,
        _ctx: &mut AidContext,
    ) -> Option<AidEvent> {
        let q = input.quiet()?;
        let m = zero_rate_measurement(
            &q.mean_gyro_radps,
            filter.x(),
            filter.earth_rate_n(),
            self.noise_radps,
        );
        filter.fuse(&m, &self.gate, &[], &mut self.angular_rate, q.time_us);
        None
    }

    fn statuses(&self, f: &mut dyn FnMut(&AidStatus)) {
        f(&self.angular_rate);
    }

    fn reset(&mut self) {}
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::aid::jacobian_check::{check, generic_state};

    #[test]
    fn zero_rate_jacobian_matches_finite_differences() {
        let x = generic_state();
        let we = Vector3::new(5e-5, 0.0, -5e-5);
        let m = zero_rate_measurement(&Vector3::zeros(), &x, &we, 0.001);
        check(&x, |x| predict_gyro_at_rest(x, &we), &m.h, 1e-5);
    }
}
