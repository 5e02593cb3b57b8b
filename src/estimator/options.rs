//! The estimator's options (the `[imu]`, `[gps]`, `[baro]`, `[mag]`, `[zupt]`,
//! `[tilt]`, `[align]` and `[estimator]` config sections), with the rules that
//! turn sensor figures into filter noise.
//!
//! Noise conventions (continuous time, as an Allan-variance analysis reports them):
//! - white noise density `N` (rad/s/√Hz, m/s²/√Hz): the discrete covariance
//!   over a step Δt is `Q = N² Δt` (velocity / angle random walk);
//! - bias random walk `K` (rad/s/√s, m/s²/√s): `Q = K² Δt` on the bias.
//!   From a "max drift over T" figure, the notes' 3σ rule gives
//!   `K² = (1/T)(max drift / 3)²` (see `crate::noise` for the helpers);
//! - measurement noise is a 1σ value; from a max error, `σ = max / 3`.

use serde::{Deserialize, Serialize};

pub use super::predict::Discretization;
use crate::validate::{RangeError, Validator};

/// What GPS_RAW_INT `vel` is (`gps.speed`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum GpsSpeed {
    /// Decided from climbs and descents (see `aid::gps_speed`).
    Auto,
    /// Ground speed, as MAVLink defines it.
    Horizontal,
    /// |v_NED|: PX4 with a DroneCAN GNSS.
    #[serde(rename = "3d")]
    ThreeD,
}

/// How the magnetometer is fused (`mag.fusion`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum MagFusion {
    /// 3-axis while the field looks like the model, heading-only when disturbed.
    Auto,
    #[serde(rename = "3d")]
    ThreeD,
    Heading,
}

/// Where the declination comes from (`mag.declination_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum DeclinationSource {
    /// The embedded World Magnetic Model at the current position.
    Wmm,
    /// `mag.declination_deg`.
    Config,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ImuOptions {
    /// Gyro white noise (angle random walk), rad/s/√Hz.
    pub gyro_noise_density: f64,
    /// Accelerometer white noise (velocity random walk), m/s²/√Hz. Include
    /// vibration: in flight it dominates the high-frequency error.
    pub accel_noise_density: f64,
    /// Gyro bias random walk, rad/s/√s.
    pub gyro_bias_random_walk: f64,
    /// Accelerometer bias random walk, m/s²/√s.
    pub accel_bias_random_walk: f64,
    /// Group delay of the autopilot's own IMU low-pass filter, ms (ArduPilot
    /// INS_GYRO_FILTER/INS_ACCEL_FILTER 20 Hz: ≈ 9 ms measured on the SITL
    /// flight). Output is predicted forward by it; aiding delays are
    /// counted against it.
    pub lag_ms: f64,
    /// Raise the white-noise densities to the vibration measured in flight
    /// (`estimator::vibration`); the configured densities are the floor.
    pub vibration_adaptive: bool,
    /// Averaging time of the vibration measurement, s.
    pub vibration_time_constant_s: f64,
    /// Largest gyro turn-on bias, rad/s; the initial bias σ is a third of it.
    pub gyro_turn_on_bias_max: f64,
    /// Largest accelerometer turn-on bias, m/s²; the initial bias σ is a third of it.
    pub accel_turn_on_bias_max: f64,
    /// Estimate the accelerometer bias (else it stays at zero, frozen).
    pub estimate_accel_bias: bool,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct GpsOptions {
    pub enabled: bool,
    /// Receiver latency, ms: the fix is valid this long before its timestamp.
    pub delay_ms: f64,
    pub min_fix_type: u8,
    pub min_satellites: u8,
    /// Largest reported horizontal accuracy accepted, m.
    pub max_h_acc_m: f64,
    /// The checks must pass continuously this long before the first use, s.
    pub good_time_s: f64,
    /// σ used when the receiver reports no accuracy, m / m / m/s.
    pub default_h_acc_m: f64,
    pub default_v_acc_m: f64,
    pub default_vel_acc_mps: f64,
    /// Time-correlated part of the GPS error (first-order Gauss–Markov):
    /// horizontal and vertical σ, m, and correlation time, s.
    pub correlated_error_std_m: f64,
    pub correlated_error_std_v_m: f64,
    pub correlated_error_time_s: f64,
    /// Treat the correlated error as a *consider* state (Schmidt): its
    /// uncertainty enters every gain and `P`, but it is never estimated.
    pub correlated_error_consider: bool,
    /// The white part of the reported accuracy: R = (fraction × h_acc)².
    pub white_noise_fraction: f64,
    /// Lower bounds on the σ used (receivers are often optimistic), m / m/s.
    pub min_pos_std_m: f64,
    pub min_vel_std_mps: f64,
    /// Fuse GPS altitude (makes the barometer bias observable).
    pub fuse_height: bool,
    /// Chi-square gate, expressed in σ of a 1-D innovation.
    pub gate_sigma: f64,
    /// Rejected continuously this long → reset position/velocity to GPS, s.
    pub reset_after_s: f64,
    /// No fused fix for this long → dead reckoning, s.
    pub timeout_s: f64,
    /// What GPS_RAW_INT `vel` is.
    pub speed: GpsSpeed,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct BaroOptions {
    pub enabled: bool,
    /// Estimate the baro bias state (false: a consider state, in `P` with
    /// `initial_bias_std_m` but never corrected: fixed at the baro − GPS
    /// height offset of the first fix, 0 before it).
    pub estimate_bias: bool,
    /// Altitude noise, 1σ, m.
    pub noise_m: f64,
    /// Bias random walk, m/√s.
    pub bias_random_walk: f64,
    /// Initial bias σ at the first GPS height, m.
    pub initial_bias_std_m: f64,
    pub gate_sigma: f64,
    /// Rotor wash near the ground raises the static pressure, so the baro
    /// reads low at take-off and landing: within `ground_effect_height_m` of
    /// the height of the last rest (and 5 s of leaving it) this 1σ is added
    /// to `noise_m`, m; 0 = off (see `aid::baro::measurement_sigma_m`).
    pub ground_effect_std_m: f64,
    pub ground_effect_height_m: f64,
    /// Fuse at most at this rate, Hz: the samples in between are averaged
    /// (see `aid::baro`). At least 1 Hz: a window's mean time must stay
    /// inside the state history (512 IMU samples, 2.6 s at 200 Hz).
    pub fuse_rate_hz: f64,
    /// Rejected by the gate this long without a fused window in between
    /// (a step in the pressure, not a spike): reset, s. With GPS height the
    /// baro bias is reset so that the baro agrees with the height; without
    /// it the height is reset to the baro (see `aid::baro`).
    pub reset_after_s: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MagOptions {
    pub enabled: bool,
    pub fusion: MagFusion,
    /// Per-axis noise, 1σ, gauss.
    pub noise_gauss: f64,
    /// Heading noise for heading-only fusion, 1σ, degrees.
    pub heading_noise_deg: f64,
    pub declination_source: DeclinationSource,
    pub declination_deg: f64,
    /// Date at which the WMM is evaluated, YYYY-MM-DD.
    pub model_date: String,
    /// The field is "disturbed" when its norm differs from the model's by more
    /// than this fraction, or its inclination by more than `inclination_tolerance_deg`.
    pub norm_tolerance: f64,
    pub inclination_tolerance_deg: f64,
    /// Fuse at most at this rate (samples in between are averaged), Hz; at
    /// least 1 Hz (see `BaroOptions::fuse_rate_hz`).
    pub fuse_rate_hz: f64,
    /// How much older the field reading is than the timestamp it arrives
    /// with (ArduPilot's HIGHRES_IMU carries the latest 10 Hz compass
    /// reading, ≈ 45 ms old), ms: fused against the attitude of that time.
    pub delay_ms: f64,
    /// Estimate the earth-field and the body hard-iron bias states (false:
    /// each frozen at its prior, kept in `P` as a consider state, never
    /// corrected; the field's prior is the WMM's once the origin is known).
    pub estimate_earth_field: bool,
    pub estimate_bias: bool,
    /// Random walk of the earth-field and body-bias states, gauss/√s.
    pub earth_field_random_walk: f64,
    pub bias_random_walk: f64,
    /// Initial σ of the body bias, gauss; of the earth field around the model, gauss.
    pub initial_bias_std_gauss: f64,
    pub initial_earth_field_std_gauss: f64,
    pub gate_sigma: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ZuptOptions {
    pub enabled: bool,
    /// Zero-velocity pseudo-measurement σ, m/s (the notes' "very small uncertainty").
    pub velocity_noise_mps: f64,
    /// Zero-angular-rate pseudo-measurement σ on the gyro bias, rad/s.
    pub angular_rate_noise_radps: f64,
    pub rate_hz: f64,
    /// Rest detector: window length, s, and thresholds over that window.
    pub window_s: f64,
    pub gyro_max_radps: f64,
    pub gyro_std_max_radps: f64,
    pub accel_std_max_mps2: f64,
    /// |mean specific force| must be within this of gravity, m/s².
    pub accel_norm_tolerance_mps2: f64,
    /// Not at rest while a recent 3-D GPS fix reports a horizontal speed
    /// above this, m/s: a smooth take-off roll looks like rest to the IMU
    /// (0.9 m/s² forward changes |f| by only 0.04 m/s²).
    pub gps_speed_max_mps: f64,
    /// Once the attitude and biases are estimated: largest bias-corrected
    /// rate, rad/s, and horizontal specific force in NED, m/s², still at rest.
    pub rate_max_aligned_radps: f64,
    pub horizontal_accel_max_mps2: f64,
    /// No rest while the autopilot says the vehicle flies (EXTENDED_SYS_STATE
    /// landed_state; a disarm after an armed HEARTBEAT means it is down);
    /// see `estimator::airborne`.
    pub use_autopilot_state: bool,
    /// Without the autopilot's word: taken off once this far above where it
    /// last rested (baro height), m, and no rest until it is back within
    /// `landed_height_m` of that height.
    pub takeoff_height_m: f64,
    pub landed_height_m: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TiltOptions {
    pub enabled: bool,
    /// Specific-force direction noise, 1σ, m/s² per axis.
    pub noise_mps2: f64,
    pub rate_hz: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AlignOptions {
    /// Rest needed before coarse alignment, s.
    pub min_rest_s: f64,
    /// Fine alignment lasts at least this long, s …
    pub min_fine_s: f64,
    /// … and until these 1σ values are reached.
    pub tilt_std_deg: f64,
    pub yaw_std_deg: f64,
    /// No rest within this time but GPS velocity available: start in the air, s.
    pub air_start_after_s: f64,
    /// σ of the initial attitude in an air start, degrees.
    pub air_start_tilt_std_deg: f64,
}

#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct FilterOptions {
    /// `first_order` (F = I + AΔt, Q = QcΔt) or `exact` (F = e^{AΔt}, Q by Van Loan).
    pub discretization: Discretization,
    /// IMU samples are accumulated for at least this long before the
    /// covariance is propagated, ms (0 = every sample). The nominal state is
    /// integrated on every sample regardless.
    pub covariance_period_ms: f64,
    /// Location assumed for gravity and earth rate before the first GPS fix.
    pub default_lat_deg: f64,
    pub default_lon_deg: f64,
    pub default_alt_m: f64,
    /// Variance floors, applied after each update.
    pub min_att_std_deg: f64,
    pub min_vel_std_mps: f64,
    pub min_pos_std_m: f64,
    /// Move the local NED origin to the vehicle once it is this far from it
    /// (horizontally), m: the origin's NED axes tilt from the local vertical
    /// by distance / earth radius (0.05° per 5 km); 0 = never.
    pub reanchor_distance_m: f64,
    /// Anchor the local frame at the autopilot's origin (GPS_GLOBAL_ORIGIN)
    /// once it says one: ODOMETRY positions are then in the autopilot's own
    /// frame, across a restart of mavnav too; no re-anchoring while so.
    pub follow_autopilot_origin: bool,
}

/// All estimator options.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EstimatorOptions {
    pub imu: ImuOptions,
    pub gps: GpsOptions,
    pub baro: BaroOptions,
    pub mag: MagOptions,
    pub zupt: ZuptOptions,
    pub tilt: TiltOptions,
    pub align: AlignOptions,
    pub filter: FilterOptions,
}

impl ImuOptions {
    /// The ranges of the `[imu]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("imu");
        v.float("gyro_noise_density", self.gyro_noise_density, 1e-7, 1.0)?;
        v.float("accel_noise_density", self.accel_noise_density, 1e-6, 10.0)?;
        v.float(
            "gyro_bias_random_walk",
            self.gyro_bias_random_walk,
            0.0,
            0.1,
        )?;
        v.float(
            "accel_bias_random_walk",
            self.accel_bias_random_walk,
            0.0,
            1.0,
        )?;
        v.float(
            "gyro_turn_on_bias_max",
            self.gyro_turn_on_bias_max,
            1e-5,
            1.0,
        )?;
        v.float(
            "accel_turn_on_bias_max",
            self.accel_turn_on_bias_max,
            1e-4,
            5.0,
        )?;
        v.float("lag_ms", self.lag_ms, 0.0, 200.0)?;
        v.float(
            "vibration_time_constant_s",
            self.vibration_time_constant_s,
            0.1,
            600.0,
        )?;
        Ok(())
    }
}

impl GpsOptions {
    /// The ranges of the `[gps]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("gps");
        v.float("delay_ms", self.delay_ms, 0.0, 1000.0)?;
        v.int("min_fix_type", self.min_fix_type as i64, 2, 6)?;
        v.int("min_satellites", self.min_satellites as i64, 0, 40)?;
        v.float("max_h_acc_m", self.max_h_acc_m, 0.01, 1000.0)?;
        v.float("good_time_s", self.good_time_s, 0.0, 60.0)?;
        v.float("default_h_acc_m", self.default_h_acc_m, 0.01, 100.0)?;
        v.float("default_v_acc_m", self.default_v_acc_m, 0.01, 100.0)?;
        v.float("default_vel_acc_mps", self.default_vel_acc_mps, 0.01, 10.0)?;
        v.float(
            "correlated_error_std_m",
            self.correlated_error_std_m,
            0.001,
            100.0,
        )?;
        v.float(
            "correlated_error_std_v_m",
            self.correlated_error_std_v_m,
            0.001,
            100.0,
        )?;
        v.float(
            "correlated_error_time_s",
            self.correlated_error_time_s,
            0.1,
            10_000.0,
        )?;
        v.float("white_noise_fraction", self.white_noise_fraction, 0.01, 1.0)?;
        v.float("min_pos_std_m", self.min_pos_std_m, 0.001, 100.0)?;
        v.float("min_vel_std_mps", self.min_vel_std_mps, 0.001, 10.0)?;
        v.float("gate_sigma", self.gate_sigma, 1.0, 100.0)?;
        v.float("reset_after_s", self.reset_after_s, 0.1, 600.0)?;
        v.float("timeout_s", self.timeout_s, 0.1, 60.0)?;
        Ok(())
    }
}

impl BaroOptions {
    /// The ranges of the `[baro]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("baro");
        v.float("noise_m", self.noise_m, 0.001, 100.0)?;
        v.float("ground_effect_std_m", self.ground_effect_std_m, 0.0, 50.0)?;
        v.float(
            "ground_effect_height_m",
            self.ground_effect_height_m,
            0.0,
            50.0,
        )?;
        v.float("fuse_rate_hz", self.fuse_rate_hz, 1.0, 1000.0)?;
        v.float("reset_after_s", self.reset_after_s, 0.1, 600.0)?;
        v.float("bias_random_walk", self.bias_random_walk, 0.0, 10.0)?;
        v.float("initial_bias_std_m", self.initial_bias_std_m, 0.01, 1000.0)?;
        v.float("gate_sigma", self.gate_sigma, 1.0, 100.0)?;
        Ok(())
    }
}

impl MagOptions {
    /// The ranges of the `[mag]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("mag");
        v.float("noise_gauss", self.noise_gauss, 1e-5, 1.0)?;
        v.float("heading_noise_deg", self.heading_noise_deg, 0.01, 90.0)?;
        v.float("declination_deg", self.declination_deg, -180.0, 180.0)?;
        if super::magfield::parse_date(&self.model_date).is_none() {
            return Err(v.error(
                "model_date",
                format!("\"{}\"", self.model_date),
                "a date YYYY-MM-DD".into(),
            ));
        }
        v.float("norm_tolerance", self.norm_tolerance, 0.0, 10.0)?;
        v.float(
            "inclination_tolerance_deg",
            self.inclination_tolerance_deg,
            0.0,
            90.0,
        )?;
        v.float("fuse_rate_hz", self.fuse_rate_hz, 1.0, 1000.0)?;
        v.float("delay_ms", self.delay_ms, 0.0, 500.0)?;
        v.float(
            "earth_field_random_walk",
            self.earth_field_random_walk,
            0.0,
            1.0,
        )?;
        v.float("bias_random_walk", self.bias_random_walk, 0.0, 1.0)?;
        v.float(
            "initial_bias_std_gauss",
            self.initial_bias_std_gauss,
            1e-5,
            10.0,
        )?;
        v.float(
            "initial_earth_field_std_gauss",
            self.initial_earth_field_std_gauss,
            1e-5,
            10.0,
        )?;
        v.float("gate_sigma", self.gate_sigma, 1.0, 100.0)?;
        Ok(())
    }
}

impl ZuptOptions {
    /// The ranges of the `[zupt]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("zupt");
        v.float("velocity_noise_mps", self.velocity_noise_mps, 1e-4, 10.0)?;
        v.float(
            "angular_rate_noise_radps",
            self.angular_rate_noise_radps,
            1e-6,
            1.0,
        )?;
        v.float("rate_hz", self.rate_hz, 0.1, 1000.0)?;
        v.float("window_s", self.window_s, 0.05, 2.0)?;
        v.float("gyro_max_radps", self.gyro_max_radps, 1e-4, 10.0)?;
        v.float("gyro_std_max_radps", self.gyro_std_max_radps, 1e-5, 10.0)?;
        v.float("accel_std_max_mps2", self.accel_std_max_mps2, 1e-4, 10.0)?;
        v.float(
            "accel_norm_tolerance_mps2",
            self.accel_norm_tolerance_mps2,
            1e-3,
            10.0,
        )?;
        v.float("gps_speed_max_mps", self.gps_speed_max_mps, 0.05, 100.0)?;
        v.float(
            "rate_max_aligned_radps",
            self.rate_max_aligned_radps,
            1e-4,
            10.0,
        )?;
        v.float(
            "horizontal_accel_max_mps2",
            self.horizontal_accel_max_mps2,
            1e-3,
            10.0,
        )?;
        v.float("takeoff_height_m", self.takeoff_height_m, 0.1, 100.0)?;
        v.float(
            "landed_height_m",
            self.landed_height_m,
            0.01,
            self.takeoff_height_m,
        )?;
        Ok(())
    }
}

impl TiltOptions {
    /// The ranges of the `[tilt]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("tilt");
        v.float("noise_mps2", self.noise_mps2, 1e-4, 10.0)?;
        v.float("rate_hz", self.rate_hz, 0.1, 1000.0)?;
        Ok(())
    }
}

impl AlignOptions {
    /// The ranges of the `[align]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("align");
        v.float("min_rest_s", self.min_rest_s, 0.1, 600.0)?;
        v.float("min_fine_s", self.min_fine_s, 0.0, 600.0)?;
        v.float("tilt_std_deg", self.tilt_std_deg, 0.01, 45.0)?;
        v.float("yaw_std_deg", self.yaw_std_deg, 0.01, 180.0)?;
        v.float("air_start_after_s", self.air_start_after_s, 0.1, 600.0)?;
        v.float(
            "air_start_tilt_std_deg",
            self.air_start_tilt_std_deg,
            0.1,
            90.0,
        )?;
        Ok(())
    }
}

impl FilterOptions {
    /// The ranges of the `[filter]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("filter");
        v.float(
            "covariance_period_ms",
            self.covariance_period_ms,
            0.0,
            100.0,
        )?;
        v.float("default_lat_deg", self.default_lat_deg, -90.0, 90.0)?;
        v.float("default_lon_deg", self.default_lon_deg, -180.0, 180.0)?;
        v.float("default_alt_m", self.default_alt_m, -500.0, 20_000.0)?;
        v.float("min_att_std_deg", self.min_att_std_deg, 0.0, 10.0)?;
        v.float("min_vel_std_mps", self.min_vel_std_mps, 0.0, 10.0)?;
        v.float("min_pos_std_m", self.min_pos_std_m, 0.0, 100.0)?;
        v.float("reanchor_distance_m", self.reanchor_distance_m, 0.0, 1.0e7)?;
        Ok(())
    }
}

impl EstimatorOptions {
    /// Every estimator section's ranges, in config order.
    pub fn validate(&self) -> Result<(), RangeError> {
        self.imu.validate()?;
        self.gps.validate()?;
        self.baro.validate()?;
        self.mag.validate()?;
        self.zupt.validate()?;
        self.tilt.validate()?;
        self.align.validate()?;
        self.filter.validate()
    }
}
