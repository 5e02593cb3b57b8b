//! GNSS position and horizontal velocity.
//!
//! - Quality checks before first use (fix type, satellites, reported accuracy,
//!   for a continuous `good_time_s`).
//! - σ from the receiver's `h_acc`/`v_acc`/`vel_acc` (with floors; defaults
//!   when unknown — `eph`/`epv` are DOPs, not metres, and are never used).
//! - Delay compensation: the fix is compared with the state at its time of
//!   validity (timestamp − `delay_ms`) from the state history; the gain comes
//!   from the current covariance and the correction is applied now (the usual
//!   "delayed measurement" approximation: the error state changes little over
//!   the delay).
//! - Glitches: rejected by the gate; rejected continuously for
//!   `reset_after_s` → position (and velocity) reset to GPS, counted.
//! - What `vel` means (`speed`): MAVLink says ground speed, but PX4 with a
//!   DroneCAN GNSS sends the 3-D speed |v| (its uavcan driver sets
//!   `vel_m_s = √(vn² + ve² + vd²)`; the stream forwards it unchanged). Read
//!   as ground speed, a vertical climb becomes a horizontal velocity in the
//!   direction of a noise-driven course. "auto" tells the two apart from the
//!   fixes themselves (`gps_speed`: [`SpeedMeaningDetector`]) and, until it
//!   knows, fuses the mixture of both readings; a speed known to be 3-D is
//!   fused as |v| with its course ([`gps_speed_3d_measurement`]).

use nalgebra::{SMatrix, SVector, Vector2, Vector3};
use tracing::warn;

use super::gps_speed::{
    SPEED_3D_MIN_MPS, SpeedMeaningDetector, configured_speed_meaning, gps_speed_3d_measurement,
    horizontal_velocity,
};
use super::source::{AidContext, AidEvent, AidInput, AidSource};
use crate::estimator::earth::Geodetic;
use crate::estimator::filter::Filter;
use crate::estimator::options::{EstimatorOptions, GpsOptions};
use crate::estimator::state::{GPS_ERR, N, Nominal, POS, VEL};
use crate::estimator::update::{AidStatus, Gate, Measurement, Outcome};
use crate::sample::GpsSample;

/// Why a fix is not usable.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum GpsCheck {
    Ok,
    FixType,
    Satellites,
    Accuracy,
}

pub fn quality_check(s: &GpsSample, o: &GpsOptions) -> GpsCheck {
    if s.fix_type < o.min_fix_type {
        return GpsCheck::FixType;
    }
    if let Some(n) = s.satellites
        && n < o.min_satellites
    {
        return GpsCheck::Satellites;
    }
    if let Some(h) = s.h_acc_m
        && h > o.max_h_acc_m
    {
        return GpsCheck::Accuracy;
    }
    GpsCheck::Ok
}

/// Predicted GPS position: the position plus the time-correlated GPS error.
pub fn predict_gps_position(pos_ned_m: &Vector3<f64>, x: &Nominal) -> Vector3<f64> {
    pos_ned_m + x.gps_err_ned_m
}

/// Position measurement: `z = p + b_gps + w`, `H = [0 0 I 0 … I]`.
/// `predicted_ned_m` is `p + b_gps` at the fix's time of validity.
pub fn gps_position_measurement(
    z_ned_m: &Vector3<f64>,
    predicted_ned_m: &Vector3<f64>,
    sigma_h_m: f64,
    sigma_v_m: f64,
) -> Measurement<3> {
    let mut h = SMatrix::<f64, 3, N>::zeros();
    h.fixed_view_mut::<3, 3>(0, POS)
        .copy_from(&nalgebra::Matrix3::identity());
    h.fixed_view_mut::<3, 3>(0, GPS_ERR)
        .copy_from(&nalgebra::Matrix3::identity());
    let mut r = SMatrix::<f64, 3, 3>::zeros();
    r[(0, 0)] = sigma_h_m * sigma_h_m;
    r[(1, 1)] = sigma_h_m * sigma_h_m;
    r[(2, 2)] = sigma_v_m * sigma_v_m;
    Measurement {
        innovation: z_ned_m - predicted_ned_m,
        h,
        r,
    }
}

/// Horizontal position only (when GPS height is not fused).
pub fn gps_horizontal_position_measurement(
    z_ned_m: &Vector3<f64>,
    predicted_ned_m: &Vector3<f64>,
    sigma_h_m: f64,
) -> Measurement<2> {
    let mut h = SMatrix::<f64, 2, N>::zeros();
    h[(0, POS)] = 1.0;
    h[(1, POS + 1)] = 1.0;
    h[(0, GPS_ERR)] = 1.0;
    h[(1, GPS_ERR + 1)] = 1.0;
    Measurement {
        innovation: Vector2::new(z_ned_m.x - predicted_ned_m.x, z_ned_m.y - predicted_ned_m.y),
        h,
        r: SMatrix::<f64, 2, 2>::identity() * (sigma_h_m * sigma_h_m),
    }
}

/// Horizontal velocity from ground speed and course: `z = v_NE + w`.
pub fn gps_velocity_measurement(
    vel_ne_mps: &Vector2<f64>,
    predicted_vel_ned_mps: &Vector3<f64>,
    sigma_mps: f64,
) -> Measurement<2> {
    let mut h = SMatrix::<f64, 2, N>::zeros();
    h[(0, VEL)] = 1.0;
    h[(1, VEL + 1)] = 1.0;
    Measurement {
        innovation: SVector::<f64, 2>::new(
            vel_ne_mps.x - predicted_vel_ned_mps.x,
            vel_ne_mps.y - predicted_vel_ned_mps.y,
        ),
        h,
        r: SMatrix::<f64, 2, 2>::identity() * (sigma_mps * sigma_mps),
    }
}

#[derive(Debug, Clone)]
pub struct GpsAid {
    pub pos: AidStatus,
    pub vel: AidStatus,
    pub check_failures: [u64; 3],
    pub resets: u64,
    good_since_us: Option<u64>,
    /// The latest fix passed the checks for `good_time_s`.
    ready_now: bool,
    opts: GpsOptions,
    gate: Gate,
    pub speed_meaning: SpeedMeaningDetector,
}

impl GpsAid {
    pub fn new(opts: &GpsOptions) -> GpsAid {
        GpsAid {
            pos: AidStatus::new("gps_pos"),
            vel: AidStatus::new("gps_vel"),
            check_failures: [0; 3],
            resets: 0,
            good_since_us: None,
            ready_now: false,
            opts: opts.clone(),
            gate: Gate::from_sigma(opts.gate_sigma),
            speed_meaning: SpeedMeaningDetector::configured(configured_speed_meaning(opts))
                .with_correlated_error(opts.correlated_error_std_m, opts.correlated_error_time_s),
        }
    }

    /// Keep the fused/rejected/reset counts of `old` (after an estimator
    /// reset), but none of its times.
    pub fn carry_counters_from(&mut self, old: &GpsAid) {
        for (new, old) in [(&mut self.pos, &old.pos), (&mut self.vel, &old.vel)] {
            new.fused = old.fused;
            new.rejected = old.rejected;
            new.invalid = old.invalid;
        }
        self.check_failures = old.check_failures;
        self.resets = old.resets;
        // The same receiver after a reset: what its speed means is still known.
        self.speed_meaning = old.speed_meaning.clone();
    }

    /// The fix's horizontal velocity and σ for the reading of `vel` known so
    /// far, given the estimated vertical velocity (see [`horizontal_velocity`]).
    pub fn horizontal_velocity(
        &self,
        s: &GpsSample,
        sigma_mps: f64,
        vd_mps: f64,
        vd_std_mps: f64,
    ) -> (Vector2<f64>, f64) {
        horizontal_velocity(
            &Vector2::new(s.vel_n_mps, s.vel_e_mps),
            sigma_mps,
            self.speed_meaning.p_3d(),
            vd_mps,
            vd_std_mps,
        )
    }

    pub fn options(&self) -> &GpsOptions {
        &self.opts
    }

    /// Checks passed long enough for this fix to be used.
    pub fn ready(&mut self, s: &GpsSample) -> bool {
        if !self.opts.enabled {
            return false;
        }
        match quality_check(s, &self.opts) {
            GpsCheck::Ok => {}
            fail => {
                self.check_failures[fail as usize - 1] += 1;
                self.good_since_us = None;
                return false;
            }
        }
        let since = *self.good_since_us.get_or_insert(s.time_us);
        s.time_us.saturating_sub(since) as f64 * 1e-6 >= self.opts.good_time_s
    }

    pub fn sigmas(&self, s: &GpsSample) -> (f64, f64, f64) {
        let o = &self.opts;
        (
            s.h_acc_m.unwrap_or(o.default_h_acc_m).max(o.min_pos_std_m),
            s.v_acc_m.unwrap_or(o.default_v_acc_m).max(o.min_pos_std_m),
            s.vel_acc_mps
                .unwrap_or(o.default_vel_acc_mps)
                .max(o.min_vel_std_mps),
        )
    }

    /// Time of validity of a fix, µs.
    pub fn validity_us(&self, s: &GpsSample) -> u64 {
        s.time_us
            .saturating_sub((self.opts.delay_ms * 1000.0) as u64)
    }

    /// Fuse a fix that passed the checks: position, then velocity (or the
    /// 3-D speed), at the fix's time of validity.
    fn fuse_fix(&mut self, core: &mut Filter, s: &GpsSample) -> AidEvent {
        let fix = Geodetic::from_deg(s.lat_deg, s.lon_deg, s.alt_msl_m);
        let Some(frame) = core.frame() else {
            return AidEvent::SetOrigin(fix);
        };
        let z = frame.to_ned(&fix);
        let t_valid = self.validity_us(s);
        let past = core.state_at(t_valid);
        let (sh, sv, svel) = self.sigmas(s);
        let predicted = predict_gps_position(&past.pos_ned_m, core.x());
        // The correlated part of the error is carried by the GPS error
        // states; the measurement noise is the white remainder.
        let (wh, wv) = (
            (sh * self.opts.white_noise_fraction).max(self.opts.min_pos_std_m),
            (sv * self.opts.white_noise_fraction).max(self.opts.min_pos_std_m),
        );
        let pos_outcome = if self.opts.fuse_height {
            let m = gps_position_measurement(&z, &predicted, wh, wv);
            core.fuse(&m, &self.gate, &[], &mut self.pos, s.time_us)
        } else {
            let m = gps_horizontal_position_measurement(&z, &predicted, wh);
            core.fuse(&m, &self.gate, &[], &mut self.pos, s.time_us)
        };
        // The state at the fix's time, now with the position fused.
        let past = core.state_at(t_valid);
        let vd_std = core.std(VEL + 2);
        let speed = s.vel_n_mps.hypot(s.vel_e_mps);
        // Only fixes whose position passed the gate make the detector's
        // track: a glitch would fake a velocity.
        if pos_outcome == Outcome::Fused
            && let Some(m) = self.speed_meaning.observe(
                t_valid,
                s.lat_deg.to_radians(),
                s.lon_deg.to_radians(),
                wh,
                if s.vel_valid { speed } else { f64::NAN },
                svel,
                past.vel_ned_mps.z,
                vd_std,
            )
        {
            warn!(
                meaning = m.describe(),
                fixes = self.speed_meaning.evidence_fixes,
                "GPS_RAW_INT vel read as {} from the fixes themselves \
                 (set gps.speed to \"horizontal\" or \"3d\" to skip the detection)",
                m.describe()
            );
        }
        if s.vel_valid {
            if self.speed_meaning.p_3d() >= 1.0
                && past.vel_ned_mps.norm() >= SPEED_3D_MIN_MPS
                && speed > 0.0
            {
                // Known 3-D speed and a speed the root is well-behaved at:
                // fuse |v| itself (it informs v_D too) and the course.
                let course = Vector2::new(s.vel_n_mps, s.vel_e_mps) / speed;
                let m = gps_speed_3d_measurement(speed, &course, &past.vel_ned_mps, svel);
                core.fuse(&m, &self.gate, &[], &mut self.vel, s.time_us);
            } else {
                let (v_ne, sigma) = self.horizontal_velocity(s, svel, past.vel_ned_mps.z, vd_std);
                let m = gps_velocity_measurement(&v_ne, &past.vel_ned_mps, sigma);
                core.fuse(&m, &self.gate, &[], &mut self.vel, s.time_us);
            }
        }
        // Not fused for `reset_after_s` (a long glitch, or the first fixes
        // after an outage) and still rejected: reset to GPS.
        let reset_after = self.opts.reset_after_s;
        let stale = |st: &AidStatus| {
            st.last_rejected_us == Some(s.time_us) && st.since_fused_s(s.time_us) >= reset_after
        };
        if stale(&self.pos) || stale(&self.vel) {
            self.reset_to_fix(core, &z, &past.pos_ned_m, s, sh, sv, svel);
            warn!(
                t_s = s.time_us as f64 * 1e-6,
                "GPS rejected for too long: position reset to GPS"
            );
            return AidEvent::Reset { jump: true };
        }
        AidEvent::Located
    }

    /// Reset position (and horizontal velocity, when valid) to the fix. The
    /// motion since the fix's time of validity is kept.
    #[allow(clippy::too_many_arguments)]
    fn reset_to_fix(
        &mut self,
        core: &mut Filter,
        z: &Vector3<f64>,
        past_pos: &Vector3<f64>,
        s: &GpsSample,
        sh: f64,
        sv: f64,
        svel: f64,
    ) {
        let dpos = z - past_pos;
        core.reset_block(POS, 2, sh * sh);
        core.reset_block(POS + 2, 1, sv * sv);
        core.reset_gps_error(
            self.opts.correlated_error_std_m.powi(2),
            self.opts.correlated_error_std_v_m.powi(2),
        );
        let mut dvel = Vector3::zeros();
        if s.vel_valid {
            let vd_std = core.std(VEL + 2);
            let v = core.x().vel_ned_mps;
            let (v_ne, sigma) = self.horizontal_velocity(s, svel, v.z, vd_std);
            dvel.x = v_ne.x - v.x;
            dvel.y = v_ne.y - v.y;
            core.reset_block(VEL, 2, sigma * sigma);
        }
        core.jump(&dpos, &dvel);
        self.pos.rejecting_since_us = None;
        self.vel.rejecting_since_us = None;
        self.resets += 1;
    }
}

impl GpsAid {
    /// A receiver latency learned while running (the autopilot's own
    /// parameter, e.g. PX4's EKF2_GPS_DELAY), counted against the IMU's lag
    /// as at construction. Fixes already fused stay as they were.
    pub fn set_delay_ms(&mut self, delay_ms: f64, o: &EstimatorOptions) {
        self.opts.delay_ms = super::source::lag_adjusted_delay_ms(delay_ms, o);
    }
}

impl AidSource for GpsAid {
    /// The receiver latency is counted against the IMU's own lag (see
    /// `aid::source::lag_adjusted_delay_ms`).
    fn from_options(o: &EstimatorOptions) -> GpsAid {
        let mut g = o.gps.clone();
        g.delay_ms = super::source::lag_adjusted_delay_ms(g.delay_ms, o);
        GpsAid::new(&g)
    }

    fn takes(&self, input: &AidInput) -> bool {
        input.gps().is_some()
    }

    /// Every fix counts for the checks' `good_time_s`, initialized or not.
    fn observe(&mut self, input: &AidInput, _ctx: &AidContext) {
        if let Some(s) = input.gps() {
            self.ready_now = self.ready(s);
        }
    }

    /// Enabled, and the checks passed continuously for `good_time_s` (the
    /// same test goes on per fix: a failed check restarts `good_time_s`).
    fn starting_conditions_passing(&self, _input: &AidInput, ctx: &AidContext) -> bool {
        ctx.initialized && self.ready_now
    }

    fn fuse(
        &mut self,
        filter: &mut Filter,
        input: &AidInput,
        _ctx: &mut AidContext,
    ) -> Option<AidEvent> {
        input.gps().map(|s| self.fuse_fix(filter, s))
    }

    fn statuses(&self, f: &mut dyn FnMut(&AidStatus)) {
        f(&self.pos);
        f(&self.vel);
    }

    /// A new aid (its timers are on the old boot clock), keeping the counters.
    fn reset(&mut self) {
        let old = std::mem::replace(self, GpsAid::new(&self.opts.clone()));
        self.carry_counters_from(&old);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::aid::jacobian_check::{check, generic_state};

    #[test]
    fn gps_jacobians_match_finite_differences() {
        let x = generic_state();
        let z = Vector3::new(1.0, 2.0, 3.0);
        let m = gps_position_measurement(&z, &predict_gps_position(&x.pos_ned_m, &x), 1.0, 2.0);
        check(&x, |x| predict_gps_position(&x.pos_ned_m, x), &m.h, 1e-6);
        let m =
            gps_horizontal_position_measurement(&z, &predict_gps_position(&x.pos_ned_m, &x), 1.0);
        check(
            &x,
            |x| predict_gps_position(&x.pos_ned_m, x).xy(),
            &m.h,
            1e-6,
        );
        let m = gps_velocity_measurement(&Vector2::new(1.0, 2.0), &x.vel_ned_mps, 0.3);
        check(
            &x,
            |x| Vector2::new(x.vel_ned_mps.x, x.vel_ned_mps.y),
            &m.h,
            1e-6,
        );
    }
}
