//! Barometer: altitude from static pressure (ISA), with a slowly drifting
//! bias state — the baro-inertial vertical channel of the notes (§II.3):
//! `z_m = z + b_z + w_z`. Without GPS height the bias is not observable (the
//! notes' example), so it is frozen then, and only the vertical position and
//! velocity are corrected.
//!
//! Samples are averaged down to `fuse_rate_hz` (default 25 Hz; ArduPilot's
//! EKF3 fuses the baro at most every 50 ms, dropping the samples in
//! between). The mean of `n` samples is compared with the height at the mean
//! of their times, from the state history (at a 5 m/s climb, 20 ms are
//! 0.1 m), with its white noise `σ/√n`: the same information as `n` separate
//! updates at a fraction of the cost (a scalar update is ≈ 8 000
//! instructions; fused one by one at 50 Hz, the baro took 12 % of a replay).
//!
//! A baro rejected by the gate for `reset_after_s` with no window fused in
//! between (a pressure step: weather, a door, a sensor fault; spikes
//! interleave with fused windows and never get there) is reset, counted
//! and logged, as the GPS is: with GPS height fused, the bias takes the
//! step (the height is the GPS's); without it the baro is the only height
//! reference, and the height is reset to it (a jump of the estimate, which
//! bumps the reset counter). Without this a step beyond the gate would be
//! rejected for good: the bias random walk (0.01 m/√s) never lets the gate
//! open again.

use nalgebra::{SMatrix, SVector, Vector3};

use tracing::warn;

use super::source::{AidContext, AidEvent, AidInput, AidSource};
use super::window::SampleWindow;
use crate::estimator::filter::Filter;
use crate::estimator::options::{BaroOptions, EstimatorOptions};
use crate::estimator::state::{BBARO, N, Nominal, POS};
use crate::estimator::update::{AidStatus, Gate, Measurement, Outcome};
use crate::sample::BaroSample;

/// ISA pressure altitude (ICAO standard atmosphere, troposphere):
/// `h = T₀/L · (1 − (p/p₀)^(R L / g₀))`, with T₀ = 288.15 K, L = 6.5 K/km,
/// p₀ = 101 325 Pa, R L / g₀ = 0.190 263.
pub fn pressure_altitude_m(pressure_pa: f64) -> f64 {
    44_330.769 * (1.0 - (pressure_pa / 101_325.0).powf(0.190_263))
}

/// Predicted barometric altitude: `alt_ref − p_d + b_baro`.
pub fn predict_baro_alt(x: &Nominal, alt_ref_m: f64) -> f64 {
    alt_ref_m - x.pos_ned_m.z + x.baro_bias_m
}

/// Innovation and Jacobian of a barometric altitude.
pub fn baro_measurement(
    alt_baro_m: f64,
    x: &Nominal,
    alt_ref_m: f64,
    sigma_m: f64,
) -> Measurement<1> {
    let mut h = SMatrix::<f64, 1, N>::zeros();
    h[(0, POS + 2)] = -1.0;
    h[(0, BBARO)] = 1.0;
    Measurement {
        innovation: SVector::<f64, 1>::new(alt_baro_m - predict_baro_alt(x, alt_ref_m)),
        h,
        r: SMatrix::<f64, 1, 1>::new(sigma_m * sigma_m),
    }
}

/// The σ of the mean of `n` baro altitudes: `noise/√n` for the white noise.
/// Near the ground (take-off and landing, within
/// `ground_effect_height_m` of the last rest and 5 s of leaving it) the rotor
/// wash raises the static pressure and the baro reads low, by ≈ 2 m on the
/// PX4 cubeorange take-off; that error is added as noise, not averaged down
/// (it is the same in every sample of a window),
/// `σ = √(noise²/n + ground_effect_std²)`. (EKF2 uses a one-sided dead zone,
/// EKF2_GND_EFF_DZ; with a noisy baro and no land detector to end it, a dead
/// zone biases the height upward: measured on the mock while trying it (not
/// kept), v_D RMS 0.007 → 0.17 m/s on the air start.)
pub fn measurement_sigma_m(o: &BaroOptions, in_ground_effect: bool, n: u32) -> f64 {
    let white = o.noise_m / f64::from(n.max(1)).sqrt();
    if in_ground_effect {
        white.hypot(o.ground_effect_std_m)
    } else {
        white
    }
}

#[derive(Debug, Clone)]
pub struct BaroAid {
    pub status: AidStatus,
    opts: BaroOptions,
    gate: Gate,
    /// The altitudes (ISA, m) since the last fusion, and their flags.
    window: SampleWindow<f64>,
    window_flags: WindowFlags,
    /// Resets after a long rejection (see the module doc).
    pub resets: u64,
    /// It sank into the rotor-wash zone and has not left it (a landing).
    descended_to_ground: bool,
}

/// A take-off passes through the rotor-wash zone within this long after the
/// last rest, µs.
const GROUND_EFFECT_MAX_US: u64 = 5_000_000;
/// Sinking faster than this into the rotor-wash zone is a landing, m/s.
const LANDING_DESCENT_MPS: f64 = 0.2;

/// Of the samples in a window: near the ground if any sample was, the bias
/// observable only if it was for all (after a break in the stream they
/// include the sample that opens the next window).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
struct WindowFlags {
    near_ground: bool,
    bias_observable: bool,
}

impl WindowFlags {
    const EMPTY: WindowFlags = WindowFlags {
        near_ground: false,
        bias_observable: true,
    };
}

/// What one baro sample led to.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum BaroEvent {
    Fusion(Outcome),
    /// Rejected for `reset_after_s`: the bias (`height: false`) or the
    /// height (`height: true`) was reset so that the baro agrees.
    Reset {
        height: bool,
    },
}

impl BaroAid {
    pub fn new(opts: &BaroOptions) -> BaroAid {
        BaroAid {
            status: AidStatus::new("baro"),
            opts: opts.clone(),
            gate: Gate::from_sigma(opts.gate_sigma),
            window: SampleWindow::new(opts.fuse_rate_hz, 0.0),
            window_flags: WindowFlags::EMPTY,
            resets: 0,
            descended_to_ground: false,
        }
    }

    pub fn clear(&mut self) {
        self.window.clear();
        self.window_flags = WindowFlags::EMPTY;
        self.descended_to_ground = false;
    }

    /// The rotor-wash zone: within `ground_effect_height_m` of the ground
    /// the vehicle last rested on, shortly after that rest (a take-off) or
    /// after descending into it (a landing: rest comes back only once the
    /// autopilot's land detector has confirmed the touchdown). Descending
    /// counts only when the vehicle is known to fly.
    fn near_ground(&mut self, core: &Filter, time_us: u64, in_air: bool) -> bool {
        let ground = core.ground();
        let x = core.x();
        let height_m = ground.map(|(down_m, _)| down_m - x.pos_ned_m.z);
        let in_zone = height_m.is_some_and(|h| h < self.opts.ground_effect_height_m);
        if !in_zone {
            self.descended_to_ground = false;
        } else if in_air && x.vel_ned_mps.z > LANDING_DESCENT_MPS {
            self.descended_to_ground = true;
        }
        let since_rest_us = time_us.saturating_sub(ground.map_or(0, |(_, t)| t));
        in_zone && (since_rest_us < GROUND_EFFECT_MAX_US || self.descended_to_ground)
    }

    /// Add one sample; fuse the window's mean when the sample closes it.
    /// `bias_observable` is false while no GPS height is fused: the bias is
    /// then frozen (Schmidt update).
    pub fn fuse_sample(
        &mut self,
        core: &mut Filter,
        s: &BaroSample,
        bias_observable: bool,
        in_ground_effect: bool,
    ) -> Option<BaroEvent> {
        if !self.opts.enabled {
            return None;
        }
        let alt = pressure_altitude_m(s.pressure_pa);
        let alt_ref = match core.alt_ref_m() {
            Some(a) => a,
            None => {
                // First baro sample before any GPS: it defines z = 0, and
                // with it the bias: the baro's error relative to its own
                // first reading, 0 now, growing by the random walk (the
                // configured initial σ is that of baro − GPS height, set at
                // the first fix). Left at that σ (5 m) as a consider state
                // without GPS, it would take nearly every innovation: the
                // height barely followed the baro (gain P_zz / (P_zz + P_bb + R)).
                let x = core.x();
                core.set_alt_ref(
                    alt + x.pos_ned_m.z - x.baro_bias_m,
                    self.opts.bias_random_walk.powi(2).max(1e-6),
                );
                return None;
            }
        };
        self.window_flags.near_ground |= in_ground_effect;
        self.window_flags.bias_observable &= bias_observable;
        let mean = self.window.push(alt, s.time_us)?;
        let flags = std::mem::replace(&mut self.window_flags, WindowFlags::EMPTY);
        let bias_observable = flags.bias_observable;
        let sigma = measurement_sigma_m(&self.opts, flags.near_ground, mean.count);
        // Innovation and Jacobian at the height of the window's mean time,
        // correction now (the delayed-measurement approximation, as for GPS).
        let mut x = *core.x();
        x.pos_ned_m = core.state_at(mean.time_us).pos_ned_m;
        let meas = baro_measurement(mean.value, &x, alt_ref, sigma);
        let frozen: &[usize] = if bias_observable { &[] } else { &[BBARO] };
        let outcome = core.fuse(&meas, &self.gate, frozen, &mut self.status, s.time_us);
        if outcome == Outcome::Rejected
            && self.status.rejecting_for_s(s.time_us) >= self.opts.reset_after_s
        {
            return Some(self.reset_to_baro(core, meas.innovation[0], bias_observable, sigma));
        }
        Some(BaroEvent::Fusion(outcome))
    }

    /// Make the baro agree with the estimate: `innovation` (measured −
    /// predicted altitude) goes into the bias when GPS height holds the
    /// height, else into the height (`z` is down: `−innovation`).
    fn reset_to_baro(
        &mut self,
        core: &mut Filter,
        innovation_m: f64,
        bias_observable: bool,
        sigma_m: f64,
    ) -> BaroEvent {
        self.resets += 1;
        self.status.rejecting_since_us = None;
        if bias_observable {
            core.reset_baro_bias(
                core.x().baro_bias_m + innovation_m,
                self.opts.initial_bias_std_m.powi(2),
            );
            BaroEvent::Reset { height: false }
        } else {
            let dpos = Vector3::new(0.0, 0.0, -innovation_m);
            core.reset_block(POS + 2, 1, sigma_m * sigma_m);
            core.jump(&dpos, &Vector3::zeros());
            BaroEvent::Reset { height: true }
        }
    }
}

impl AidSource for BaroAid {
    fn from_options(o: &EstimatorOptions) -> BaroAid {
        BaroAid::new(&o.baro)
    }

    fn takes(&self, input: &AidInput) -> bool {
        input.baro().is_some()
    }

    /// Enabled and initialized (the first sample then sets the altitude
    /// reference, if no GPS fix has).
    fn starting_conditions_passing(&self, _input: &AidInput, ctx: &AidContext) -> bool {
        ctx.initialized && self.opts.enabled
    }

    fn fuse(
        &mut self,
        filter: &mut Filter,
        input: &AidInput,
        ctx: &mut AidContext,
    ) -> Option<AidEvent> {
        let s = input.baro()?;
        let near_ground = self.near_ground(filter, s.time_us, ctx.in_air);
        match self.fuse_sample(filter, s, ctx.gps_height_fused, near_ground)? {
            BaroEvent::Fusion(_) => None,
            BaroEvent::Reset { height } => {
                warn!(
                    t_s = s.time_us as f64 * 1e-6,
                    "baro rejected for {} s: {} reset so that the baro agrees",
                    self.opts.reset_after_s,
                    if height {
                        "height (no GPS height)"
                    } else {
                        "baro bias (GPS height holds)"
                    }
                );
                Some(AidEvent::Reset { jump: height })
            }
        }
    }

    fn statuses(&self, f: &mut dyn FnMut(&AidStatus)) {
        f(&self.status);
    }

    fn reset(&mut self) {
        self.clear();
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::estimator::Estimator;
    use crate::estimator::aid::jacobian_check::imu_at_rest;
    use crate::estimator::aid::jacobian_check::{check, generic_state};
    use crate::sample::{MagSample, Sample};

    /// At rest for `rest_s` (200 Hz IMU, 50 Hz baro and mag, no GPS), then
    /// the baro reads `step_m` higher for `step_s`: (baro resets, reset
    /// counter, the estimate's height above the start at the end, m).
    fn baro_step_at_rest(step_m: f64, step_s: f64) -> (u64, u8, f64) {
        let mut cfg = crate::config::Config::embedded_default();
        // No rotor-wash noise: the baro at its own 0.5 m σ while at rest.
        cfg.estimator.baro.ground_effect_std_m = 0.0;
        let mut est = Estimator::new(&cfg.estimator_options());
        let p0 = 95_000.0;
        // ISA near 95 kPa: dh/dp = −1 / (ρ g), ρ ≈ 1.14 kg/m³.
        let dp_per_m = -1.14 * 9.81;
        let (rest_s, total_s) = (30.0, 30.0 + step_s);
        let mut last = None;
        for k in 0..(total_s * 200.0) as u64 {
            let t = 1_000_000 + k * 5_000;
            last = est.process(&imu_at_rest(t)).or(last);
            if k % 4 == 0 {
                let stepped = (k as f64 / 200.0) >= rest_s;
                est.process(&Sample::Baro(BaroSample {
                    time_us: t,
                    pressure_pa: p0 + if stepped { step_m * dp_per_m } else { 0.0 },
                    temperature_c: None,
                }));
                est.process(&Sample::Mag(MagSample {
                    time_us: t,
                    field_gauss: Vector3::new(0.2, 0.0, 0.4),
                }));
            }
        }
        let e = last.expect("aligned at rest");
        assert!(e.pos_rel_start_ned_m.iter().all(|v| v.is_finite()));
        (
            est.baro_resets(),
            est.reset_counter(),
            -e.pos_rel_start_ned_m.z,
        )
    }

    #[test]
    fn without_gps_a_baro_step_beyond_the_gate_resets_the_height_to_the_baro() {
        // Without GPS the baro is the only height reference. 20 m at once is
        // far outside the gate: rejected, then after
        // baro.reset_after_s (7 s) the height is reset to the baro, counted,
        // and the reset counter bumped (the estimate jumped).
        let (resets, counter, up_m) = baro_step_at_rest(20.0, 15.0);
        assert_eq!((resets, counter), (1, 1));
        assert!((up_m - 20.0).abs() < 0.5, "height {up_m} m");
        // Before reset_after_s it is only rejected.
        let (resets, counter, up_m) = baro_step_at_rest(20.0, 5.0);
        assert_eq!((resets, counter), (0, 0));
        assert!(up_m.abs() < 0.5, "height {up_m} m");
    }

    #[test]
    fn isa_altitude_reference_points() {
        assert!(pressure_altitude_m(101_325.0).abs() < 1e-9);
        // ISA: 89 874.6 Pa at 1000 m, 79 495.2 Pa at 2000 m.
        assert!((pressure_altitude_m(89_874.6) - 1000.0).abs() < 0.5);
        assert!((pressure_altitude_m(79_495.2) - 2000.0).abs() < 1.0);
    }

    #[test]
    fn near_the_ground_the_rotor_wash_error_is_added_as_noise() {
        let opts = BaroOptions {
            enabled: true,
            estimate_bias: true,
            noise_m: 0.5,
            bias_random_walk: 0.01,
            initial_bias_std_m: 5.0,
            gate_sigma: 5.0,
            ground_effect_std_m: 2.0,
            ground_effect_height_m: 2.0,
            fuse_rate_hz: 25.0,
            reset_after_s: 7.0,
        };
        assert_eq!(measurement_sigma_m(&opts, false, 1), 0.5);
        assert!((measurement_sigma_m(&opts, true, 1) - 4.25f64.sqrt()).abs() < 1e-12);
        // The white noise of a mean of 4 halves; the rotor-wash error does not.
        assert_eq!(measurement_sigma_m(&opts, false, 4), 0.25);
        assert!((measurement_sigma_m(&opts, true, 4) - 4.0625f64.sqrt()).abs() < 1e-12);
    }

    #[test]
    fn baro_jacobian_matches_finite_differences() {
        let x = generic_state();
        let m = baro_measurement(500.0, &x, 480.0, 0.5);
        check(
            &x,
            |x| SVector::<f64, 1>::new(predict_baro_alt(x, 480.0)),
            &m.h,
            1e-6,
        );
    }
}
