//! Zero-velocity pseudo-measurement while at rest: the notes'
//! initialization trick (`V_m = 0` with a very small σ), used for fine
//! alignment after a static start and again whenever the vehicle rests
//! (after landing). A rejected zero velocity says the vehicle moves after
//! all: the zero-rate and tilt updates of that window then skip
//! (`AidContext::zero_velocity`).

use nalgebra::{Matrix3, SMatrix};

use super::source::{AidContext, AidEvent, AidInput, AidSource};
use super::window::RateLimit;
use crate::estimator::filter::Filter;
use crate::estimator::options::{EstimatorOptions, ZuptOptions};
use crate::estimator::state::{N, Nominal, VEL};
use crate::estimator::update::{AidStatus, Gate, Measurement};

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

#[derive(Debug, Clone)]
pub struct ZeroVelocityAid {
    pub velocity: AidStatus,
    opts: ZuptOptions,
    gate: Gate,
    limit: RateLimit,
}

impl ZeroVelocityAid {
    pub fn new(opts: &ZuptOptions) -> ZeroVelocityAid {
        ZeroVelocityAid {
            velocity: AidStatus::new("zero_velocity"),
            opts: opts.clone(),
            // Rest is already established by the detector: a wide gate only
            // guards against a numerically absurd innovation.
            gate: Gate::from_sigma(10.0),
            limit: RateLimit::new(opts.rate_hz),
        }
    }
}

impl AidSource for ZeroVelocityAid {
    fn from_options(o: &EstimatorOptions) -> ZeroVelocityAid {
        ZeroVelocityAid::new(&o.zupt)
    }

    fn takes(&self, input: &AidInput) -> bool {
        input.quiet().is_some()
    }

    /// Enabled, and the window is rest (the IMU's test, not vetoed).
    fn starting_conditions_passing(&self, input: &AidInput, ctx: &AidContext) -> bool {
        ctx.initialized && self.opts.enabled && input.quiet().is_some_and(|q| q.at_rest)
    }

    /// At most at `zupt.rate_hz`.
    fn fuse(
        &mut self,
        filter: &mut Filter,
        input: &AidInput,
        ctx: &mut AidContext,
    ) -> Option<AidEvent> {
        let q = input.quiet()?;
        if !self.limit.ready(q.time_us) {
            return None;
        }
        let m = zero_velocity_measurement(filter.x(), self.opts.velocity_noise_mps);
        let o = filter.fuse(&m, &self.gate, &[], &mut self.velocity, q.time_us);
        ctx.zero_velocity = Some(o);
        None
    }

    fn statuses(&self, f: &mut dyn FnMut(&AidStatus)) {
        f(&self.velocity);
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
    fn zero_velocity_jacobian_matches_finite_differences() {
        let x = generic_state();
        let m = zero_velocity_measurement(&x, 0.01);
        check(&x, |x| x.vel_ned_mps, &m.h, 1e-6);
    }
}
