//! Magnetometer: 3-axis fusion with earth-field (NED) and body hard-iron
//! bias states, `m_b = R_nbᵀ m_n + b_m + w`; or heading-only fusion when the
//! measured field is disturbed (norm or inclination far from the model — the
//! notes' "large natural or parasitic fluctuations"), so that a disturbance
//! cannot tilt the attitude or corrupt the field states.
//!
//! Samples are averaged down to `fuse_rate_hz` before fusion. The mean is
//! valid at the mean of its sample times less `delay_ms`, and it is compared
//! with the attitude of that time from the state history: during a 30 °/s
//! turn a reading 50 ms old is 1.5° behind the current heading.

use nalgebra::{Matrix3, SMatrix, SVector, Vector3};

use super::source::{AidContext, AidEvent, AidInput, AidSource};
use super::window::SampleWindow;
use crate::estimator::earth::wrap_pi;
use crate::estimator::filter::Filter;
use crate::estimator::magfield::{EarthField, parse_date, wmm_field};
use crate::estimator::options::{DeclinationSource, EstimatorOptions, MagFusion, MagOptions};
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

/// Angle of the horizontal part of a NED vector from north, and its gradient
/// `[−v_y, v_x, 0] / (v_x² + v_y²)`.
fn horizontal_angle(v: &Vector3<f64>) -> (f64, Vector3<f64>) {
    let h2 = (v.x * v.x + v.y * v.y).max(1e-12);
    (v.y.atan2(v.x), Vector3::new(-v.y, v.x, 0.0) / h2)
}

/// Heading disagreement of the measured field with magnetic north: the
/// horizontal angle of `R_nb (m_b − b_m)` less the declination. Zero when the
/// attitude and bias are right; the heading-only measurement is `0 = f(x) + w`.
/// The declination is the model's (WMM or configured), not the earth-field
/// state: a disturbed field must not be compared with a state that earlier
/// disturbed samples may have moved.
pub fn heading_disagreement(m_b: &Vector3<f64>, x: &Nominal, declination_rad: f64) -> f64 {
    let v = x.q_nb * (m_b - x.mag_bias_body_gauss);
    wrap_pi(horizontal_angle(&v).0 - declination_rad)
}

/// Heading-only measurement (disturbed field): innovation `−f(x̂)` and the
/// full Jacobian of [`heading_disagreement`]. With `v = R̂ (m_b − b̂)` and `a(v)`
/// the angle gradient: `H_θ = −a(v)ᵀ [v]×` (the global error rotates `v`; its
/// yaw column is 1). The caller keeps tilt out of the gain, so a disturbance
/// can only move the heading. The field is disturbed here, so the bias and
/// earth-field states are not trusted either (they are frozen, and not in
/// `H`): the fixes count as independent, with `heading_noise_deg` (10°).
pub fn mag_heading_measurement(
    m_b: &Vector3<f64>,
    x: &Nominal,
    declination_rad: f64,
    sigma_rad: f64,
) -> Measurement<1> {
    let r = x.q_nb.to_rotation_matrix().into_inner();
    let v = r * (m_b - x.mag_bias_body_gauss);
    let (_, a_v) = horizontal_angle(&v);
    let h_att = -(a_v.transpose() * skew(&v));
    let mut h = SMatrix::<f64, 1, N>::zeros();
    for k in 0..3 {
        h[(0, ATT + k)] = h_att[k];
    }
    Measurement {
        innovation: SVector::<f64, 1>::new(-heading_disagreement(m_b, x, declination_rad)),
        h,
        r: SMatrix::<f64, 1, 1>::new(sigma_rad * sigma_rad),
    }
}

/// States kept out of the heading-only gain: tilt, earth field, body bias.
pub const HEADING_CONSIDER: [usize; 8] = [
    ATT,
    ATT + 1,
    MAG_N,
    MAG_N + 1,
    MAG_N + 2,
    MAG_B,
    MAG_B + 1,
    MAG_B + 2,
];

/// Sensitivity of the levelled magnetic heading [`mag_heading`] to the body
/// bias `b_m` (the heading is computed with `b_m = 0` at alignment, so its
/// error is `J_b δb_m`): with `l = R_rp (m − b)`, `ψ = D − atan2(l_y, l_x)`,
/// `J_b = [−l_y, l_x, 0] R_rp / (l_x² + l_y²)`.
pub fn heading_bias_sensitivity(m_b: &Vector3<f64>, roll: f64, pitch: f64) -> Vector3<f64> {
    let r_rp = nalgebra::Rotation3::from_euler_angles(roll, pitch, 0.0).into_inner();
    let l = r_rp * m_b;
    let h2 = (l.x * l.x + l.y * l.y).max(1e-12);
    (Vector3::new(-l.y, l.x, 0.0).transpose() * r_rp / h2).transpose()
}

/// Heading σ a disturbed field deserves, rad. A disturbance `d` added to the
/// earth field turns its horizontal part by up to `asin(|d| / H)`, but only
/// the yaw-free part of `d` can be seen. A wrong overall scale (an
/// uncalibrated gain: erle reads 18 % weak) changes the norm but neither the
/// inclination nor the heading, so the norm is no evidence; what a scale
/// cannot explain is the inclination change Δi, a disturbance of at least
/// `|m| sin Δi` across the field in the vertical plane. One of that size
/// across it horizontally turns the heading by `|m| sin Δi / H`, i.e.
/// `σ_ψ = sin Δi / cos I`, taken as 1σ. Near motors in flight (PX4
/// cubeorange log: 67° against the model's 58.5°) that is ≈ 16°, and the
/// heading then comes from the gyros rather than from the disturbed field.
pub fn disturbed_heading_sigma_rad(m_n_measured: &Vector3<f64>, model: &EarthField) -> f64 {
    let norm = m_n_measured.norm();
    let cos_i = model.inclination_rad.cos();
    if norm <= 0.0 || cos_i <= 1e-6 {
        return std::f64::consts::PI;
    }
    let incl = (m_n_measured.z / norm).asin();
    ((incl - model.inclination_rad).abs().sin() / cos_i).min(std::f64::consts::PI)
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
    /// Fusion windows found disturbed (fused heading-only or skipped).
    pub disturbed: u64,
    opts: MagOptions,
    gate: Gate,
    pub model: Option<EarthField>,
    /// The samples since the last fusion.
    window: SampleWindow<Vector3<f64>>,
    /// The date the field model is evaluated at (`mag.model_date`).
    model_date: world_magnetic_model::time::Date,
    /// The model before any fix: none with GPS (the location is unknown
    /// until the first fix: the field is then not checked against one, the
    /// earth-field state starts from the measured field, and the declination
    /// is applied at the fix); without GPS, at the configured location.
    default_model: Option<EarthField>,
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
            window: SampleWindow::new(opts.fuse_rate_hz, Vector3::zeros()),
            model_date: parse_date(&opts.model_date)
                .unwrap_or_else(|| parse_date("2026-07-01").expect("valid date")),
            default_model: None,
        }
    }

    /// The field model at this location, when the WMM covers it (else the
    /// model is kept).
    pub fn locate(&mut self, lat_deg: f64, lon_deg: f64, alt_m: f64) {
        if let Some(field) = wmm_field(lat_deg, lon_deg, alt_m, self.model_date) {
            self.model = Some(field);
        }
    }

    pub fn declination_rad(&self) -> f64 {
        if self.opts.declination_source == DeclinationSource::Config {
            self.opts.declination_deg.to_radians()
        } else {
            self.model.map(|m| m.declination_rad).unwrap_or(0.0)
        }
    }

    pub fn clear(&mut self) {
        self.window.clear();
    }

    /// Accumulate a sample; fuse the window mean when the window is full.
    fn on_sample(&mut self, core: &mut Filter, s: &MagSample) -> Option<Outcome> {
        let mean = self.window.push(s.field_gauss, s.time_us)?;
        let valid_us = mean
            .time_us
            .saturating_sub((self.opts.delay_ms * 1e3) as u64);
        Some(self.fuse_field(core, &mean.value, valid_us, s.time_us))
    }

    /// Fuse the field `m_b`, valid at `valid_us`, received at `time_us`.
    fn fuse_field(
        &mut self,
        core: &mut Filter,
        m_b: &Vector3<f64>,
        valid_us: u64,
        time_us: u64,
    ) -> Outcome {
        // The delayed-measurement approximation (as for GPS): innovation and
        // Jacobian at the attitude of the time of validity, correction now.
        let mut x = *core.x();
        x.q_nb = core.state_at(valid_us).q_nb;
        let m_n_measured = x.q_nb * (m_b - x.mag_bias_body_gauss);
        let consistent = match &self.model {
            Some(model) => field_consistent(&m_n_measured, model, &self.opts),
            None => true,
        };
        let use_3d = match self.opts.fusion {
            MagFusion::ThreeD => true,
            MagFusion::Heading => false,
            MagFusion::Auto => consistent,
        };
        if !consistent {
            self.disturbed += 1;
        }
        core.freeze_mag_states(!use_3d);
        if use_3d {
            let m = mag_3d_measurement(m_b, &x, self.opts.noise_gauss);
            core.fuse(&m, &self.gate, &[], &mut self.status_3d, time_us)
        } else {
            let mut sigma = self.opts.heading_noise_deg.to_radians();
            if let Some(model) = &self.model {
                sigma = sigma.max(disturbed_heading_sigma_rad(&m_n_measured, model));
            }
            let m = mag_heading_measurement(m_b, &x, self.declination_rad(), sigma);
            core.fuse(
                &m,
                &self.gate,
                &HEADING_CONSIDER,
                &mut self.status_heading,
                time_us,
            )
        }
    }
}

impl AidSource for MagAid {
    /// The field's delay is counted against the IMU's own lag (see
    /// `aid::source::lag_adjusted_delay_ms`).
    fn from_options(o: &EstimatorOptions) -> MagAid {
        let mut m = o.mag.clone();
        m.delay_ms = super::source::lag_adjusted_delay_ms(m.delay_ms, o);
        let mut aid = MagAid::new(&m);
        if !o.gps.enabled {
            let f = &o.filter;
            aid.default_model = wmm_field(
                f.default_lat_deg,
                f.default_lon_deg,
                f.default_alt_m,
                aid.model_date,
            );
        }
        aid.model = aid.default_model;
        aid
    }

    fn takes(&self, input: &AidInput) -> bool {
        input.mag().is_some()
    }

    fn starting_conditions_passing(&self, _input: &AidInput, ctx: &AidContext) -> bool {
        ctx.initialized && self.opts.enabled
    }

    fn fuse(
        &mut self,
        filter: &mut Filter,
        input: &AidInput,
        _ctx: &mut AidContext,
    ) -> Option<AidEvent> {
        let s = input.mag()?;
        self.on_sample(filter, s);
        None
    }

    fn statuses(&self, f: &mut dyn FnMut(&AidStatus)) {
        f(&self.status_3d);
        f(&self.status_heading);
    }

    fn reset(&mut self) {
        self.clear();
        self.model = self.default_model;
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
        let m_b = Vector3::new(0.1, 0.2, 0.3);
        let m = mag_heading_measurement(&m_b, &x, 0.2, 0.1);
        // H covers the attitude only (the bias is not trusted in a disturbed
        // field): differentiate with the bias held at its nominal value.
        let b0 = x.mag_bias_body_gauss;
        let f = |y: &Nominal| {
            let mut y = *y;
            y.mag_bias_body_gauss = b0;
            SVector::<f64, 1>::new(heading_disagreement(&m_b, &y, 0.2))
        };
        check(&x, f, &m.h, 1e-5);
        // A pure yaw error moves the disagreement one for one.
        assert!((m.h[(0, ATT + 2)] - 1.0).abs() < 1e-12);
    }

    #[test]
    fn disturbed_heading_sigma_ignores_scale_and_yaw_but_not_inclination() {
        let incl = 60f64.to_radians();
        let m_n = Vector3::new(0.25 * incl.cos(), 0.0, 0.25 * incl.sin()) * 2.0;
        let model = EarthField {
            ned_gauss: m_n,
            declination_rad: 0.0,
            inclination_rad: incl,
        };
        // The model turned in yaw and scaled by 0.8: nothing to see.
        let turned = nalgebra::Rotation3::from_euler_angles(0.0, 0.0, 0.7) * m_n * 0.8;
        assert!(disturbed_heading_sigma_rad(&turned, &model) < 1e-9);
        // Inclination 5° steeper: σ = sin 5° / cos 60°.
        let i2 = 65f64.to_radians();
        let steeper = Vector3::new(i2.cos(), 0.0, i2.sin()) * 0.4;
        let want = 5f64.to_radians().sin() / incl.cos();
        assert!((disturbed_heading_sigma_rad(&steeper, &model) - want).abs() < 1e-12);
    }

    #[test]
    fn heading_bias_sensitivity_matches_finite_differences() {
        let m_b = Vector3::new(0.15, -0.08, 0.45);
        let (roll, pitch) = (0.05, -0.03);
        let j = heading_bias_sensitivity(&m_b, roll, pitch);
        for k in 0..3 {
            let mut d = Vector3::zeros();
            d[k] = 1e-6;
            let fd = (mag_heading(&(m_b - d), roll, pitch, 0.0)
                - mag_heading(&(m_b + d), roll, pitch, 0.0))
                / 2e-6;
            // mag_heading(m − b) differentiated in b.
            assert!((fd - j[k]).abs() < 1e-6, "axis {k}: {fd} vs {}", j[k]);
        }
    }

    #[test]
    fn heading_fixes_move_only_the_heading() {
        use crate::estimator::state::{Cov, StateMask};
        use crate::estimator::update::fuse;
        let mut x = generic_state();
        x.mag_bias_body_gauss = Vector3::zeros();
        // The field reads 3° more heading than the state.
        let m_b = (nalgebra::UnitQuaternion::from_euler_angles(0.0, 0.0, -3f64.to_radians())
            * x.q_nb)
            .inverse_transform_vector(&Vector3::new(0.22, 0.0, -0.52));
        let mut p = Cov::identity() * 1e-4;
        p[(ATT + 2, ATT + 2)] = 20f64.to_radians().powi(2);
        let mut mask = StateMask([true; N]);
        for i in HEADING_CONSIDER {
            mask.0[i] = false;
        }
        let mut st = AidStatus::new("t");
        let m = mag_heading_measurement(&m_b, &x, 0.0, 10f64.to_radians());
        let (_, dx) = fuse(
            &mut p,
            &m,
            &Gate::from_sigma(5.0),
            &mask,
            &[0.0; N],
            &mut st,
            0,
        );
        assert!(dx[ATT + 2] < 0.0, "{}", dx[ATT + 2]);
        for i in HEADING_CONSIDER {
            assert_eq!(dx[i], 0.0, "state {i} moved");
        }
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
