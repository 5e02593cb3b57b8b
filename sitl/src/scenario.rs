//! Scenario files: the flight plan, location, sensor error figures and scripted
//! faults of one simulated flight, as TOML. The shipped scenarios are embedded
//! (so a name works from any directory); a path to a file works too.
//!
//! Every field has a default (consumer MEMS IMU, 5 Hz GPS with ~1 m correlated
//! error, 50 Hz baro and magnetometer, small residual hard iron), so a scenario
//! file only states what differs. Units are in the field names.

use anyhow::{Context, bail};
use serde::Deserialize;

use crate::faults::Fault;

/// The shipped scenarios, name → TOML text.
const SHIPPED: &[(&str, &str)] = &[
    ("survey", include_str!("../scenarios/survey.toml")),
    ("figure8", include_str!("../scenarios/figure8.toml")),
    ("cruise", include_str!("../scenarios/cruise.toml")),
    ("air_start", include_str!("../scenarios/air_start.toml")),
    ("hover", include_str!("../scenarios/hover.toml")),
    (
        "survey_faults",
        include_str!("../scenarios/survey_faults.toml"),
    ),
];

/// Names of the shipped scenarios, in a stable order.
pub fn list_scenarios() -> Vec<&'static str> {
    SHIPPED.iter().map(|(n, _)| *n).collect()
}

/// One simulated flight.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Scenario {
    /// Short name (the file stem for shipped ones).
    pub name: String,
    /// One line for humans.
    #[serde(default)]
    pub description: String,
    /// Master seed: every random stream is derived from it.
    pub seed: u64,
    /// Length of the flight, s; defaults to the sum of the segment durations.
    #[serde(default)]
    pub duration_s: Option<f64>,
    /// `multicopter` (HEARTBEAT type quadrotor) or `fixed_wing`.
    #[serde(default = "default_vehicle")]
    pub vehicle: String,
    /// Where and when.
    pub location: Location,
    /// Initial state.
    #[serde(default)]
    pub start: Start,
    /// The flight plan, in order.
    #[serde(rename = "segment", default)]
    pub segments: Vec<Segment>,
    /// Inertial sensor figures.
    #[serde(default)]
    pub imu: ImuConfig,
    /// Magnetometer figures.
    #[serde(default)]
    pub mag: MagConfig,
    /// Barometer figures.
    #[serde(default)]
    pub baro: BaroConfig,
    /// GNSS receiver figures.
    #[serde(default)]
    pub gps: GpsConfig,
    /// The autopilot's own (onboard) estimate streamed as ATTITUDE / LOCAL_POSITION_NED.
    #[serde(default)]
    pub onboard: OnboardConfig,
    /// Scripted faults.
    #[serde(default)]
    pub faults: Vec<Fault>,
    /// PX4 `MAV_ODOM_LP`: stream back the ODOMETRY received (default off, as on PX4).
    #[serde(default)]
    pub px4_odom_loopback: bool,
    /// PX4's HIGHRES_IMU has EKF2's bias estimates subtracted (SCALED_IMU
    /// not): with this, the mock subtracts a slowly wandering "EKF2 bias"
    /// (accel ±0.2 m/s², gyro ±2 mrad/s, mag ±0.02 G; periods of minutes,
    /// as EKF2's moved on PX4's SIH). Default off.
    #[serde(default)]
    pub px4_ekf2_bias_wander: bool,
    /// How much of the vehicle's state (armed flag, land detector) the
    /// autopilot sends: `full` (default), `armed` or `none`
    /// (see `vehicle_state`).
    #[serde(default)]
    pub autopilot_state: AutopilotState,
}

/// How much of the vehicle's state the mock autopilot sends.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum AutopilotState {
    /// HEARTBEAT armed flag and EXTENDED_SYS_STATE.
    #[default]
    Full,
    /// HEARTBEAT armed flag only.
    Armed,
    /// Neither (every HEARTBEAT disarmed, no EXTENDED_SYS_STATE).
    None,
}

fn default_vehicle() -> String {
    "multicopter".into()
}

/// Location and date of the flight.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Location {
    /// WGS-84 latitude of the start point, degrees.
    pub lat_deg: f64,
    /// WGS-84 longitude of the start point, degrees.
    pub lon_deg: f64,
    /// Altitude of the start point above mean sea level, m (geoid undulation taken as 0).
    pub alt_m: f64,
    /// Date for the world magnetic model, `YYYY-MM-DD`.
    #[serde(default = "default_date")]
    pub date: String,
    /// UNIX time of the scenario's start, s (SYSTEM_TIME, ArduPilot GPS stamps, tlog stamps).
    #[serde(default = "default_unix")]
    pub start_unix_s: u64,
    /// Autopilot boot clock at the scenario's start, s (it booted before the flight).
    #[serde(default = "default_boot")]
    pub boot_time_at_start_s: f64,
}

fn default_date() -> String {
    "2026-06-01".into()
}
fn default_unix() -> u64 {
    1_780_315_200 // 2026-06-01T12:00:00Z
}
fn default_boot() -> f64 {
    12.0
}

/// Initial state of the vehicle.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Start {
    /// Heading at the start, degrees from north.
    #[serde(default)]
    pub yaw_deg: f64,
    /// Initial velocity NED, m/s (non-zero = start in the air).
    #[serde(default)]
    pub velocity_ned_mps: [f64; 3],
    /// Roll and pitch of the ground the vehicle rests on before take-off,
    /// degrees; levelled out smoothly over `liftoff_s` once it moves.
    #[serde(default)]
    pub ground_tilt_deg: [f64; 2],
    /// Time to level out from the ground tilt after the first motion, s.
    #[serde(default = "default_liftoff")]
    pub liftoff_s: f64,
}

fn default_ramp() -> f64 {
    0.2
}

fn default_liftoff() -> f64 {
    2.0
}

impl Default for Start {
    fn default() -> Self {
        Self {
            yaw_deg: 0.0,
            velocity_ned_mps: [0.0; 3],
            ground_tilt_deg: [0.0; 2],
            liftoff_s: default_liftoff(),
        }
    }
}

/// One piece of the flight plan. Each blends smoothly (9th-order smoothstep:
/// derivatives 1–4 vanish at both ends) from the state at its start.
#[derive(Debug, Clone, Deserialize)]
#[serde(tag = "kind", rename_all = "snake_case", deny_unknown_fields)]
pub enum Segment {
    /// Keep the velocity; optionally turn the nose to `yaw_deg`.
    Hold {
        /// Duration, s.
        duration_s: f64,
        /// Heading at the end, degrees (default: keep).
        #[serde(default)]
        yaw_deg: Option<f64>,
    },
    /// Change velocity to `velocity_ned_mps`; optionally turn the nose to `yaw_deg`.
    Accel {
        /// Duration, s.
        duration_s: f64,
        /// Velocity NED at the end, m/s.
        velocity_ned_mps: [f64; 3],
        /// Heading at the end, degrees (default: keep).
        #[serde(default)]
        yaw_deg: Option<f64>,
    },
    /// Turn the horizontal velocity by `turn_deg` at constant speed (positive =
    /// right/clockwise seen from above); the nose turns with it. The turn rate
    /// ramps up smoothly over the first `ramp_fraction` of the segment, holds,
    /// and ramps down over the last; the bank angle follows from the
    /// centripetal acceleration.
    Turn {
        /// Duration, s.
        duration_s: f64,
        /// Heading change, degrees.
        turn_deg: f64,
        /// Fraction of the duration spent ramping the rate in (and again out), 0 < r ≤ ½.
        #[serde(default = "default_ramp")]
        ramp_fraction: f64,
    },
}

impl Segment {
    /// Duration, s.
    pub fn duration_s(&self) -> f64 {
        match self {
            Segment::Hold { duration_s, .. }
            | Segment::Accel { duration_s, .. }
            | Segment::Turn { duration_s, .. } => *duration_s,
        }
    }
}

/// Accelerometer and gyroscope figures (one set for both IMU instances).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ImuConfig {
    /// IMU sample rate of the PX4 flavour (HIGHRES_IMU), Hz.
    pub rate_hz: f64,
    /// IMU sample rate of the ArduPilot flavour (SCALED_IMU stream), Hz.
    pub ardupilot_rate_hz: f64,
    /// Gyro white noise density, °/s/√Hz.
    pub gyro_noise_dps_rthz: f64,
    /// Gyro bias random walk, °/s/√s.
    pub gyro_bias_rw_dps_rts: f64,
    /// Largest turn-on gyro bias per axis, °/s (drawn uniformly in ±).
    pub gyro_turn_on_bias_dps: f64,
    /// Gyro scale-factor error, ppm (1σ, drawn per axis).
    pub gyro_scale_ppm: f64,
    /// Gyro range, °/s (saturation).
    pub gyro_range_dps: f64,
    /// Accelerometer white noise density, µg/√Hz.
    pub accel_noise_ug_rthz: f64,
    /// Accelerometer bias random walk, µg/√s.
    pub accel_bias_rw_ug_rts: f64,
    /// Largest turn-on accelerometer bias per axis, mg (drawn uniformly in ±).
    pub accel_turn_on_bias_mg: f64,
    /// Accelerometer scale-factor error, ppm (1σ, drawn per axis).
    pub accel_scale_ppm: f64,
    /// Accelerometer range, g (saturation; the `accel_clip` fault lowers it).
    pub accel_range_g: f64,
}

impl Default for ImuConfig {
    fn default() -> Self {
        Self {
            rate_hz: 200.0,
            ardupilot_rate_hz: 50.0,
            gyro_noise_dps_rthz: 0.005,
            gyro_bias_rw_dps_rts: 0.0005,
            gyro_turn_on_bias_dps: 1.0,
            gyro_scale_ppm: 0.0,
            gyro_range_dps: 2000.0,
            accel_noise_ug_rthz: 120.0,
            accel_bias_rw_ug_rts: 20.0,
            accel_turn_on_bias_mg: 20.0,
            accel_scale_ppm: 0.0,
            accel_range_g: 16.0,
        }
    }
}

/// Magnetometer figures.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MagConfig {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// White noise per axis, gauss (1σ per sample).
    pub noise_gauss: f64,
    /// Residual hard-iron offset, body FRD, gauss.
    pub hard_iron_gauss: [f64; 3],
}

impl Default for MagConfig {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            noise_gauss: 0.002,
            hard_iron_gauss: [0.008, -0.005, 0.006],
        }
    }
}

/// Barometer figures.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaroConfig {
    /// Sample rate, Hz.
    pub rate_hz: f64,
    /// White pressure noise, Pa (1σ per sample; 1 Pa ≈ 8 cm near sea level).
    pub noise_pa: f64,
    /// Altitude bias at the start, m.
    pub initial_bias_m: f64,
    /// Altitude bias random walk, m/√s.
    pub bias_rw_m_rts: f64,
    /// Rotor-wash ground effect (multicopters, armed): near the ground the
    /// static pressure rises and the baro reads low by this much at the
    /// ground, fading linearly to 0 at `ground_effect_height_m`, m; 0 = off.
    pub ground_effect_m: f64,
    /// Height above the start ground where the ground effect ends, m.
    pub ground_effect_height_m: f64,
}

impl Default for BaroConfig {
    fn default() -> Self {
        Self {
            rate_hz: 50.0,
            noise_pa: 1.5,
            initial_bias_m: 2.0,
            bias_rw_m_rts: 0.01,
            ground_effect_m: 0.0,
            ground_effect_height_m: 1.5,
        }
    }
}

/// GNSS receiver figures.
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GpsConfig {
    /// Fix rate, Hz (5–10).
    pub rate_hz: f64,
    /// Stationary 1σ horizontal position error per axis, m (first-order Gauss–Markov).
    pub pos_sigma_h_m: f64,
    /// Stationary 1σ vertical position error, m.
    pub pos_sigma_v_m: f64,
    /// Correlation time of the position error, s.
    pub correlation_s: f64,
    /// White velocity noise per axis, m/s (1σ).
    pub vel_noise_mps: f64,
    /// Time from the fix's validity to the autopilot receiving it, ms.
    pub latency_ms: f64,
    /// Satellites reported.
    pub satellites: u8,
    /// Send the 3-D speed |v_NED| in GPS_RAW_INT `vel` (and the course even
    /// when nearly still), as PX4 does with a DroneCAN GNSS: its uavcan
    /// driver sets `vel_m_s = sqrt(vn² + ve² + vd²)` and the MAVLink stream
    /// sends `vel_m_s` unchanged. MAVLink itself says ground speed.
    pub speed_3d: bool,
}

impl Default for GpsConfig {
    fn default() -> Self {
        Self {
            rate_hz: 5.0,
            // ≈ 0.85 m horizontal RMS: "~1 m correlated error", yet beatable
            // by the 1 m horizontal target only with the estimator's own help.
            pos_sigma_h_m: 0.6,
            pos_sigma_v_m: 1.0,
            correlation_s: 60.0,
            vel_noise_mps: 0.08,
            latency_ms: 60.0,
            satellites: 14,
            speed_3d: false,
        }
    }
}

/// Error figures of the autopilot's own estimate (ATTITUDE, LOCAL_POSITION_NED),
/// slowly varying (first-order Gauss–Markov with a 20 s correlation time).
#[derive(Debug, Clone, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct OnboardConfig {
    /// Roll/pitch error, degrees (1σ).
    pub tilt_sigma_deg: f64,
    /// Yaw error, degrees (1σ).
    pub yaw_sigma_deg: f64,
    /// Position error per axis, m (1σ).
    pub pos_sigma_m: f64,
    /// Velocity error per axis, m/s (1σ).
    pub vel_sigma_mps: f64,
}

impl Default for OnboardConfig {
    fn default() -> Self {
        Self {
            tilt_sigma_deg: 0.2,
            yaw_sigma_deg: 1.0,
            pos_sigma_m: 0.4,
            vel_sigma_mps: 0.05,
        }
    }
}

impl Scenario {
    /// Load a shipped scenario by name, or a TOML file by path.
    pub fn load(name_or_path: &str) -> anyhow::Result<Scenario> {
        if let Some((_, text)) = SHIPPED.iter().find(|(n, _)| *n == name_or_path) {
            return Self::from_toml_str(text)
                .with_context(|| format!("shipped scenario `{name_or_path}`"));
        }
        let path = std::path::Path::new(name_or_path);
        if !path.exists() {
            bail!(
                "no scenario named `{name_or_path}` (shipped: {}) and no such file",
                list_scenarios().join(", ")
            );
        }
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("reading scenario file {}", path.display()))?;
        Self::from_toml_str(&text).with_context(|| format!("scenario file {}", path.display()))
    }

    /// Parse and validate a scenario from TOML text.
    pub fn from_toml_str(text: &str) -> anyhow::Result<Scenario> {
        let sc: Scenario = toml::from_str(text)?;
        sc.validate()?;
        Ok(sc)
    }

    /// The autopilot's boot clock, µs (the stamp of every message it sends,
    /// so of every estimate), `scenario_s` seconds into the scenario: fault
    /// windows are scenario time, `score --from/--to` boot time.
    pub fn boot_time_us(&self, scenario_s: f64) -> u64 {
        ((self.location.boot_time_at_start_s + scenario_s) * 1e6) as u64
    }

    /// Length of the flight, s.
    pub fn duration_s(&self) -> f64 {
        self.duration_s
            .unwrap_or_else(|| self.segments.iter().map(Segment::duration_s).sum())
    }

    /// IMU sample rate for a flavour, Hz.
    pub fn imu_rate_hz(&self, flavour: crate::flavour::Flavour) -> f64 {
        match flavour {
            crate::flavour::Flavour::Px4 => self.imu.rate_hz,
            crate::flavour::Flavour::ArduPilot => self.imu.ardupilot_rate_hz,
        }
    }

    /// `(year, day of year)` of the scenario date.
    pub fn date_ordinal(&self) -> anyhow::Result<(i32, u16)> {
        let parts: Vec<&str> = self.location.date.split('-').collect();
        let bad = || anyhow::anyhow!("location.date `{}` is not YYYY-MM-DD", self.location.date);
        if parts.len() != 3 {
            return Err(bad());
        }
        let y: i32 = parts[0].parse().map_err(|_| bad())?;
        let m: usize = parts[1].parse().map_err(|_| bad())?;
        let d: u16 = parts[2].parse().map_err(|_| bad())?;
        if !(1..=12).contains(&m) || d == 0 || d > 31 {
            return Err(bad());
        }
        let leap = (y % 4 == 0 && y % 100 != 0) || y % 400 == 0;
        let days = [
            31,
            if leap { 29 } else { 28 },
            31,
            30,
            31,
            30,
            31,
            31,
            30,
            31,
            30,
            31,
        ];
        let ord: u16 = days[..m - 1].iter().sum::<u16>() + d;
        Ok((y, ord))
    }

    fn validate(&self) -> anyhow::Result<()> {
        let pos = |v: f64, what: &str| -> anyhow::Result<()> {
            if !(v.is_finite() && v > 0.0) {
                bail!("{what} must be a positive number, got {v}");
            }
            Ok(())
        };
        pos(self.imu.rate_hz, "imu.rate_hz")?;
        pos(self.imu.ardupilot_rate_hz, "imu.ardupilot_rate_hz")?;
        pos(self.mag.rate_hz, "mag.rate_hz")?;
        pos(self.baro.rate_hz, "baro.rate_hz")?;
        pos(self.gps.rate_hz, "gps.rate_hz")?;
        pos(self.gps.correlation_s, "gps.correlation_s")?;
        pos(self.start.liftoff_s, "start.liftoff_s")?;
        if self.imu.rate_hz > 2000.0 || self.imu.ardupilot_rate_hz > 2000.0 {
            bail!("IMU rates above 2000 Hz are not supported");
        }
        for (i, s) in self.segments.iter().enumerate() {
            pos(s.duration_s(), &format!("segment {} duration_s", i + 1))?;
            if let Segment::Turn { ramp_fraction, .. } = s
                && !(*ramp_fraction > 0.0 && *ramp_fraction <= 0.5)
            {
                bail!(
                    "segment {} (turn): ramp_fraction must be within (0, 0.5]",
                    i + 1
                );
            }
        }
        if self.duration_s().is_nan() || self.duration_s() <= 0.0 {
            bail!("the scenario has no segments and no duration_s");
        }
        if self.location.lat_deg.abs() > 89.0 {
            bail!("location.lat_deg must be within ±89°");
        }
        if !["multicopter", "fixed_wing"].contains(&self.vehicle.as_str()) {
            bail!(
                "vehicle must be `multicopter` or `fixed_wing`, got `{}`",
                self.vehicle
            );
        }
        self.date_ordinal()?;
        for f in &self.faults {
            f.validate()?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_shipped_scenario_loads() {
        for name in list_scenarios() {
            let sc = Scenario::load(name).unwrap();
            assert_eq!(sc.name, name);
            assert!(sc.duration_s() > 30.0);
        }
    }

    #[test]
    fn unknown_name_lists_the_shipped_ones() {
        let e = Scenario::load("nope").unwrap_err().to_string();
        assert!(e.contains("survey") && e.contains("air_start"), "{e}");
    }

    #[test]
    fn date_ordinal_counts_leap_days() {
        let mut sc = Scenario::load("survey").unwrap();
        sc.location.date = "2028-03-01".into();
        assert_eq!(sc.date_ordinal().unwrap(), (2028, 61));
    }
}
