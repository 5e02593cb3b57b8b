//! The estimator: hybrid inertial navigation with an error-state
//! (multiplicative) Kalman filter. It knows nothing of MAVLink or sockets: it
//! takes the decoded SI samples (`crate::sample`) in time order and returns an
//! [`Estimate`] on every IMU sample once initialized, so `run` and `replay`
//! share it.
//!
//! Life cycle (`NavMode`): `waiting` (detect rest from the IMU) → coarse
//! alignment (roll/pitch from the mean specific force, gyro bias from the
//! mean rate, heading from the magnetometer with declination) → `aligning`
//! (zero-velocity, zero-rate and tilt updates until the covariance says
//! aligned) → `navigating` / `dead_reckoning` (whether GPS is being fused).
//! Without rest, an air start initializes from GPS velocity and the
//! magnetometer.
//!
//! | module | owns |
//! |---|---|
//! | `state` | nominal state, error-state layout, injection |
//! | `predict` | strapdown integration, covariance propagation (first order / Van Loan) |
//! | `update` | the one measurement update (gate, Joseph form), `AidStatus` |
//! | `filter` | nominal + covariance + history behind `predict`/`fuse`; `filter/surgery`: resets and frame changes |
//! | `aid/*` | one file per aiding source (gps, baro, mag, zero_velocity, zero_rate, tilt) behind one `AidSource` trait, and their registry |
//! | `setup` | states estimated, process noise, floors, rest detector |
//! | `init` | when and how to start: coarse alignment, air start, initial σ |
//! | `origin` | the local origin: set at the first fix, re-anchored on long flights |
//! | `rest` | rest detector and its vetoes |
//! | `mode` | the navigation mode's transitions |
//! | `estimate` | the output, predicted over the IMU's lag |
//! | `counters` | what the estimator counts; reset reasons |
//! | `airborne` | in the air or on the ground (autopilot's word, height) |
//! | `observability` | rank analysis of the linearized model |
//! | `earth`, `magfield` | WGS-84 gravity and geodesy; the WMM |

pub mod aid;
pub mod airborne;
mod counters;
pub mod earth;
mod estimate;
pub mod filter;
pub mod history;
pub mod imu_rate;
mod init;
pub mod magfield;
mod mode;
pub mod observability;
pub mod options;
mod origin;
pub mod predict;
pub mod rest;
pub mod setup;
pub mod state;
pub mod update;
pub mod vibration;

use tracing::warn;

pub use counters::{EstimatorCounters, ResetReason};
pub use estimate::{Estimate, NavMode};
pub use imu_rate::{ImuRate, MIN_IMU_RATE_HZ};
pub use options::EstimatorOptions;
pub use setup::process_noise;

use self::aid::baro::pressure_altitude_m;
use self::aid::{AidContext, AidEvent, AidInput, AidSources, QuietWindow};
use self::airborne::Airborne;
use self::earth::Geodetic;
use self::estimate::OutputContext;
use self::filter::Filter;
use self::init::{HeadingRef, StartClock, StartInputs};
use self::origin::OriginContext;
use self::rest::{RestDetector, WindowStats};
use self::state::{Cov, N, Nominal, POS, StateMask};
use self::update::AidStatus;
use crate::sample::{BaroSample, GpsSample, ImuSample, MagSample, Sample};

/// A longer IMU gap than this resets the estimator, s. (The reorder buffer
/// holds a stamp this far ahead until the samples after it confirm it:
/// `crate::timeline::SUSPECT_AHEAD_US`.)
pub const MAX_IMU_GAP_S: f64 = 1.0;
/// Gaps longer than this are integrated in sub-steps of at most this, s.
const MAX_IMU_STEP_S: f64 = 0.02;
pub struct Estimator {
    opts: EstimatorOptions,
    filter: Filter,
    mode: NavMode,
    rest: RestDetector,
    airborne: Airborne,
    aids: AidSources,
    start: StartClock,
    heading: HeadingRef,
    last_imu: Option<ImuSample>,
    align_started_us: Option<u64>,
    last_mag: Option<MagSample>,
    last_gps: Option<GpsSample>,
    last_baro_alt_m: Option<f64>,
    /// In the air, and on what evidence, as of the latest IMU sample.
    in_air: Option<airborne::InAir>,
    /// Interval before the latest IMU sample, s.
    last_imu_dt_s: f64,
    unobservable: Vec<&'static str>,
    reset_counter: u8,
    pub counters: EstimatorCounters,
    last_reset: Option<ResetReason>,
    /// The too-slow-IMU warning was given (once per run, not per reset).
    warned_slow_imu: bool,
    /// The autopilot's navigation origin, when it said one.
    autopilot_origin: Option<Geodetic>,
}

impl Estimator {
    pub fn new(opts: &EstimatorOptions) -> Estimator {
        let (mask, unobservable) = setup::estimated_states(opts);
        Estimator {
            opts: opts.clone(),
            filter: setup::new_filter(opts, mask),
            mode: NavMode::Waiting,
            rest: setup::new_rest(opts),
            airborne: Airborne::new(&opts.zupt),
            aids: AidSources::new(opts),
            start: StartClock::default(),
            heading: HeadingRef::default(),
            last_imu: None,
            align_started_us: None,
            last_mag: None,
            last_gps: None,
            last_baro_alt_m: None,
            in_air: None,
            last_imu_dt_s: 0.0,
            unobservable,
            reset_counter: 0,
            autopilot_origin: None,
            counters: EstimatorCounters::default(),
            last_reset: None,
            warned_slow_imu: false,
        }
    }

    pub fn mode(&self) -> NavMode {
        self.mode
    }

    pub fn reset_counter(&self) -> u8 {
        self.reset_counter
    }

    pub fn last_reset(&self) -> Option<ResetReason> {
        self.last_reset
    }

    /// States found unobservable for the configured sensors (over a flight).
    pub fn unobservable_states(&self) -> &[&'static str] {
        &self.unobservable
    }

    /// Which states are estimated (true) or frozen, by configuration and
    /// observability (before any update freezes more for itself).
    pub fn static_mask(&self) -> StateMask {
        self.filter.static_mask()
    }

    /// The aiding sources' status records, in registration order.
    pub fn aid_status(&self) -> [AidStatus; aid::STATUS_COUNT] {
        self.aids.statuses()
    }

    /// The GPS receiver latency now in use, ms (the configured one, or
    /// what [`Estimator::set_gps_delay_ms`] set).
    pub fn gps_delay_ms(&self) -> f64 {
        self.opts.gps.delay_ms
    }

    /// Use receiver latency `delay_ms` from now on (learned from the
    /// autopilot's parameters): a value outside the config's own range
    /// (0–1000 ms) or not finite is refused.
    pub fn set_gps_delay_ms(&mut self, delay_ms: f64) -> bool {
        if !(delay_ms.is_finite() && (0.0..=1000.0).contains(&delay_ms)) {
            return false;
        }
        self.opts.gps.delay_ms = delay_ms;
        self.aids.gps.set_delay_ms(delay_ms, &self.opts);
        true
    }

    pub fn gps_resets(&self) -> u64 {
        self.aids.gps.resets
    }

    /// Baro resets after a long rejection (bias or height, see `aid::baro`).
    pub fn baro_resets(&self) -> u64 {
        self.aids.baro.resets
    }

    /// What GPS_RAW_INT `vel` was read as, and how that was decided.
    pub fn gps_speed_meaning(&self) -> String {
        self.aids.gps.speed_meaning.describe()
    }

    /// Magnetometer fusion windows found disturbed (heading-only or skipped).
    pub fn mag_disturbed(&self) -> u64 {
        self.aids.mag.disturbed
    }

    /// The nominal state (for tests and diagnostics).
    pub fn nominal(&self) -> &Nominal {
        self.filter.x()
    }

    /// The error covariance (as of the last propagation).
    pub fn covariance(&self) -> &Cov {
        self.filter.p()
    }

    /// Full reset (e.g. after an autopilot reboot): back to `waiting`.
    pub fn reset(&mut self, reason: ResetReason) {
        warn!(reason = reason.describe(), "estimator reset");
        self.filter = setup::new_filter(&self.opts, self.filter.static_mask());
        self.mode = NavMode::Waiting;
        self.rest.clear();
        self.airborne.on_estimator_reset();
        self.aids.reset();
        self.last_imu = None;
        self.start.clear();
        self.align_started_us = None;
        self.last_mag = None;
        self.last_gps = None;
        self.last_baro_alt_m = None;
        if reason == ResetReason::AutopilotReboot {
            // A rebooted autopilot sets and says its origin anew.
            self.autopilot_origin = None;
        }
        self.bump_reset_counter();
        self.counters.resets += 1;
        self.last_reset = Some(reason);
    }

    fn bump_reset_counter(&mut self) {
        self.reset_counter = self.reset_counter.wrapping_add(1);
        self.counters.jumps += 1;
    }

    /// Process one time-ordered sample; returns an estimate on IMU samples
    /// once initialized.
    pub fn process(&mut self, sample: &Sample) -> Option<Estimate> {
        match sample {
            Sample::Imu(s) => return self.on_imu(s),
            Sample::Baro(s) => self.on_baro(s),
            Sample::Mag(s) => self.on_mag(s),
            Sample::Gps(s) => self.on_gps(s),
            Sample::Vehicle(v) => {
                self.airborne.on_vehicle_state(v);
                if let Some(o) = v.nav_origin {
                    self.autopilot_origin =
                        Some(Geodetic::from_deg(o.lat_deg, o.lon_deg, o.alt_msl_m));
                    self.follow_autopilot_origin();
                }
            }
        }
        self.guard_finite();
        None
    }

    /// Cheap check on every IMU sample (nominal state and variances); the
    /// full covariance is checked by the update routine after every fusion.
    fn guard_finite(&mut self) {
        // A variance must be finite and not negative (every update floors
        // the diagonal at ≥ 0; a negative one means P lost its structure).
        // (0 ≤ v ≤ f64::MAX is false for NaN and ±∞; folded without
        // branches: this runs on every IMU sample.)
        let f = &self.filter;
        let diag_ok = (0..N).fold(true, |ok, i| ok & (0.0..=f64::MAX).contains(&f.variance(i)));
        if !(f.x().is_finite() && diag_ok) {
            self.reset(ResetReason::NonFinite);
        }
    }

    fn on_imu(&mut self, s: &ImuSample) -> Option<Estimate> {
        if !(s.accel_mps2.iter().all(|v| v.is_finite())
            && s.gyro_radps.iter().all(|v| v.is_finite()))
        {
            self.counters.nonfinite_inputs += 1;
            return None;
        }
        self.counters.imu_samples += 1;
        let Some(prev) = self.last_imu else {
            self.last_imu = Some(*s);
            self.start.first_imu_us = Some(s.time_us);
            self.rest.push(s.time_us, s.gyro_radps, s.accel_mps2);
            return None;
        };
        if s.time_us <= prev.time_us {
            self.counters.imu_nonpositive_dt += 1;
            return None;
        }
        let dt = (s.time_us - prev.time_us) as f64 * 1e-6;
        self.last_imu_dt_s = dt;
        if dt > MAX_IMU_GAP_S {
            self.counters.imu_gaps += 1;
            if self.mode != NavMode::Waiting {
                self.reset(ResetReason::ImuGap);
            }
            self.last_imu = Some(*s);
            self.start.first_imu_us = Some(s.time_us);
            return None;
        }
        self.last_imu = Some(*s);
        self.counters
            .imu_rate
            .push_and_warn_if_slow(dt, &mut self.warned_slow_imu);
        self.rest.push(s.time_us, s.gyro_radps, s.accel_mps2);
        // The window statistics, once per sample, for every rest decision.
        let stats = self.rest.stats();
        let at_rest = self.rest_decision(s.time_us, dt, stats.as_ref());

        if self.mode == NavMode::Waiting {
            if at_rest {
                self.airborne.on_rest();
            }
            self.try_initialize(s, at_rest, stats.as_ref());
            return None;
        }

        // Strapdown prediction (sub-stepped over short gaps).
        self.filter.predict_interval(
            prev.time_us,
            s.time_us,
            &s.gyro_radps,
            &s.accel_mps2,
            dt,
            MAX_IMU_STEP_S,
        );
        if let Some(st) = &stats {
            let quiet = QuietWindow {
                time_us: s.time_us,
                mean_gyro_radps: st.mean_gyro,
                mean_accel_mps2: st.mean_accel,
                at_rest,
                low_dynamics_without_gps: !at_rest
                    && self.mode == NavMode::DeadReckoning
                    && rest::low_dynamics_without_gps(&self.filter, st, &self.opts),
            };
            self.run_aids(&AidInput::Quiet(&quiet));
        }
        if at_rest {
            self.filter.set_ground_here(s.time_us);
            self.airborne.on_rest();
        }
        self.update_mode(s.time_us, at_rest);
        self.guard_finite();
        if self.mode == NavMode::Waiting {
            return None;
        }
        self.counters.estimates += 1;
        Some(self.estimate(s, at_rest))
    }

    /// Rest over the window ending at `time_us`: the IMU's test passes and
    /// no veto overrules it (counted, with the interval `dt` before it).
    fn rest_decision(&mut self, time_us: u64, dt: f64, stats: Option<&WindowStats>) -> bool {
        let aligned = self.mode != NavMode::Waiting;
        if aligned {
            let x = self.filter.x();
            self.airborne
                .on_estimate_height(time_us, -x.pos_ned_m.z, self.filter.std(POS + 2));
        }
        // Asked on every sample: the take-off latch follows the height.
        let in_air = self.airborne.in_air(time_us);
        self.in_air = in_air;
        if let Some(st) = stats
            && in_air.is_none()
            && self.airborne.autopilot_says_on_ground(time_us)
        {
            self.rest.observe_ground_window(st);
        }
        let gravity = self.filter.gravity_mps2();
        let Some(st) = stats.filter(|st| self.rest.is_rest(st, gravity)) else {
            return false;
        };
        let inputs = rest::VetoInputs {
            filter: &self.filter,
            aligned,
            in_air,
            last_gps: self.last_gps.as_ref(),
            opts: &self.opts,
        };
        let dt_us = (dt * 1e6).round() as u64;
        match rest::veto(st, time_us, &inputs) {
            None => {
                self.counters.rest_us += dt_us;
                true
            }
            Some(v) => {
                self.counters.rest_vetoed_us[v.index()] += dt_us;
                false
            }
        }
    }

    /// Give an input to the aiding sources and do what their fusions ask.
    fn run_aids(&mut self, input: &AidInput) {
        let mut ctx = AidContext {
            initialized: self.mode != NavMode::Waiting,
            in_air: self.in_air.is_some(),
            gps_height_fused: self.opts.gps.fuse_height
                && self.aids.gps.pos.since_fused_s(input.time_us()) < self.opts.gps.timeout_s,
            zero_velocity: None,
        };
        let events = self.aids.run(&mut self.filter, input, &mut ctx);
        for event in events.into_iter().flatten() {
            match event {
                AidEvent::SetOrigin(fix) => {
                    let AidInput::Gps(g) = input else { continue };
                    let ctx = self.origin_context();
                    origin::set_origin(
                        &mut self.filter,
                        &mut self.aids,
                        fix,
                        g,
                        ctx,
                        &mut self.heading.declination_used_rad,
                        &self.opts,
                    );
                    self.bump_reset_counter();
                    self.follow_autopilot_origin();
                }
                AidEvent::Located => {
                    let autopilot_frame = self.in_autopilot_frame();
                    if origin::follow_location(&mut self.filter, &self.opts, autopilot_frame) {
                        self.counters.reanchors += 1;
                        self.bump_reset_counter();
                    }
                }
                AidEvent::Reset { jump } => {
                    if jump {
                        self.bump_reset_counter();
                    }
                }
            }
        }
    }

    /// The local frame is (to be) the autopilot's.
    fn in_autopilot_frame(&self) -> bool {
        self.opts.filter.follow_autopilot_origin && self.autopilot_origin.is_some()
    }

    /// Move the frame to the autopilot's origin when it is set elsewhere.
    fn follow_autopilot_origin(&mut self) {
        if let (true, Some(o)) = (
            self.opts.filter.follow_autopilot_origin,
            self.autopilot_origin,
        ) && origin::adopt_autopilot_origin(&mut self.filter, o)
        {
            self.counters.autopilot_origin_moves += 1;
            self.bump_reset_counter();
        }
    }

    fn origin_context(&self) -> OriginContext {
        OriginContext {
            last_baro_alt_m: self.last_baro_alt_m,
            mag_seen: self.last_mag.is_some(),
        }
    }

    fn update_mode(&mut self, time_us: u64, at_rest: bool) {
        let gps_ok = self.aids.gps.pos.since_fused_s(time_us) < self.opts.gps.timeout_s;
        let alignment = mode::Alignment {
            started_us: self.align_started_us,
            yaw_floor_std_rad: self.heading.yaw_floor_std_rad,
        };
        self.mode = mode::next_mode(
            self.mode,
            time_us,
            at_rest,
            gps_ok,
            &self.filter,
            alignment,
            &self.opts,
        );
    }

    fn try_initialize(&mut self, s: &ImuSample, at_rest: bool, stats: Option<&WindowStats>) {
        let kind = self
            .start
            .decide(s, at_rest, self.last_gps, &mut self.aids.gps, &self.opts);
        let Some(kind) = kind else {
            return;
        };
        let inputs = StartInputs {
            last_mag: self.last_mag,
            last_baro_alt_m: self.last_baro_alt_m,
            opts: &self.opts,
        };
        let started = init::start(
            kind,
            &mut self.filter,
            &mut self.aids,
            s,
            stats,
            inputs,
            &mut self.heading,
        );
        if started.origin_set {
            self.bump_reset_counter();
            self.follow_autopilot_origin();
        }
        if started.moving {
            self.airborne.on_air_start();
        }
        self.mode = started.mode;
        self.align_started_us = Some(s.time_us);
    }

    fn on_baro(&mut self, s: &BaroSample) {
        if !s.pressure_pa.is_finite() || s.pressure_pa <= 0.0 {
            self.counters.nonfinite_inputs += 1;
            return;
        }
        let alt_m = pressure_altitude_m(s.pressure_pa);
        self.last_baro_alt_m = Some(alt_m);
        if self.opts.baro.enabled {
            self.airborne.on_baro_altitude(s.time_us, alt_m);
        }
        self.run_aids(&AidInput::Baro(s));
    }

    fn on_mag(&mut self, s: &MagSample) {
        if !s.field_gauss.iter().all(|v| v.is_finite()) {
            self.counters.nonfinite_inputs += 1;
            return;
        }
        self.last_mag = Some(*s);
        self.run_aids(&AidInput::Mag(s));
    }

    fn on_gps(&mut self, s: &GpsSample) {
        if !(s.lat_deg.is_finite() && s.lon_deg.is_finite() && s.alt_msl_m.is_finite()) {
            self.counters.nonfinite_inputs += 1;
            return;
        }
        self.last_gps = Some(*s);
        self.run_aids(&AidInput::Gps(s));
    }

    fn estimate(&self, s: &ImuSample, at_rest: bool) -> Estimate {
        estimate::predicted(
            &self.filter,
            s,
            OutputContext {
                mode: self.mode,
                at_rest,
                lag_s: self.opts.imu.lag_ms * 1e-3,
                last_imu_dt_s: self.last_imu_dt_s,
                reset_counter: self.reset_counter,
            },
        )
    }
}
