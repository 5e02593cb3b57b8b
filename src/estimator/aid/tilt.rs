//! Accelerometer as an inclinometer: when the vehicle is not accelerating,
//! the specific force is `−g` rotated into the body, `f_b = −R_nbᵀ g_n + b_a`.
//! The notes warn that an inclinometer measures the *apparent* vertical, so
//! this is fused only at rest, or without GPS under low dynamics (with a
//! larger σ that covers the unmodelled accelerations).

use nalgebra::{Matrix3, SMatrix, Vector3};

use super::RateLimit;
use crate::estimator::core::Core;
use crate::estimator::options::TiltOptions;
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

    pub fn clear(&mut self) {
        self.limit.clear();
    }

    /// Fuse the window-mean specific force, σ scaled by `sigma_scale`.
    pub fn on_quiet(
        &mut self,
        core: &mut Core,
        time_us: u64,
        mean_accel: &Vector3<f64>,
        sigma_scale: f64,
    ) -> Option<Outcome> {
        if !self.opts.enabled {
            return None;
        }
        if !self.limit.ready(time_us) {
            return None;
        }
        let m = tilt_measurement(
            mean_accel,
            &core.x,
            &core.gravity_n,
            self.opts.noise_mps2 * sigma_scale,
        );
        Some(core.fuse(&m, &self.gate, &[], &mut self.status, time_us))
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
