//! Magnetometer: 3-axis fusion with earth-field (NED) and body hard-iron
//! bias states, `m_b = R_nbᵀ m_n + b_m + w`; or heading-only fusion when the
//! measured field is disturbed (norm or inclination far from the model — the
//! notes' "large natural or parasitic fluctuations"), so that a disturbance
//! cannot tilt the attitude or corrupt the field states.
//!
//! Samples are averaged down to `fuse_rate_hz` before fusion.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::wrap_pi;
use crate::estimator::core::Core;
use crate::estimator::magfield::EarthField;
use crate::estimator::options::MagOptions;
use crate::estimator::state::{ATT, MAG_B, MAG_N, N, Nominal, skew};
use crate::estimator::update::{AidStatus, Gate, Measurement, Outcome};
use crate::sample::MagSample;

/// Predicted body field: `R_nbᵀ m_n + b_m`.
pub fn predict_mag_body(x: &Nominal) -> Vector3<f64> {
    x.q_nb.inverse_transform_vector(&x.mag_earth_ned_gauss) + x.mag_bias_body_gauss
}

/// 3-axis innovation and Jacobian. With `R = (I + [δθ]×) R̂`,
/// `Rᵀ m_n ≈ R̂ᵀ m_n + R̂ᵀ [m_n]× δθ`, so `H_θ = R̂ᵀ [m_n]×`, `H_mn = R̂ᵀ`, `H_bm = I`.
pub fn mag_3d_measurement(m_b: &Vector3<f64>, x: &Nominal, sigma_gauss: f64) -> Measurement<3> {
    let rt = x.q_nb.to_rotation_matrix().into_inner().transpose();
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, ATT)
        .copy_from(&(rt * skew(&x.mag_earth_ned_gauss)));
    h.fixed_view_mut::<3, 3>(0, MAG_N).copy_from(&rt);
    h.fixed_view_mut::<3, 3>(0, MAG_B)
        .copy_from(&Matrix3::identity());
    Measurement {
        innovation: m_b - predict_mag_body(x),
        h,
        r: SMatrix::<f64, 3, 3>::identity() * (sigma_gauss * sigma_gauss),
    }
}

/// Yaw of `q_nb` (ZYX Euler), rad.
pub fn yaw_of(x: &Nominal) -> f64 {
    let r = x.q_nb.to_rotation_matrix();
    r[(1, 0)].atan2(r[(0, 0)])
}

/// `∂ψ/∂δθ` for ψ = atan2(R₁₀, R₀₀) under the global error `R ← (I+[δθ]×)R`:
/// `[−R₀₀R₂₀, −R₁₀R₂₀, R₀₀² + R₁₀²] / (R₀₀² + R₁₀²)`.
pub fn yaw_jacobian(x: &Nominal) -> Vector3<f64> {
    let r = x.q_nb.to_rotation_matrix();
    let (r00, r10, r20) = (r[(0, 0)], r[(1, 0)], r[(2, 0)]);
    let d = r00 * r00 + r10 * r10;
    Vector3::new(-r00 * r20, -r10 * r20, d) / d
}

/// Heading measured by the magnetometer: level the bias-corrected field with
/// the estimated roll and pitch, `ψ = D − atan2(m_level,y, m_level,x)`.
pub fn mag_heading(
    m_b_corrected: &Vector3<f64>,
    roll: f64,
    pitch: f64,
    declination_rad: f64,
) -> f64 {
    let level = nalgebra::Rotation3::from_euler_angles(roll, pitch, 0.0) * m_b_corrected;
    wrap_pi(declination_rad - level.y.atan2(level.x))
}

/// Heading-only innovation and Jacobian (on the attitude only).
pub fn mag_heading_measurement(
    m_b: &Vector3<f64>,
    x: &Nominal,
    declination_rad: f64,
    sigma_rad: f64,
) -> Measurement<1> {
    let (roll, pitch, _) = x.q_nb.euler_angles();
    let psi_m = mag_heading(&(m_b - x.mag_bias_body_gauss), roll, pitch, declination_rad);
    let mut h = SMatrix::<f64, 1, N>::zeros();
    let j = yaw_jacobian(x);
    for k in 0..3 {
        h[(0, ATT + k)] = j[k];
    }
    Measurement {
        innovation: SVector::<f64, 1>::new(wrap_pi(psi_m - yaw_of(x))),
        h,
        r: SMatrix::<f64, 1, 1>::new(sigma_rad * sigma_rad),
    }
}

/// Is the measured field consistent with the model (norm and inclination)?
pub fn field_consistent(m_n_measured: &Vector3<f64>, model: &EarthField, o: &MagOptions) -> bool {
    let norm = m_n_measured.norm();
    let model_norm = model.ned_gauss.norm();
    if model_norm <= 0.0 || ((norm - model_norm) / model_norm).abs() > o.norm_tolerance {
        return false;
    }
    let incl = (m_n_measured.z / norm).asin();
    (incl - model.inclination_rad).abs() <= o.inclination_tolerance_deg.to_radians()
}

#[derive(Debug, Clone)]
pub struct MagAid {
    pub status_3d: AidStatus,
    pub status_heading: AidStatus,
    /// Samples found disturbed (fused heading-only or skipped).
    pub disturbed: u64,
    opts: MagOptions,
    gate: Gate,
    pub model: Option<EarthField>,
    /// Running mean of the samples since the last fusion.
    sum: Vector3<f64>,
    count: u32,
    window_start_us: Option<u64>,
}

impl MagAid {
    pub fn new(opts: &MagOptions) -> MagAid {
        MagAid {
            status_3d: AidStatus::new("mag_3d"),
            status_heading: AidStatus::new("mag_heading"),
            disturbed: 0,
            opts: opts.clone(),
            gate: Gate::from_sigma(opts.gate_sigma),
            model: None,
            sum: Vector3::zeros(),
            count: 0,
            window_start_us: None,
        }
    }

    pub fn declination_rad(&self) -> f64 {
        if self.opts.declination_source == "config" {
            self.opts.declination_deg.to_radians()
        } else {
            self.model.map(|m| m.declination_rad).unwrap_or(0.0)
        }
    }

    pub fn clear(&mut self) {
        self.sum = Vector3::zeros();
        self.count = 0;
        self.window_start_us = None;
    }

    /// Accumulate a sample; fuse the window mean when the window is full.
    pub fn on_sample(&mut self, core: &mut Core, s: &MagSample) -> Option<Outcome> {
        if !self.opts.enabled {
            return None;
        }
        let start = *self.window_start_us.get_or_insert(s.time_us);
        self.sum += s.field_gauss;
        self.count += 1;
        let period_us = (1e6 / self.opts.fuse_rate_hz) as u64;
        if s.time_us.saturating_sub(start) + period_us / 2 < period_us {
            return None;
        }
        let mean = self.sum / self.count as f64;
        self.clear();
        Some(self.fuse(core, &mean, s.time_us))
    }

    fn fuse(&mut self, core: &mut Core, m_b: &Vector3<f64>, time_us: u64) -> Outcome {
        let m_n_measured = core.x.q_nb * (m_b - core.x.mag_bias_body_gauss);
        let consistent = match &self.model {
            Some(model) => field_consistent(&m_n_measured, model, &self.opts),
            None => true,
        };
        let use_3d = match self.opts.fusion.as_str() {
            "3d" => true,
            "heading" => false,
            _ => consistent,
        };
        if !consistent {
            self.disturbed += 1;
        }
        if use_3d {
            let m = mag_3d_measurement(m_b, &core.x, self.opts.noise_gauss);
            core.fuse(&m, &self.gate, &[], &mut self.status_3d, time_us)
        } else {
            let sigma = self.opts.heading_noise_deg.to_radians();
            let m = mag_heading_measurement(m_b, &core.x, self.declination_rad(), sigma);
            core.fuse(&m, &self.gate, &[], &mut self.status_heading, time_us)
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::aid::jacobian_check::{check, generic_state};

    #[test]
    fn mag_3d_jacobian_matches_finite_differences() {
        let x = generic_state();
        let m = mag_3d_measurement(&Vector3::new(0.1, 0.2, 0.3), &x, 0.01);
        check(&x, predict_mag_body, &m.h, 1e-5);
    }

    #[test]
    fn heading_jacobian_matches_finite_differences() {
        let x = generic_state();
        let m = mag_heading_measurement(&Vector3::new(0.1, 0.2, 0.3), &x, 0.05, 0.1);
        // The heading measurement's H is the Jacobian of the predicted yaw.
        let mut h = m.h;
        for i in 3..N {
            h[(0, i)] = 0.0;
        }
        check(&x, |x| SVector::<f64, 1>::new(yaw_of(x)), &h, 1e-5);
    }

    #[test]
    fn level_heading_from_field_recovers_yaw() {
        // Vehicle yawed 30°, declination 3°: m_n = H(cos D, sin D), Z.
        let d = 3f64.to_radians();
        let m_n = Vector3::new(0.2 * d.cos(), 0.2 * d.sin(), 0.4);
        let q = nalgebra::UnitQuaternion::from_euler_angles(0.1, -0.05, 30f64.to_radians());
        let m_b = q.inverse_transform_vector(&m_n);
        let psi = mag_heading(&m_b, 0.1, -0.05, d);
        assert!(
            (psi - 30f64.to_radians()).abs() < 1e-9,
            "{}",
            psi.to_degrees()
        );
    }
}
