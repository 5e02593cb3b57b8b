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
//! | `core` | nominal + covariance + history, `predict`/`fuse` |
//! | `aid/*` | one file per aiding source: gps, baro, mag, zero_velocity, tilt |
//! | `rest` | rest detector |
//! | `airborne` | in the air or on the ground (autopilot's word, height) |
//! | `observability` | rank analysis of the linearized model |
//! | `earth`, `magfield` | WGS-84 gravity and geodesy; the WMM |

pub mod aid;
pub mod airborne;
pub mod core;
pub mod earth;
mod estimate;
pub mod history;
pub mod imu_rate;
pub mod magfield;
pub mod observability;
pub mod options;
pub mod predict;
pub mod rest;
pub mod state;
pub mod update;
pub mod vibration;

use nalgebra::{Rotation3, UnitQuaternion, Vector3};
use tracing::{info, warn};

pub use estimate::{Estimate, NavMode};
pub use imu_rate::{ImuRate, MIN_IMU_RATE_HZ};
pub use options::EstimatorOptions;

use self::aid::baro::{BaroAid, BaroEvent, pressure_altitude_m};
use self::aid::gps::{GpsAid, GpsEvent};
use self::aid::mag::{MagAid, heading_bias_sensitivity, mag_heading};
use self::aid::tilt::TiltAid;
use self::aid::zero_velocity::ZeroVelocityAid;
use self::airborne::Airborne;
use self::core::Core;
use self::earth::{Geodetic, LocalFrame};
use self::magfield::{EarthField, parse_date, wmm_field};
use self::predict::ProcessNoise;
use self::rest::{RestDetector, RestThresholds, RestVeto, WindowStats};
use self::state::{
    ATT, BA, BBARO, BG, Cov, GPS_ERR, MAG_B, MAG_N, N, Nominal, POS, STATE_NAMES, StateMask, VEL,
    nav_block, yaw_cos_sin,
};
use self::update::{AidStatus, Outcome};
use crate::sample::{BaroSample, GpsSample, ImuSample, MagSample, Sample};

/// A longer IMU gap than this resets the estimator, s.
const MAX_IMU_GAP_S: f64 = 1.0;
/// Gaps longer than this are integrated in sub-steps of at most this, s.
const MAX_IMU_STEP_S: f64 = 0.02;
/// A take-off passes through the rotor-wash zone within this long after the
/// last rest, µs.
const GROUND_EFFECT_MAX_US: u64 = 5_000_000;
/// Sinking faster than this into the rotor-wash zone is a landing, m/s.
const LANDING_DESCENT_MPS: f64 = 0.2;

/// Counters of what the estimator saw and did (for summaries).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct EstimatorCounters {
    pub imu_samples: u64,
    pub imu_nonpositive_dt: u64,
    pub imu_gaps: u64,
    pub nonfinite_inputs: u64,
    pub resets: u64,
    /// Steps of `reset_counter`: every reset or jump of the estimate an
    /// ODOMETRY consumer sees (full resets, GPS and baro-height resets, the
    /// origin set or moved).
    pub jumps: u64,
    pub estimates: u64,
    /// Local-origin moves on long flights (`filter.reanchor_distance_m`).
    pub reanchors: u64,
    /// The rate of the IMU samples integrated (gaps over 1 s and
    /// non-increasing stamps excluded).
    pub imu_rate: ImuRate,
    /// IMU time treated as rest (alignment, zero-velocity, zero-rate and
    /// tilt updates), µs.
    pub rest_us: u64,
    /// IMU time the rest test found quiet but a veto overruled, µs, per
    /// [`RestVeto::ALL`].
    pub rest_vetoed_us: [u64; RestVeto::COUNT],
}

impl EstimatorCounters {
    /// Seconds treated as rest.
    pub fn rest_s(&self) -> f64 {
        self.rest_us as f64 * 1e-6
    }
}

/// Why the estimator was reset.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum ResetReason {
    AutopilotReboot,
    ImuGap,
    NonFinite,
    Requested,
}

impl ResetReason {
    pub fn describe(self) -> &'static str {
        match self {
            ResetReason::AutopilotReboot => "autopilot reboot (boot time jumped backwards)",
            ResetReason::ImuGap => "IMU gap longer than 1 s",
            ResetReason::NonFinite => "non-finite state or covariance (guarded)",
            ResetReason::Requested => "requested",
        }
    }
}

pub struct Estimator {
    opts: EstimatorOptions,
    core: Core,
    mode: NavMode,
    rest: RestDetector,
    airborne: Airborne,
    gps: GpsAid,
    baro: BaroAid,
    mag: MagAid,
    zupt: ZeroVelocityAid,
    tilt: TiltAid,
    model_date: world_magnetic_model::time::Date,
    last_imu: Option<ImuSample>,
    first_imu_us: Option<u64>,
    rest_since_us: Option<u64>,
    align_started_us: Option<u64>,
    last_mag: Option<MagSample>,
    last_gps: Option<GpsSample>,
    last_baro_alt_m: Option<f64>,
    /// NED down position of the ground: where the vehicle last rested (or
    /// started in the air), for the baro's take-off ground-effect noise.
    ground_down_m: Option<f64>,
    /// When the vehicle last rested (or started in the air), µs.
    ground_time_us: u64,
    /// It sank into the rotor-wash zone and has not left it (a landing).
    descended_to_ground: bool,
    /// In the air, and on what evidence, as of the latest IMU sample.
    in_air: Option<airborne::InAir>,
    /// Declination used at alignment (to correct yaw when the location becomes known).
    declination_used_rad: f64,
    /// Interval before the latest IMU sample, s.
    last_imu_dt_s: f64,
    /// Yaw σ right after coarse alignment: what the magnetometer can give at
    /// rest, limited by the hard-iron bias (see `correlate_heading_with_mag_states`).
    yaw_floor_std_rad: f64,
    /// Position offset from the start to the local origin (see `Estimate::pos_rel_start_ned_m`).
    start_offset_ned_m: Vector3<f64>,
    static_mask: StateMask,
    unobservable: Vec<&'static str>,
    reset_counter: u8,
    pub counters: EstimatorCounters,
    last_reset: Option<ResetReason>,
    /// The too-slow-IMU warning was given (once per run, not per reset).
    warned_slow_imu: bool,
}

impl Estimator {
    pub fn new(opts: &EstimatorOptions) -> Estimator {
        let static_mask = configured_mask(opts);
        let unobservable = observability::unobservable_over_a_flight(opts);
        let mut mask = static_mask;
        // Attitude, velocity and position are the output and are propagated
        // whatever their observability; every other state found unobservable
        // (the biases, the field, the GPS error) is frozen: kept in P as a
        // consider state, never corrected (notes §II: a state the sensors do
        // not make observable must not be estimated).
        for name in &unobservable {
            if let Some(i) = STATE_NAMES.iter().position(|n| n == name)
                && i >= BG
            {
                mask.0[i] = false;
            }
        }
        if !unobservable.is_empty() {
            warn!(
                states = ?unobservable,
                "not observable with the configured sensors; all but attitude, velocity and position are frozen"
            );
        }
        let model_date = parse_date(&opts.mag.model_date)
            .unwrap_or_else(|| parse_date("2026-07-01").expect("valid date"));
        let mut e = Estimator {
            opts: opts.clone(),
            core: new_core(opts, mask),
            mode: NavMode::Waiting,
            rest: new_rest(opts),
            airborne: Airborne::new(&opts.zupt),
            gps: GpsAid::new(&lag_adjusted_gps(opts)),
            baro: BaroAid::new(&opts.baro),
            mag: MagAid::new(&lag_adjusted_mag(opts)),
            zupt: ZeroVelocityAid::new(&opts.zupt),
            tilt: TiltAid::new(&opts.tilt),
            model_date,
            last_imu: None,
            first_imu_us: None,
            rest_since_us: None,
            align_started_us: None,
            last_mag: None,
            last_gps: None,
            last_baro_alt_m: None,
            ground_down_m: None,
            ground_time_us: 0,
            descended_to_ground: false,
            in_air: None,
            declination_used_rad: 0.0,
            yaw_floor_std_rad: 0.0,
            last_imu_dt_s: 0.0,
            start_offset_ned_m: Vector3::zeros(),
            static_mask: mask,
            unobservable,
            reset_counter: 0,
            counters: EstimatorCounters::default(),
            last_reset: None,
            warned_slow_imu: false,
        };
        // With GPS the location is unknown until the first fix: no model
        // (the field is then not checked against one, the earth-field state
        // starts from the measured field, and the declination is applied at
        // the fix). Without GPS the configured location is all there is.
        if !opts.gps.enabled {
            e.mag.model = e.field_at(
                opts.filter.default_lat_deg,
                opts.filter.default_lon_deg,
                opts.filter.default_alt_m,
            );
        }
        e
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
        self.core.static_mask
    }

    /// The aiding sources' status records.
    pub fn aid_status(&self) -> [AidStatus; 8] {
        [
            self.gps.pos,
            self.gps.vel,
            self.baro.status,
            self.mag.status_3d,
            self.mag.status_heading,
            self.zupt.velocity,
            self.zupt.angular_rate,
            self.tilt.status,
        ]
    }

    pub fn gps_resets(&self) -> u64 {
        self.gps.resets
    }

    /// Baro resets after a long rejection (bias or height, see `aid::baro`).
    pub fn baro_resets(&self) -> u64 {
        self.baro.resets
    }

    /// What GPS_RAW_INT `vel` was read as, and how that was decided.
    pub fn gps_speed_meaning(&self) -> String {
        self.gps.speed_meaning.describe()
    }

    /// Magnetometer fusion windows found disturbed (heading-only or skipped).
    pub fn mag_disturbed(&self) -> u64 {
        self.mag.disturbed
    }

    /// The nominal state (for tests and diagnostics).
    pub fn nominal(&self) -> &Nominal {
        &self.core.x
    }

    /// The error covariance (as of the last propagation).
    pub fn covariance(&self) -> &Cov {
        &self.core.p
    }

    /// Full reset (e.g. after an autopilot reboot): back to `waiting`.
    pub fn reset(&mut self, reason: ResetReason) {
        warn!(reason = reason.describe(), "estimator reset");
        self.core = new_core(&self.opts, self.static_mask);
        self.mode = NavMode::Waiting;
        self.rest.clear();
        self.airborne.on_estimator_reset();
        self.mag.clear();
        self.baro.clear();
        self.zupt.clear();
        self.tilt.clear();
        // A new GPS aid (its timers are on the old boot clock), keeping the counters.
        let old = std::mem::replace(&mut self.gps, GpsAid::new(&lag_adjusted_gps(&self.opts)));
        self.gps.carry_counters_from(&old);
        self.last_imu = None;
        self.first_imu_us = None;
        self.rest_since_us = None;
        self.align_started_us = None;
        self.last_mag = None;
        self.last_gps = None;
        self.last_baro_alt_m = None;
        self.ground_down_m = None;
        self.descended_to_ground = false;
        self.start_offset_ned_m = Vector3::zeros();
        self.mag.model = if self.opts.gps.enabled {
            None
        } else {
            self.field_at(
                self.opts.filter.default_lat_deg,
                self.opts.filter.default_lon_deg,
                self.opts.filter.default_alt_m,
            )
        };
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
        let out = match sample {
            Sample::Imu(s) => return self.on_imu(s),
            Sample::Baro(s) => self.on_baro(s),
            Sample::Mag(s) => self.on_mag(s),
            Sample::Gps(s) => self.on_gps(s),
            Sample::Vehicle(v) => {
                self.airborne.on_vehicle_state(v);
                None
            }
        };
        self.guard_finite();
        out
    }

    /// Cheap check on every IMU sample (nominal state and variances); the
    /// full covariance is checked by the update routine after every fusion.
    fn guard_finite(&mut self) {
        // A variance must be finite and not negative (every update floors
        // the diagonal at ≥ 0; a negative one means P lost its structure).
        // (0 ≤ v ≤ f64::MAX is false for NaN and ±∞; folded without
        // branches: this runs on every IMU sample.)
        let p = &self.core.p;
        let diag_ok = (0..N).fold(true, |ok, i| {
            let v = p[(i, i)];
            ok & (0.0..=f64::MAX).contains(&v)
        });
        if !(self.core.x.is_finite() && diag_ok) {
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
            self.first_imu_us = Some(s.time_us);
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
            self.first_imu_us = Some(s.time_us);
            return None;
        }
        self.last_imu = Some(*s);
        self.count_imu_interval(dt);
        self.rest.push(s.time_us, s.gyro_radps, s.accel_mps2);
        // The window statistics, once per sample, for every rest decision.
        let stats = self.rest.stats();
        let at_rest = self.rest_decision(s.time_us, dt, stats.as_ref());

        if self.mode == NavMode::Waiting {
            if at_rest {
                self.airborne.on_rest();
            }
            self.try_initialize(s, at_rest);
            return None;
        }

        // Strapdown prediction (sub-stepped over short gaps).
        let steps = (dt / MAX_IMU_STEP_S).ceil().max(1.0);
        let h = dt / steps;
        for k in 0..steps as u64 {
            let t = prev.time_us + ((k + 1) as f64 * h * 1e6) as u64;
            self.core
                .predict(t.min(s.time_us), &s.gyro_radps, &s.accel_mps2, h);
        }
        self.core.time_us = s.time_us;

        if let Some(st) = &stats {
            self.quiet_updates(s.time_us, at_rest, st);
        }
        if at_rest {
            self.ground_down_m = Some(self.core.x.pos_ned_m.z);
            self.ground_time_us = s.time_us;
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

    /// Count an integrated IMU interval; warn once when the stream proves
    /// too slow for a strapdown integration (judged once per 64 intervals).
    fn count_imu_interval(&mut self, dt: f64) {
        let r = &mut self.counters.imu_rate;
        r.push(dt);
        if !self.warned_slow_imu && r.ring_completed() && r.too_slow() {
            self.warned_slow_imu = true;
            warn!(
                "IMU samples arrive at {:.1} Hz (median interval), below {MIN_IMU_RATE_HZ} Hz: the \
                 motion between samples is not integrated, so attitude and velocity will be poor \
                 and their σ optimistic; stream the IMU at ≥ 50 Hz (PX4: HIGHRES_IMU, ArduPilot: \
                 SRn_RAW_SENS or `output.request_streams`)",
                r.median_rate_hz().unwrap_or(0.0)
            );
        }
    }

    /// Rest over the window ending at `time_us`: the IMU's test passes and
    /// no veto overrules it (counted, with the interval `dt` before it).
    fn rest_decision(&mut self, time_us: u64, dt: f64, stats: Option<&WindowStats>) -> bool {
        if self.mode != NavMode::Waiting {
            let std_d = self.core.p[(POS + 2, POS + 2)].max(0.0).sqrt();
            self.airborne
                .on_estimate_height(time_us, -self.core.x.pos_ned_m.z, std_d);
        }
        // Asked on every sample: the take-off latch follows the height.
        let in_air = self.airborne.in_air(time_us);
        self.in_air = in_air;
        let Some(st) = stats.filter(|st| self.rest.is_rest(st, self.core.gravity_mps2())) else {
            return false;
        };
        let veto = in_air.map(RestVeto::InAir).or_else(|| {
            if self.gps_says_moving(time_us) {
                Some(RestVeto::GpsSpeed)
            } else if self.attitude_says_moving(st) {
                Some(RestVeto::EstimatedMotion)
            } else {
                None
            }
        });
        let dt_us = (dt * 1e6).round() as u64;
        match veto {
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

    /// A recent (≤ 1 s) 3-D fix with a valid velocity faster than
    /// `zupt.gps_speed_max_mps` vetoes the IMU's rest detector.
    fn gps_says_moving(&self, time_us: u64) -> bool {
        let Some(g) = &self.last_gps else {
            return false;
        };
        self.opts.gps.enabled
            && g.vel_valid
            && g.fix_type >= 3
            && time_us.saturating_sub(g.time_us) < 1_000_000
            && g.vel_n_mps.hypot(g.vel_e_mps) > self.opts.zupt.gps_speed_max_mps
    }

    /// Once aligned, the estimate sharpens the IMU's rest test: the window's
    /// bias-corrected rate must be below `zupt.rate_max_aligned_radps`, and its
    /// bias-corrected specific force, rotated to NED, must have a horizontal
    /// part below `zupt.horizontal_accel_max_mps2` (and its vertical part
    /// within that of gravity), and its vertical speed must not be clearly
    /// (3σ) above `zupt.gps_speed_max_mps`. The raw test must allow
    /// for the whole turn-on gyro bias (1 °/s) and only sees |f|, so a slow
    /// pitch-up or a 2 m/s² take-off roll would otherwise pass as rest, and
    /// the zero-rate update would corrupt the gyro bias with the rotation.
    fn attitude_says_moving(&self, st: &WindowStats) -> bool {
        if self.mode == NavMode::Waiting {
            return false;
        }
        let z = &self.opts.zupt;
        let x = &self.core.x;
        let rate = st.mean_gyro - x.gyro_bias_radps;
        let f_ned = x.q_nb * (st.mean_accel - x.accel_bias_mps2);
        // At rest f = −g: vertically too (a lift-off's first 0.5 s, a
        // landing's flare), where the raw test allows |f| ± 0.5 m/s².
        let vertical_mps2 = (f_ned.z + self.core.gravity_mps2()).abs();
        // The baro-inertial vertical speed, when clearly non-zero: a climb
        // at constant speed is quiet to the IMU.
        let v_d = x.vel_ned_mps.z;
        let climbing =
            v_d.abs() > z.gps_speed_max_mps && v_d * v_d > 9.0 * self.core.p[(VEL + 2, VEL + 2)];
        rate.norm() > z.rate_max_aligned_radps
            || f_ned.xy().norm() > z.horizontal_accel_max_mps2
            || vertical_mps2 > z.horizontal_accel_max_mps2
            || climbing
    }

    /// The horizontal part of the window's bias-corrected specific force,
    /// rotated to NED with the estimated attitude, m/s².
    fn horizontal_specific_force_mps2(&self, st: &WindowStats) -> f64 {
        let x = &self.core.x;
        (x.q_nb * (st.mean_accel - x.accel_bias_mps2)).xy().norm()
    }

    /// Zero-velocity / zero-rate / tilt updates when the IMU says quiet.
    fn quiet_updates(&mut self, time_us: u64, at_rest: bool, stats: &WindowStats) {
        if at_rest {
            // A zero velocity the gate rejects says the vehicle moves: then
            // neither its rate nor its specific force is rest's either.
            if self.zupt.on_rest(&mut self.core, time_us, &stats.mean_gyro)
                != Some(Outcome::Rejected)
            {
                self.tilt
                    .on_quiet(&mut self.core, time_us, &stats.mean_accel, 1.0);
            }
        } else if self.mode == NavMode::DeadReckoning
            && (stats.mean_accel.norm() - self.core.gravity_mps2()).abs() < 0.3
            && stats.mean_gyro.norm() < 0.2
            && !self.banked_turn(stats)
        {
            // No GPS, low dynamics: a loose inclinometer keeps tilt bounded.
            self.tilt
                .on_quiet(&mut self.core, time_us, &stats.mean_accel, 5.0);
        }
    }

    /// A sustained horizontal acceleration the |f| ≈ g test cannot see: a
    /// coordinated turn at bank φ has |f| = g / cos φ (13° passes 0.3 m/s²)
    /// and, at speed, a small rate; its specific force rotated to NED with
    /// the estimated attitude has a horizontal part ≈ g tan φ. Allowed: the
    /// rest test's `zupt.horizontal_accel_max_mps2` plus what a 3σ tilt
    /// error alone would put there (3 g σ_tilt).
    fn banked_turn(&self, st: &WindowStats) -> bool {
        let sd = self.att_std_rpy(&self.core.x.q_nb);
        let allowed = self.opts.zupt.horizontal_accel_max_mps2
            + 3.0 * self.core.gravity_mps2() * sd.x.max(sd.y);
        self.horizontal_specific_force_mps2(st) > allowed
    }

    fn update_mode(&mut self, time_us: u64, at_rest: bool) {
        let gps_ok = self.gps.pos.since_fused_s(time_us) < self.opts.gps.timeout_s;
        match self.mode {
            NavMode::Aligning => {
                let started = self.align_started_us.unwrap_or(time_us);
                let elapsed = time_us.saturating_sub(started) as f64 * 1e-6;
                let std = self.att_std_rpy(&self.core.x.q_nb);
                let tilt_ok = std.x.max(std.y) <= self.opts.align.tilt_std_deg.to_radians();
                // At rest the heading comes from the magnetometer at once, as
                // good as the hard-iron bias allows; waiting cannot improve it.
                let yaw_limit = self
                    .opts
                    .align
                    .yaw_std_deg
                    .to_radians()
                    .max(1.01 * self.yaw_floor_std_rad);
                let yaw_ok = std.z <= yaw_limit || !self.opts.mag.enabled;
                let done = elapsed >= self.opts.align.min_fine_s && tilt_ok && yaw_ok;
                if done || !at_rest {
                    self.mode = if gps_ok {
                        NavMode::Navigating
                    } else {
                        NavMode::DeadReckoning
                    };
                    if done {
                        info!(
                            t_s = time_us as f64 * 1e-6,
                            tilt_std_deg = std.x.max(std.y).to_degrees(),
                            yaw_std_deg = std.z.to_degrees(),
                            "aligned"
                        );
                    } else {
                        warn!(
                            t_s = time_us as f64 * 1e-6,
                            "motion before fine alignment completed"
                        );
                    }
                }
            }
            NavMode::Navigating if !gps_ok => {
                info!(t_s = time_us as f64 * 1e-6, "GPS not fused: dead reckoning");
                self.mode = NavMode::DeadReckoning;
            }
            NavMode::DeadReckoning if gps_ok => {
                info!(t_s = time_us as f64 * 1e-6, "GPS fused: navigating");
                self.mode = NavMode::Navigating;
            }
            _ => {}
        }
    }

    fn try_initialize(&mut self, s: &ImuSample, at_rest: bool) {
        if at_rest {
            let since = *self.rest_since_us.get_or_insert(s.time_us);
            if s.time_us.saturating_sub(since) as f64 * 1e-6 >= self.opts.align.min_rest_s {
                self.coarse_align(s.time_us);
            }
            return;
        }
        self.rest_since_us = None;
        let waited = s
            .time_us
            .saturating_sub(self.first_imu_us.unwrap_or(s.time_us)) as f64
            * 1e-6;
        if waited < self.opts.align.air_start_after_s {
            return;
        }
        if let Some(g) = self.last_gps
            && g.vel_valid
            && s.time_us.saturating_sub(g.time_us) < 500_000
            && self.gps.ready(&g)
        {
            self.air_start(s, Some(&g));
        } else if waited >= 2.0 * self.opts.align.air_start_after_s {
            // Never at rest and no usable GPS (a bench log handled by hand,
            // a GPS-less vehicle started in the air): attitude from the
            // accelerometer and magnetometer, velocity unknown.
            self.air_start(s, None);
        }
    }

    /// Coarse alignment from the rest window (notes §III: gyro bias at rest;
    /// the inclinometer gives roll and pitch; the magnetometer gives heading).
    fn coarse_align(&mut self, time_us: u64) {
        let stats = self.rest.stats().expect("at rest implies a full window");
        let f = stats.mean_accel;
        let roll = (-f.y).atan2(-f.z);
        let pitch = f.x.atan2((f.y * f.y + f.z * f.z).sqrt());
        let declination = self.mag.declination_rad();
        let (yaw, yaw_std) = match (self.opts.mag.enabled, self.last_mag) {
            (true, Some(m)) => (
                mag_heading(&m.field_gauss, roll, pitch, declination),
                10f64.to_radians(),
            ),
            _ => (0.0, std::f64::consts::PI),
        };
        self.declination_used_rad = declination;
        let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let x = &mut self.core.x;
        x.q_nb = q;
        x.vel_ned_mps = Vector3::zeros();
        x.pos_ned_m = Vector3::zeros();
        x.gyro_bias_radps = stats.mean_gyro - q.inverse_transform_vector(&self.core.earth_rate_n);
        x.accel_bias_mps2 = Vector3::zeros();
        x.baro_bias_m = 0.0;
        self.init_mag_states(&q);
        let o = &self.opts;
        let tilt_std =
            (o.imu.accel_turn_on_bias_max / 3.0 / self.core.gravity_mps2()).max(1f64.to_radians());
        let n = stats.n as f64;
        let bg_std = (stats.gyro_std / n.sqrt()).max(0.02 * o.imu.gyro_turn_on_bias_max / 3.0);
        self.init_covariance(tilt_std, yaw_std, 0.05, 1.0, bg_std);
        self.correlate_heading_with_mag_states(roll, pitch, tilt_std);
        self.core.history.clear();
        self.mode = NavMode::Aligning;
        self.align_started_us = Some(time_us);
        self.core.time_us = time_us;
        info!(
            t_s = time_us as f64 * 1e-6,
            roll_deg = roll.to_degrees(),
            pitch_deg = pitch.to_degrees(),
            yaw_deg = yaw.to_degrees(),
            "coarse alignment from rest"
        );
    }

    /// Start in the air: tilt from the mean specific force (assumes low
    /// acceleration), heading from the magnetometer or else the GPS course,
    /// velocity and position from GPS, all with wide uncertainties.
    fn air_start(&mut self, s: &ImuSample, gps: Option<&GpsSample>) {
        let f = self
            .rest
            .stats()
            .map(|st| st.mean_accel)
            .unwrap_or(s.accel_mps2);
        let roll = (-f.y).atan2(-f.z);
        let pitch = f.x.atan2((f.y * f.y + f.z * f.z).sqrt());
        let (vel_n, vel_e) = gps
            .map(|g| (g.vel_n_mps, g.vel_e_mps))
            .unwrap_or((0.0, 0.0));
        let course = vel_e.atan2(vel_n);
        let speed = vel_n.hypot(vel_e);
        // The GPS velocity is in true NED: take the heading in it too (the
        // declination at the fix), not magnetic + a guess to be turned later.
        if let Some(field) = gps.and_then(|g| self.field_at(g.lat_deg, g.lon_deg, g.alt_msl_m)) {
            self.mag.model = Some(field);
        }
        let declination = self.mag.declination_rad();
        let yaw_from_mag = self.opts.mag.enabled && self.last_mag.is_some();
        let (yaw, yaw_std) = match (self.opts.mag.enabled, self.last_mag) {
            (true, Some(m)) => (
                mag_heading(&m.field_gauss, roll, pitch, declination),
                15f64.to_radians(),
            ),
            _ if speed > 3.0 => (course, 30f64.to_radians()),
            _ => (0.0, std::f64::consts::PI),
        };
        self.declination_used_rad = declination;
        let q = UnitQuaternion::from_euler_angles(roll, pitch, yaw);
        let x = &mut self.core.x;
        x.q_nb = q;
        x.vel_ned_mps = Vector3::new(vel_n, vel_e, 0.0);
        x.pos_ned_m = Vector3::zeros();
        // Perhaps just lifting off (a vehicle armed and spinning): treat the
        // start height as the ground for the baro's ground effect.
        self.ground_down_m = Some(0.0);
        self.ground_time_us = s.time_us;
        x.gyro_bias_radps = Vector3::zeros();
        x.accel_bias_mps2 = Vector3::zeros();
        self.init_mag_states(&q);
        let o = &self.opts;
        let tilt_std = o.align.air_start_tilt_std_deg.to_radians();
        let bg_std = o.imu.gyro_turn_on_bias_max / 3.0;
        let (sh, svel) = match gps {
            Some(g) => {
                let (sh, _, svel) = self.gps.sigmas(g);
                (sh, svel.max(1.0))
            }
            None => (10.0, 2.0),
        };
        self.init_covariance(tilt_std, yaw_std, svel, sh, bg_std);
        // Unless `vel` is known to be ground speed, a climb may be in it (the
        // vertical velocity is not known yet): the horizontal speed is then
        // anywhere in 0..|s|, so σ_NE ≥ |s|.
        if gps.is_some() && self.gps.speed_meaning.p_3d() > 0.0 && speed > svel {
            self.core.reset_block(VEL, 2, speed * speed);
        }
        if yaw_from_mag {
            self.correlate_heading_with_mag_states(roll, pitch, tilt_std);
        }
        self.core.history.clear();
        self.core.time_us = s.time_us;
        if let Some(g) = gps {
            self.set_origin(Geodetic::from_deg(g.lat_deg, g.lon_deg, g.alt_msl_m), g);
            self.mode = NavMode::Navigating;
        } else {
            self.mode = NavMode::DeadReckoning;
        }
        self.align_started_us = Some(s.time_us);
        info!(
            t_s = s.time_us as f64 * 1e-6,
            roll_deg = roll.to_degrees(),
            pitch_deg = pitch.to_degrees(),
            yaw_deg = yaw.to_degrees(),
            "air start (no rest seen): initialized from GPS velocity and the magnetometer"
        );
        // No rest seen and GPS says it moves: flying until something says
        // it is down. (Without GPS it may be a bench log picked up by hand.)
        if speed > self.opts.zupt.gps_speed_max_mps {
            self.airborne.on_air_start();
        }
    }

    /// A heading from the magnetometer, taken with zero bias, is wrong by the
    /// bias it ignored and the error of the field model's declination:
    /// `δψ = J_b δb_m + J_n δm_n` (`J_b` from [`heading_bias_sensitivity`],
    /// `J_n` the declination gradient of `m_n`). Give `P` that structure —
    /// `P_ψψ = J_b P_b J_bᵀ + J_n P_n J_nᵀ + σ_w² + (σ_tilt tan I)²`,
    /// `P_ψb = J_b P_b`, `P_ψn = J_n P_n` — so that the later field
    /// measurements, which carry the same bias, are not counted as
    /// independent heading information (with a 0.02 G bias σ across a
    /// 0.24 G horizontal field the heading is known to ≈ 5°, not better).
    fn correlate_heading_with_mag_states(&mut self, roll: f64, pitch: f64, tilt_std: f64) {
        let Some(m) = self.last_mag else {
            return;
        };
        let o = &self.opts.mag;
        let j_b = heading_bias_sensitivity(&m.field_gauss, roll, pitch);
        let n = self.core.x.mag_earth_ned_gauss;
        let h2 = (n.x * n.x + n.y * n.y).max(1e-12);
        let j_n = Vector3::new(-n.y, n.x, 0.0) / h2;
        let var_b = o.initial_bias_std_gauss.powi(2);
        let var_n = o.initial_earth_field_std_gauss.powi(2);
        let level = nalgebra::Rotation3::from_euler_angles(roll, pitch, 0.0) * m.field_gauss;
        let tan_incl = level.z.abs() / level.xy().norm().max(1e-6);
        let var_w = (o.noise_gauss.powi(2) * h2.recip()).min(1.0);
        let var_yaw = j_b.norm_squared() * var_b
            + j_n.norm_squared() * var_n
            + var_w
            + (tilt_std * tan_incl).powi(2);
        let p = &mut self.core.p;
        let z = ATT + 2;
        for i in 0..N {
            p[(z, i)] = 0.0;
            p[(i, z)] = 0.0;
        }
        p[(z, z)] = var_yaw.min(std::f64::consts::PI.powi(2));
        self.yaw_floor_std_rad = p[(z, z)].sqrt();
        for k in 0..3 {
            p[(z, MAG_B + k)] = j_b[k] * var_b;
            p[(MAG_B + k, z)] = j_b[k] * var_b;
            p[(z, MAG_N + k)] = j_n[k] * var_n;
            p[(MAG_N + k, z)] = j_n[k] * var_n;
        }
    }

    fn init_mag_states(&mut self, q: &UnitQuaternion<f64>) {
        let x = &mut self.core.x;
        x.mag_bias_body_gauss = Vector3::zeros();
        x.mag_earth_ned_gauss = match (&self.mag.model, self.last_mag) {
            (Some(m), _) => m.ned_gauss,
            (None, Some(m)) => q * m.field_gauss,
            (None, None) => Vector3::zeros(),
        };
    }

    fn init_covariance(
        &mut self,
        tilt_std: f64,
        yaw_std: f64,
        vel_std: f64,
        pos_std: f64,
        bg_std: f64,
    ) {
        let sd = initial_std(
            &self.opts,
            &StartStd {
                tilt: tilt_std,
                yaw: yaw_std,
                vel: vel_std,
                pos: pos_std,
                gyro_bias: bg_std,
            },
        );
        let mut p = Cov::zeros();
        for (i, s) in sd.iter().enumerate() {
            p[(i, i)] = s * s;
        }
        self.core.p = p;
        self.core.clear_accumulator();
    }

    fn field_at(&self, lat_deg: f64, lon_deg: f64, alt_m: f64) -> Option<EarthField> {
        wmm_field(lat_deg, lon_deg, alt_m, self.model_date)
    }

    /// The first good fix sets the local origin: position re-referenced to
    /// it (keeping the motion since the fix's time of validity), the
    /// barometer bias set so that baro and GPS agree, gravity and the
    /// magnetic model evaluated there, and the heading corrected for the
    /// difference between the declination used at alignment and the real one.
    fn set_origin(&mut self, fix: Geodetic, g: &GpsSample) {
        let t_valid = self.gps.validity_us(g);
        let past = self
            .core
            .history
            .at(t_valid)
            .map(|p| p.pos_ned_m)
            .unwrap_or(self.core.x.pos_ned_m);
        let dpos = -past;
        self.core.x.pos_ned_m += dpos;
        if let Some(g) = &mut self.ground_down_m {
            *g += dpos.z;
        }
        self.core.history.shift(&dpos, &Vector3::zeros());
        self.start_offset_ned_m -= dpos;
        let (sh, sv, _) = self.gps.sigmas(g);
        self.core.reset_block(POS, 2, sh * sh);
        self.core.reset_block(POS + 2, 1, sv * sv);
        self.core.x.gps_err_ned_m = Vector3::zeros();
        self.core
            .reset_block(GPS_ERR, 2, self.opts.gps.correlated_error_std_m.powi(2));
        self.core.reset_block(
            GPS_ERR + 2,
            1,
            self.opts.gps.correlated_error_std_v_m.powi(2),
        );
        self.core.frame = Some(LocalFrame::new(fix));
        self.core.alt_ref_m = Some(fix.alt_m);
        self.core.x.baro_bias_m = match self.last_baro_alt_m {
            Some(h) => h - (fix.alt_m - self.core.x.pos_ned_m.z),
            None => 0.0,
        };
        self.core
            .reset_block(BBARO, 1, self.opts.baro.initial_bias_std_m.powi(2));
        self.core.set_location(fix.lat_rad, fix.alt_m);
        let field = self.field_at(g.lat_deg, g.lon_deg, g.alt_msl_m);
        if field.is_some() {
            self.mag.model = field;
        }
        let new_decl = self.mag.declination_rad();
        let d_decl = new_decl - self.declination_used_rad;
        if self.opts.mag.enabled && self.last_mag.is_some() && d_decl.abs() > 1e-6 {
            // The heading was magnetic + the declination guessed at
            // alignment: turn the whole navigation frame (state and P) by
            // the difference.
            let rz = Rotation3::from_axis_angle(&Vector3::z_axis(), d_decl);
            self.rotate_nav_frame(&rz, &Vector3::zeros());
        }
        self.declination_used_rad = new_decl;
        if let Some(m) = self.mag.model {
            self.core.x.mag_earth_ned_gauss = m.ned_gauss;
            self.core.reset_block(
                MAG_N,
                3,
                self.opts.mag.initial_earth_field_std_gauss.powi(2),
            );
        }
        self.bump_reset_counter();
        info!(
            lat_deg = g.lat_deg,
            lon_deg = g.lon_deg,
            alt_m = g.alt_msl_m,
            declination_deg = new_decl.to_degrees(),
            "local origin set at the first good GPS fix"
        );
    }

    fn on_baro(&mut self, s: &BaroSample) -> Option<Estimate> {
        if !s.pressure_pa.is_finite() || s.pressure_pa <= 0.0 {
            self.counters.nonfinite_inputs += 1;
            return None;
        }
        let alt_m = pressure_altitude_m(s.pressure_pa);
        self.last_baro_alt_m = Some(alt_m);
        if self.opts.baro.enabled {
            self.airborne.on_baro_altitude(s.time_us, alt_m);
        }
        if self.mode == NavMode::Waiting {
            return None;
        }
        let gps_height = self.opts.gps.fuse_height
            && self.gps.pos.since_fused_s(s.time_us) < self.opts.gps.timeout_s;
        // The rotor-wash zone: within `ground_effect_height_m` of the ground
        // the vehicle last rested on, shortly after that rest (a take-off)
        // or after descending into it (a landing: rest comes back only once
        // the autopilot's land detector has confirmed the touchdown).
        // Descending counts only when the vehicle is known to fly.
        let height_m = self.ground_down_m.map(|g| g - self.core.x.pos_ned_m.z);
        let in_zone = height_m.is_some_and(|h| h < self.opts.baro.ground_effect_height_m);
        if !in_zone {
            self.descended_to_ground = false;
        } else if self.in_air.is_some() && self.core.x.vel_ned_mps.z > LANDING_DESCENT_MPS {
            self.descended_to_ground = true;
        }
        let near_ground = in_zone
            && (s.time_us.saturating_sub(self.ground_time_us) < GROUND_EFFECT_MAX_US
                || self.descended_to_ground);
        if let Some(BaroEvent::Reset { height }) =
            self.baro.fuse(&mut self.core, s, gps_height, near_ground)
        {
            warn!(
                t_s = s.time_us as f64 * 1e-6,
                "baro rejected for {} s: {} reset so that the baro agrees",
                self.opts.baro.reset_after_s,
                if height {
                    "height (no GPS height)"
                } else {
                    "baro bias (GPS height holds)"
                }
            );
            if height {
                self.bump_reset_counter();
            }
        }
        None
    }

    fn on_mag(&mut self, s: &MagSample) -> Option<Estimate> {
        if !s.field_gauss.iter().all(|v| v.is_finite()) {
            self.counters.nonfinite_inputs += 1;
            return None;
        }
        self.last_mag = Some(*s);
        if self.mode == NavMode::Waiting {
            return None;
        }
        self.mag.on_sample(&mut self.core, s);
        None
    }

    fn on_gps(&mut self, s: &GpsSample) -> Option<Estimate> {
        if !(s.lat_deg.is_finite() && s.lon_deg.is_finite() && s.alt_msl_m.is_finite()) {
            self.counters.nonfinite_inputs += 1;
            return None;
        }
        self.last_gps = Some(*s);
        if self.mode == NavMode::Waiting {
            self.gps.ready(s);
            return None;
        }
        match self.gps.on_sample(&mut self.core, s) {
            GpsEvent::SetOrigin(fix) => self.set_origin(fix, s),
            GpsEvent::Reset => {
                warn!(
                    t_s = s.time_us as f64 * 1e-6,
                    "GPS rejected for too long: position reset to GPS"
                );
                self.bump_reset_counter();
            }
            GpsEvent::Processed { .. } => {
                if let Some(frame) = self.core.frame {
                    let here = frame.to_geodetic(&self.core.x.pos_ned_m);
                    self.core.set_location(here.lat_rad, here.alt_m);
                    let far = self.opts.filter.reanchor_distance_m;
                    if far > 0.0 && self.core.x.pos_ned_m.xy().norm() > far {
                        self.reanchor(frame, here);
                    }
                }
            }
            GpsEvent::NotReady => {}
        }
        None
    }

    /// Move the local origin to the vehicle (`here`), so that the frame's
    /// axes stay the local NED ones on long flights. Every NED-resolved
    /// quantity is rotated by `C = R_en,new R_en,oldᵀ` — attitude, velocity,
    /// earth field, GPS error, the history — position becomes relative to
    /// the new origin, and `P ← T P Tᵀ` with `T` = C on those blocks. The
    /// local position jumps, so the reset counter moves (ODOMETRY consumers
    /// see a position reset); latitude/longitude are continuous.
    fn reanchor(&mut self, old: LocalFrame, here: Geodetic) {
        let new = LocalFrame::new(here);
        let c = Rotation3::from_matrix_unchecked(old.rot_to(&new));
        let p0 = self.core.x.pos_ned_m;
        self.rotate_nav_frame(&c, &p0);
        self.core.frame = Some(new);
        self.core.alt_ref_m = Some(here.alt_m);
        self.core.set_location(here.lat_rad, here.alt_m);
        self.counters.reanchors += 1;
        self.bump_reset_counter();
        info!(
            lat_deg = here.lat_rad.to_degrees(),
            lon_deg = here.lon_rad.to_degrees(),
            "local origin moved to the vehicle (re-anchored)"
        );
    }

    /// Re-express the navigation state in axes rotated by `c`, about `p0`:
    /// `q ← C q`, `v ← C v`, `p ← C (p − p₀)`, the earth field and GPS error
    /// likewise, the history too, and `P ← T P Tᵀ` with `T` = C on those
    /// blocks. The attitude error is global (NED), so it turns with the axes:
    /// `R' = C R` makes `I + [δθ']× = C (I + [δθ]×) Cᵀ`, i.e. `δθ' = C δθ`.
    /// Without the `P` part, the tilt ↔ accelerometer-bias correlation the
    /// zero-velocity updates built would point along the old axes.
    fn rotate_nav_frame(&mut self, c: &Rotation3<f64>, p0: &Vector3<f64>) {
        let cm = c.into_inner();
        let cq = UnitQuaternion::from_rotation_matrix(c);
        self.core.flush_covariance();
        let x = &mut self.core.x;
        x.q_nb = cq * x.q_nb;
        x.vel_ned_mps = cm * x.vel_ned_mps;
        x.pos_ned_m = cm * (x.pos_ned_m - p0);
        x.mag_earth_ned_gauss = cm * x.mag_earth_ned_gauss;
        x.gps_err_ned_m = cm * x.gps_err_ned_m;
        let mut t = Cov::identity();
        for b in [ATT, VEL, POS, MAG_N, GPS_ERR] {
            t.fixed_view_mut::<3, 3>(b, b).copy_from(&cm);
        }
        self.core.p = t * self.core.p * t.transpose();
        self.core.history.reframe(c, p0);
        self.start_offset_ned_m = cm * (self.start_offset_ned_m + p0);
        // The ground is a point below the vehicle; its depth changes with p₀.
        if let Some(g) = &mut self.ground_down_m {
            *g -= p0.z;
        }
    }

    /// Roll, pitch, yaw σ: the NED attitude covariance rotated into the
    /// heading frame of `q_nb` (the attitude being reported).
    fn att_std_rpy(&self, q_nb: &UnitQuaternion<f64>) -> Vector3<f64> {
        let p = &self.core.p;
        let (c, s) = yaw_cos_sin(&q_nb.to_rotation_matrix().into_inner());
        // The diagonal of Rzᵀ P_att Rz, Rz the rotation by the yaw: the
        // columns of Rz are (c, s, 0) and (−s, c, 0).
        let (p00, p11, p22) = (p[(ATT, ATT)], p[(ATT + 1, ATT + 1)], p[(ATT + 2, ATT + 2)]);
        let cross = c * s * (p[(ATT, ATT + 1)] + p[(ATT + 1, ATT)]);
        Vector3::new(
            (c * c * p00 + cross + s * s * p11).max(0.0).sqrt(),
            (s * s * p00 - cross + c * c * p11).max(0.0).sqrt(),
            p22.max(0.0).sqrt(),
        )
    }

    fn estimate(&self, s: &ImuSample, at_rest: bool) -> Estimate {
        let x = &self.core.x;
        let p = &self.core.p;
        // Output predictor over the IMU's own lag (`imu.lag_ms`): the state
        // is the vehicle's at t − τ; carry it to t with the current rate and
        // specific force, q ⊗ Exp(ω τ), v + (R f + g) τ, p + v τ + ½ a τ².
        // Integrating each sample over the interval before it already leads
        // by half an interval, so τ = lag − Δt/2 (11 ms of filter delay is
        // 8.5 ms at 200 Hz, 1 ms at 50 Hz); with instantaneous, unfiltered
        // samples (lag 0) τ < 0 takes the lead back out.
        let rate_b = s.gyro_radps - x.gyro_bias_radps;
        let tau = self.opts.imu.lag_ms * 1e-3 - 0.5 * self.last_imu_dt_s;
        let (q_nb, vel, dpos) = if tau != 0.0 {
            let a_n = x.q_nb * (s.accel_mps2 - x.accel_bias_mps2) + self.core.gravity_n;
            (
                x.q_nb * predict::exp_small(&(rate_b * tau)),
                x.vel_ned_mps + a_n * tau,
                x.vel_ned_mps * tau + a_n * (0.5 * tau * tau),
            )
        } else {
            (x.q_nb, x.vel_ned_mps, Vector3::zeros())
        };
        let diag_sqrt = |i: usize| {
            Vector3::new(
                p[(i, i)].max(0.0).sqrt(),
                p[(i + 1, i + 1)].max(0.0).sqrt(),
                p[(i + 2, i + 2)].max(0.0).sqrt(),
            )
        };
        Estimate {
            time_us: s.time_us,
            mode: self.mode,
            q_nb,
            vel_ned_mps: vel,
            pos_ned_m: self.core.frame.map(|_| x.pos_ned_m + dpos),
            pos_rel_start_ned_m: x.pos_ned_m + dpos + self.start_offset_ned_m,
            frame: self.core.frame,
            gyro_bias_radps: x.gyro_bias_radps,
            accel_bias_mps2: x.accel_bias_mps2,
            angular_rate_body_radps: rate_b,
            gyro_bias_std_radps: diag_sqrt(BG),
            pos_std_ned_m: diag_sqrt(POS),
            vel_std_ned_mps: diag_sqrt(VEL),
            att_std_rpy_rad: self.att_std_rpy(&q_nb),
            cov_att_vel_pos: nav_block(p),
            reset_counter: self.reset_counter,
            at_rest,
        }
    }
}

/// The IMU's own low-pass filter delays it by `imu.lag_ms`: the state
/// integrated up to a sample stamped `t` is the vehicle's at `t − lag`. A GPS
/// fix or field reading valid at `t_v` therefore matches the history entry
/// stamped `t_v + lag`: its delay, counted on the IMU's stamps, is
/// `delay − lag`. (The output is predicted forward by the lag instead:
/// [`Estimator::estimate`].)
fn lag_adjusted_gps(o: &EstimatorOptions) -> options::GpsOptions {
    let mut g = o.gps.clone();
    g.delay_ms = (g.delay_ms - o.imu.lag_ms).max(0.0);
    g
}

fn lag_adjusted_mag(o: &EstimatorOptions) -> options::MagOptions {
    let mut m = o.mag.clone();
    m.delay_ms = (m.delay_ms - o.imu.lag_ms).max(0.0);
    m
}

/// The 1σ a start gives the attitude, velocity, position and gyro bias
/// (from the alignment at rest, or an air start's priors).
pub(crate) struct StartStd {
    pub tilt: f64,
    pub yaw: f64,
    pub vel: f64,
    pub pos: f64,
    pub gyro_bias: f64,
}

/// Initial 1σ of every state: the start's for attitude, velocity, position
/// and gyro bias; the configuration's for the rest (the turn-on
/// accelerometer bias by the 3σ rule, the initial baro-bias, magnetic and
/// GPS-error σ). The initial `P` is its square on the diagonal; the
/// observability analysis weighs states by it.
pub(crate) fn initial_std(o: &EstimatorOptions, start: &StartStd) -> [f64; N] {
    let mut sd = [0.0; N];
    let mut set = |first: usize, len: usize, v: f64| sd[first..first + len].fill(v);
    set(ATT, 2, start.tilt);
    set(ATT + 2, 1, start.yaw);
    set(VEL, 3, start.vel);
    set(POS, 3, start.pos);
    set(BG, 3, start.gyro_bias);
    set(BA, 3, o.imu.accel_turn_on_bias_max / 3.0);
    set(BBARO, 1, o.baro.initial_bias_std_m);
    set(MAG_N, 3, o.mag.initial_earth_field_std_gauss);
    set(MAG_B, 3, o.mag.initial_bias_std_gauss);
    set(GPS_ERR, 2, o.gps.correlated_error_std_m);
    set(GPS_ERR + 2, 1, o.gps.correlated_error_std_v_m);
    sd
}

/// States frozen by configuration (sensors disabled, optional states off).
fn configured_mask(o: &EstimatorOptions) -> StateMask {
    let mut m = StateMask::all();
    if !o.imu.estimate_accel_bias {
        m.set_block(BA, 3, false);
    }
    if !(o.baro.enabled && o.baro.estimate_bias) {
        m.set_block(BBARO, 1, false);
    }
    if !(o.mag.enabled && o.mag.estimate_earth_field) {
        m.set_block(MAG_N, 3, false);
    }
    if !(o.mag.enabled && o.mag.estimate_bias) {
        m.set_block(MAG_B, 3, false);
    }
    if !o.gps.enabled || o.gps.correlated_error_consider {
        m.set_block(GPS_ERR, 3, false);
    }
    m
}

fn new_rest(o: &EstimatorOptions) -> RestDetector {
    let z = &o.zupt;
    RestDetector::new(
        RestThresholds {
            window_s: z.window_s,
            gyro_max_radps: z.gyro_max_radps,
            gyro_std_max_radps: z.gyro_std_max_radps,
            accel_std_max_mps2: z.accel_std_max_mps2,
            accel_norm_tolerance_mps2: z.accel_norm_tolerance_mps2,
        },
        // Enough for the window at 2 kHz.
        (z.window_s * 2000.0).ceil() as usize + 8,
    )
}

/// Continuous process noise from the sensor figures (see `options`).
pub fn process_noise(o: &EstimatorOptions) -> ProcessNoise {
    let mut q = [0.0; N];
    let mut set = |start: usize, len: usize, v: f64| {
        for qi in q.iter_mut().skip(start).take(len) {
            *qi = v;
        }
    };
    set(ATT, 3, o.imu.gyro_noise_density.powi(2));
    set(VEL, 3, o.imu.accel_noise_density.powi(2));
    set(BG, 3, o.imu.gyro_bias_random_walk.powi(2));
    set(BA, 3, o.imu.accel_bias_random_walk.powi(2));
    set(BBARO, 1, o.baro.bias_random_walk.powi(2));
    set(MAG_N, 3, o.mag.earth_field_random_walk.powi(2));
    set(MAG_B, 3, o.mag.bias_random_walk.powi(2));
    set(GPS_ERR, 2, o.gps.correlated_error_std_m.powi(2));
    set(GPS_ERR + 2, 1, o.gps.correlated_error_std_v_m.powi(2));
    ProcessNoise {
        qc_diag: q,
        gps_err_tau_s: o.gps.correlated_error_time_s,
    }
}

fn new_core(o: &EstimatorOptions, mask: StateMask) -> Core {
    let f = &o.filter;
    let mut floors = [0.0; N];
    for (i, fl) in floors.iter_mut().enumerate() {
        *fl = match i {
            ATT..=2 => f.min_att_std_deg.to_radians().powi(2),
            VEL..=5 => f.min_vel_std_mps.powi(2),
            POS..=8 => f.min_pos_std_m.powi(2),
            _ => 0.0,
        };
    }
    let disc = f.discretization;
    let mut core = Core::new(
        process_noise(o),
        disc,
        f.covariance_period_ms * 1e-3,
        floors,
        mask,
        f.default_lat_deg.to_radians(),
        f.default_alt_m,
    );
    if o.imu.vibration_adaptive {
        core.vibration = Some(vibration::VibrationMeter::new(
            o.imu.vibration_time_constant_s,
        ));
    }
    core
}

#[cfg(test)]
mod tests {
    use super::*;

    /// An IMU sample at rest, level (200 Hz streams in these tests).
    fn imu_at_rest(time_us: u64) -> Sample {
        Sample::Imu(ImuSample {
            time_us,
            accel_mps2: Vector3::new(0.0, 0.0, -9.81),
            gyro_radps: Vector3::zeros(),
            temperature_c: None,
        })
    }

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
                est.process(&Sample::Baro(crate::sample::BaroSample {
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
    fn a_negative_variance_resets_the_estimator_with_its_reason() {
        let opts = crate::config::Config::embedded_default().estimator_options();
        let mut est = Estimator::new(&opts);
        est.process(&imu_at_rest(1_000_000));
        est.process(&imu_at_rest(1_005_000));
        assert_eq!(est.counters.resets, 0);
        // Finite, but not a variance: P has lost its structure. (The guard
        // runs after every sample; an IMU sample while waiting returns
        // before the filter runs, so a barometer sample brings it here.)
        est.core.p[(BG, BG)] = -1e-12;
        est.process(&Sample::Baro(crate::sample::BaroSample {
            time_us: 1_010_000,
            pressure_pa: 95_000.0,
            temperature_c: None,
        }));
        assert_eq!(est.counters.resets, 1);
        assert_eq!(est.last_reset(), Some(ResetReason::NonFinite));
        assert!((0..N).all(|i| est.core.p[(i, i)] >= 0.0));
    }
}
