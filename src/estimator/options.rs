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
    /// What GPS_RAW_INT `vel` is: "horizontal" (ground speed, as MAVLink
    /// defines it), "3d" (|v_NED|: PX4 with a DroneCAN GNSS), or "auto"
    /// (decided from climbs and descents; see `aid::gps`).
    pub speed: String,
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
    /// "auto" (3-axis while the field looks like the model, heading-only when
    /// disturbed), "3d", or "heading".
    pub fusion: String,
    /// Per-axis noise, 1σ, gauss.
    pub noise_gauss: f64,
    /// Heading noise for heading-only fusion, 1σ, degrees.
    pub heading_noise_deg: f64,
    /// "wmm": declination from the embedded World Magnetic Model at the
    /// current position; "config": use `declination_deg`.
    pub declination_source: String,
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
    /// "first_order" (F = I + AΔt, Q = QcΔt) or "exact" (F = e^{AΔt}, Q by Van Loan).
    pub discretization: String,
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
