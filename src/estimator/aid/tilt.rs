//! Accelerometer as an inclinometer: when the vehicle is not accelerating,
//! the specific force is `−g` rotated into the body, `f_b = −R_nbᵀ g_n + b_a`.
//! The notes warn that an inclinometer measures the *apparent* vertical, so
//! this is fused only at rest, or without GPS under low dynamics (with a
//! larger σ that covers the unmodelled accelerations).

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::source::{AidContext, AidEvent, AidInput, AidSource};
use super::window::RateLimit;
use crate::estimator::filter::Filter;
use crate::estimator::options::{EstimatorOptions, TiltOptions};
use crate::estimator::state::{ATT, BA, N, Nominal, skew};
use crate::estimator::update::{AidStatus, Gate, Measurement, Outcome};

/// Predicted specific force when not accelerating.
pub fn predict_specific_force_at_rest(x: &Nominal, gravity_n: &Vector3<f64>) -> Vector3<f64> {
    -x.q_nb.inverse_transform_vector(gravity_n) + x.accel_bias_mps2
}

/// `H_θ = −R̂ᵀ [g_n]×`, `H_ba = I`.
pub fn tilt_measurement(
    mean_accel: &Vector3<f64>,
    x: &Nominal,
    gravity_n: &Vector3<f64>,
    sigma_mps2: f64,
) -> Measurement<3> {
    let rt = x.q_nb.to_rotation_matrix().into_inner().transpose();
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, ATT)
        .copy_from(&(-rt * skew(gravity_n)));
    h.fixed_view_mut::<3, 3>(0, BA)
        .copy_from(&Matrix3::identity());
    Measurement {
        innovation: mean_accel - predict_specific_force_at_rest(x, gravity_n),
        h,
        r: SMatrix::<f64, 3, 3>::identity() * (sigma_mps2 * sigma_mps2),
    }
}

#[derive(Debug, Clone)]
pub struct TiltAid {
    pub status: AidStatus,
    opts: TiltOptions,
    gate: Gate,
    limit: RateLimit,
}

impl TiltAid {
    pub fn new(opts: &TiltOptions) -> TiltAid {
        TiltAid {
            status: AidStatus::new("tilt"),
            opts: opts.clone(),
            gate: Gate::from_sigma(5.0),
            limit: RateLimit::new(opts.rate_hz),
        }
    }
}

impl AidSource for TiltAid {
    fn from_options(o: &EstimatorOptions) -> TiltAid {
        TiltAid::new(&o.tilt)
    }

    fn takes(&self, input: &AidInput) -> bool {
        input.quiet().is_some()
    }

    /// At rest, unless this window's zero velocity was rejected (then the
    /// specific force is not rest's either); or, without GPS, under low
    /// dynamics (`QuietWindow::low_dynamics_without_gps`).
    fn starting_conditions_passing(&self, input: &AidInput, ctx: &AidContext) -> bool {
        let Some(q) = input.quiet() else {
            return false;
        };
        let rest = q.at_rest && ctx.zero_velocity != Some(Outcome::Rejected);
        ctx.initialized && self.opts.enabled && (rest || (!q.at_rest && q.low_dynamics_without_gps))
    }

    /// The window-mean specific force at most at `tilt.rate_hz`; its σ five
    /// times larger under low dynamics than at rest (it covers the
    /// unmodelled accelerations).
    fn fuse(
        &mut self,
        filter: &mut Filter,
        input: &AidInput,
        _ctx: &mut AidContext,
    ) -> Option<AidEvent> {
        let q = input.quiet()?;
        if !self.limit.ready(q.time_us) {
            return None;
        }
        let sigma_scale = if q.at_rest { 1.0 } else { 5.0 };
        let m = tilt_measurement(
            &q.mean_accel_mps2,
            filter.x(),
            filter.gravity_n(),
            self.opts.noise_mps2 * sigma_scale,
        );
        filter.fuse(&m, &self.gate, &[], &mut self.status, q.time_us);
        None
    }

    fn statuses(&self, f: &mut dyn FnMut(&AidStatus)) {
        f(&self.status);
    }

    fn reset(&mut self) {
        self.limit.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::aid::jacobian_check::{check, generic_state};

    #[test]
    fn tilt_jacobian_matches_finite_differences() {
        let x = generic_state();
        let g = Vector3::new(0.0, 0.0, 9.81);
        let m = tilt_measurement(&Vector3::zeros(), &x, &g, 0.1);
        check(&x, |x| predict_specific_force_at_rest(x, &g), &m.h, 1e-5);
    }
}
