//! Configuration: TOML parsed into raw serde structs (unknown keys rejected),
//! then validated into the typed config the rest of the program uses. The
//! default config lives in `config/default.toml` and is embedded in the binary,
//! so every command works with no file. A user file is merged over the default
//! (only the keys it sets change).

use std::path::Path;

use serde::{Deserialize, Serialize};

use crate::estimator::options::{
    AlignOptions, BaroOptions, EstimatorOptions, FilterOptions, GpsOptions, ImuOptions, MagOptions,
    TiltOptions, ZuptOptions,
};

/// The embedded default configuration (`config/default.toml`).
pub const DEFAULT_TOML: &str = include_str!("../config/default.toml");
/// Preset for PX4 streams (`config/px4.toml`).
pub const PX4_TOML: &str = include_str!("../config/px4.toml");
/// Preset for ArduPilot streams (`config/ardupilot.toml`).
pub const ARDUPILOT_TOML: &str = include_str!("../config/ardupilot.toml");

/// Errors that name the file, the key and what is allowed.
#[derive(Debug, thiserror::Error)]
pub enum ConfigError {
    #[error(
        "cannot read config file {path}: {source} (check the path, or omit --config to use the embedded default)"
    )]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("config {origin}: {message}")]
    Parse { origin: String, message: String },
    #[error("config {origin}: `{key}` = {value} is out of range; allowed: {allowed}")]
    Range {
        origin: String,
        key: String,
        value: String,
        allowed: String,
    },
}

/// The whole configuration.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct Config {
    pub decode: DecodeConfig,
    pub imu: ImuOptions,
    pub gps: GpsOptions,
    pub baro: BaroOptions,
    pub mag: MagOptions,
    pub zupt: ZuptOptions,
    pub tilt: TiltOptions,
    pub align: AlignOptions,
    pub filter: FilterOptions,
    pub output: OutputConfig,
}

/// What `run` sends to the autopilot, and how it sets up the streams.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputConfig {
    /// "odometry" (ODOMETRY #331) or "vision" (VISION_POSITION_ESTIMATE + VISION_SPEED_ESTIMATE).
    pub message: String,
    /// Frame conventions: "auto" (from the autopilot's HEARTBEAT), "px4", "ardupilot".
    pub autopilot: String,
    /// "full", "velocity_attitude" or "attitude".
    pub mode: String,
    /// MAV_ESTIMATOR_TYPE: vio | vision | mocap | lidar | naive | gps | gps_ins.
    pub estimator_type: String,
    /// Estimate rate, Hz (of autopilot time; PX4 needs < 200 ms gaps, ArduPilot < 300 ms).
    pub rate_hz: f64,
    /// Our MAVLink system id (usually the autopilot's) and component id
    /// (197 = MAV_COMP_ID_VISUAL_INERTIAL_ODOMETRY).
    pub sysid: u8,
    pub compid: u8,
    /// Request the sensor streams with MAV_CMD_SET_MESSAGE_INTERVAL.
    pub request_streams: bool,
    pub imu_rate_hz: f64,
    pub baro_rate_hz: f64,
    pub gps_rate_hz: f64,
    /// Send STATUSTEXT on state changes (rate-limited).
    pub statustext: bool,
    /// Also request TIMESYNC at this rate, Hz (0 = leave the autopilot's own rate).
    pub timesync_rate_hz: f64,
}

/// How MAVLink messages become samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecodeConfig {
    /// Autopilot system id to listen to; 0 = auto-detect from the first
    /// autopilot HEARTBEAT.
    pub sysid: u8,
    /// Which IMU instance to use: 0 = HIGHRES_IMU id 0 / SCALED_IMU,
    /// 1 = HIGHRES_IMU id 1 / SCALED_IMU2, 2 = id 2 / SCALED_IMU3.
    pub imu_instance: u8,
    /// Where accel+gyro come from: "auto" (HIGHRES_IMU if present, else
    /// SCALED_IMU*), "highres_imu", "scaled_imu", "raw_imu".
    pub imu_source: String,
    /// ArduPilot fills RAW_IMU with the same units as SCALED_IMU (mg, mrad/s,
    /// mgauss); accept it as such only when this is true.
    pub raw_imu_is_scaled: bool,
    /// Where the static pressure comes from: "auto" (SCALED_PRESSURE* if
    /// present, else HIGHRES_IMU abs_pressure), "scaled_pressure", "highres_imu".
    pub baro_source: String,
    /// Which barometer: 0 = SCALED_PRESSURE (or HIGHRES_IMU abs_pressure),
    /// 1 = SCALED_PRESSURE2, 2 = SCALED_PRESSURE3.
    pub baro_instance: u8,
    /// Which GNSS receiver: 0 = GPS_RAW_INT, 1 = GPS2_RAW.
    pub gps_instance: u8,
    /// Reorder buffer length, ms of boot time: samples are released in time
    /// order once they are this much older than the newest one.
    pub reorder_window_ms: u32,
    /// A backwards jump of boot time larger than this, ms, is an autopilot reboot.
    pub reboot_jump_ms: u32,
    /// GPS fixes up to this far behind the released samples, ms, are passed
    /// on (the estimator fuses them at their time of validity) instead of dropped.
    pub gps_late_ms: u32,
}

impl Config {
    /// The embedded default.
    pub fn embedded_default() -> Config {
        Config::from_toml_str(DEFAULT_TOML, "config/default.toml (embedded)")
            .expect("the embedded default config is valid (tested)")
    }

    /// Parse a complete config from TOML text and validate it.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let cfg: Config = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim().to_string(),
        })?;
        cfg.validate(origin)?;
        Ok(cfg)
    }

    /// Merge a user TOML (any subset of keys) over the embedded default.
    pub fn from_overrides(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let mut base: toml::Table =
            toml::from_str(DEFAULT_TOML).expect("the embedded default config is valid TOML");
        let over: toml::Table = toml::from_str(text).map_err(|e| ConfigError::Parse {
            origin: origin.to_string(),
            message: e.to_string().trim().to_string(),
        })?;
        merge_tables(&mut base, over);
        let merged = toml::to_string(&base).expect("a TOML table serializes");
        Config::from_toml_str(&merged, origin)
    }

    /// Load a file over the default, or the default when `path` is `None`.
    /// `px4` and `ardupilot` name the embedded presets.
    pub fn load(path: Option<&Path>) -> Result<Config, ConfigError> {
        match path {
            None => Ok(Config::embedded_default()),
            Some(p) if p.as_os_str() == "px4" => {
                Config::from_overrides(PX4_TOML, "config/px4.toml")
            }
            Some(p) if p.as_os_str() == "ardupilot" => {
                Config::from_overrides(ARDUPILOT_TOML, "config/ardupilot.toml")
            }
            Some(p) => {
                let text = std::fs::read_to_string(p).map_err(|source| ConfigError::Io {
                    path: p.display().to_string(),
                    source,
                })?;
                Config::from_overrides(&text, &p.display().to_string())
            }
        }
    }

    /// The estimator's part of the config.
    pub fn estimator_options(&self) -> EstimatorOptions {
        EstimatorOptions {
            imu: self.imu.clone(),
            gps: self.gps.clone(),
            baro: self.baro.clone(),
            mag: self.mag.clone(),
            zupt: self.zupt.clone(),
            tilt: self.tilt.clone(),
            align: self.align.clone(),
            filter: self.filter.clone(),
        }
    }

    /// The effective config as TOML (what `mavnav config` prints).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serializes")
    }

    fn validate(&self, origin: &str) -> Result<(), ConfigError> {
        let mut v = Validator { origin };
        let d = &self.decode;
        v.int("decode.imu_instance", d.imu_instance as i64, 0, 2)?;
        v.one_of(
            "decode.imu_source",
            &d.imu_source,
            &["auto", "highres_imu", "scaled_imu", "raw_imu"],
        )?;
        if d.imu_source == "raw_imu" && !d.raw_imu_is_scaled {
            return Err(v.range(
                "decode.imu_source",
                "\"raw_imu\"".to_string(),
                "\"raw_imu\" only with decode.raw_imu_is_scaled = true (RAW_IMU units depend on the sensor)".to_string(),
            ));
        }
        v.one_of(
            "decode.baro_source",
            &d.baro_source,
            &["auto", "scaled_pressure", "highres_imu"],
        )?;
        v.int("decode.baro_instance", d.baro_instance as i64, 0, 2)?;
        v.int("decode.gps_instance", d.gps_instance as i64, 0, 1)?;
        v.int(
            "decode.reorder_window_ms",
            d.reorder_window_ms as i64,
            0,
            2000,
        )?;
        v.int("decode.gps_late_ms", d.gps_late_ms as i64, 0, 2000)?;
        v.int(
            "decode.reboot_jump_ms",
            d.reboot_jump_ms as i64,
            100,
            60_000,
        )?;

        let i = &self.imu;
        v.float("imu.gyro_noise_density", i.gyro_noise_density, 1e-7, 1.0)?;
        v.float("imu.accel_noise_density", i.accel_noise_density, 1e-6, 10.0)?;
        v.float(
            "imu.gyro_bias_random_walk",
            i.gyro_bias_random_walk,
            0.0,
            0.1,
        )?;
        v.float(
            "imu.accel_bias_random_walk",
            i.accel_bias_random_walk,
            0.0,
            1.0,
        )?;
        v.float(
            "imu.gyro_turn_on_bias_max",
            i.gyro_turn_on_bias_max,
            1e-5,
            1.0,
        )?;
        v.float(
            "imu.accel_turn_on_bias_max",
            i.accel_turn_on_bias_max,
            1e-4,
            5.0,
        )?;

        let g = &self.gps;
        v.float("gps.delay_ms", g.delay_ms, 0.0, 1000.0)?;
        v.int("gps.min_fix_type", g.min_fix_type as i64, 2, 6)?;
        v.int("gps.min_satellites", g.min_satellites as i64, 0, 40)?;
        v.float("gps.max_h_acc_m", g.max_h_acc_m, 0.01, 1000.0)?;
        v.float("gps.good_time_s", g.good_time_s, 0.0, 60.0)?;
        v.float("gps.default_h_acc_m", g.default_h_acc_m, 0.01, 100.0)?;
        v.float("gps.default_v_acc_m", g.default_v_acc_m, 0.01, 100.0)?;
        v.float("gps.default_vel_acc_mps", g.default_vel_acc_mps, 0.01, 10.0)?;
        v.float(
            "gps.correlated_error_std_m",
            g.correlated_error_std_m,
            0.001,
            100.0,
        )?;
        v.float(
            "gps.correlated_error_std_v_m",
            g.correlated_error_std_v_m,
            0.001,
            100.0,
        )?;
        v.float(
            "gps.correlated_error_time_s",
            g.correlated_error_time_s,
            0.1,
            10_000.0,
        )?;
        v.float(
            "gps.white_noise_fraction",
            g.white_noise_fraction,
            0.01,
            1.0,
        )?;
        v.float("gps.min_pos_std_m", g.min_pos_std_m, 0.001, 100.0)?;
        v.float("gps.min_vel_std_mps", g.min_vel_std_mps, 0.001, 10.0)?;
        v.float("gps.gate_sigma", g.gate_sigma, 1.0, 100.0)?;
        v.float("gps.reset_after_s", g.reset_after_s, 0.1, 600.0)?;
        v.float("gps.timeout_s", g.timeout_s, 0.1, 60.0)?;
        v.one_of("gps.speed", &g.speed, &["auto", "horizontal", "3d"])?;

        let b = &self.baro;
        v.float("baro.noise_m", b.noise_m, 0.001, 100.0)?;
        v.float("baro.ground_effect_std_m", b.ground_effect_std_m, 0.0, 50.0)?;
        v.float(
            "baro.ground_effect_height_m",
            b.ground_effect_height_m,
            0.0,
            50.0,
        )?;
        v.float("baro.fuse_rate_hz", b.fuse_rate_hz, 1.0, 1000.0)?;
        v.float("baro.reset_after_s", b.reset_after_s, 0.1, 600.0)?;
        v.float("baro.bias_random_walk", b.bias_random_walk, 0.0, 10.0)?;
        v.float(
            "baro.initial_bias_std_m",
            b.initial_bias_std_m,
            0.01,
            1000.0,
        )?;
        v.float("baro.gate_sigma", b.gate_sigma, 1.0, 100.0)?;

        let m = &self.mag;
        v.one_of("mag.fusion", &m.fusion, &["auto", "3d", "heading"])?;
        v.float("mag.noise_gauss", m.noise_gauss, 1e-5, 1.0)?;
        v.float("mag.heading_noise_deg", m.heading_noise_deg, 0.01, 90.0)?;
        v.one_of(
            "mag.declination_source",
            &m.declination_source,
            &["wmm", "config"],
        )?;
        v.float("mag.declination_deg", m.declination_deg, -180.0, 180.0)?;
        if crate::estimator::magfield::parse_date(&m.model_date).is_none() {
            return Err(v.range(
                "mag.model_date",
                format!("\"{}\"", m.model_date),
                "a date YYYY-MM-DD".into(),
            ));
        }
        v.float("mag.norm_tolerance", m.norm_tolerance, 0.0, 10.0)?;
        v.float(
            "mag.inclination_tolerance_deg",
            m.inclination_tolerance_deg,
            0.0,
            90.0,
        )?;
        v.float("mag.fuse_rate_hz", m.fuse_rate_hz, 1.0, 1000.0)?;
        v.float("mag.delay_ms", m.delay_ms, 0.0, 500.0)?;
        v.float(
            "mag.earth_field_random_walk",
            m.earth_field_random_walk,
            0.0,
            1.0,
        )?;
        v.float("mag.bias_random_walk", m.bias_random_walk, 0.0, 1.0)?;
        v.float(
            "mag.initial_bias_std_gauss",
            m.initial_bias_std_gauss,
            1e-5,
            10.0,
        )?;
        v.float(
            "mag.initial_earth_field_std_gauss",
            m.initial_earth_field_std_gauss,
            1e-5,
            10.0,
        )?;
        v.float("mag.gate_sigma", m.gate_sigma, 1.0, 100.0)?;

        let z = &self.zupt;
        v.float("zupt.velocity_noise_mps", z.velocity_noise_mps, 1e-4, 10.0)?;
        v.float(
            "zupt.angular_rate_noise_radps",
            z.angular_rate_noise_radps,
            1e-6,
            1.0,
        )?;
        v.float("zupt.rate_hz", z.rate_hz, 0.1, 1000.0)?;
        v.float("zupt.window_s", z.window_s, 0.05, 2.0)?;
        v.float("zupt.gyro_max_radps", z.gyro_max_radps, 1e-4, 10.0)?;
        v.float("zupt.gyro_std_max_radps", z.gyro_std_max_radps, 1e-5, 10.0)?;
        v.float("zupt.accel_std_max_mps2", z.accel_std_max_mps2, 1e-4, 10.0)?;
        v.float(
            "zupt.accel_norm_tolerance_mps2",
            z.accel_norm_tolerance_mps2,
            1e-3,
            10.0,
        )?;
        v.float("imu.lag_ms", self.imu.lag_ms, 0.0, 200.0)?;
        v.float(
            "imu.vibration_time_constant_s",
            self.imu.vibration_time_constant_s,
            0.1,
            600.0,
        )?;
        v.float(
            "filter.reanchor_distance_m",
            self.filter.reanchor_distance_m,
            0.0,
            1.0e7,
        )?;
        v.float("zupt.gps_speed_max_mps", z.gps_speed_max_mps, 0.05, 100.0)?;
        v.float(
            "zupt.rate_max_aligned_radps",
            z.rate_max_aligned_radps,
            1e-4,
            10.0,
        )?;
        v.float(
            "zupt.horizontal_accel_max_mps2",
            z.horizontal_accel_max_mps2,
            1e-3,
            10.0,
        )?;
        v.float("zupt.takeoff_height_m", z.takeoff_height_m, 0.1, 100.0)?;
        v.float(
            "zupt.landed_height_m",
            z.landed_height_m,
            0.01,
            z.takeoff_height_m,
        )?;

        let t = &self.tilt;
        v.float("tilt.noise_mps2", t.noise_mps2, 1e-4, 10.0)?;
        v.float("tilt.rate_hz", t.rate_hz, 0.1, 1000.0)?;

        let a = &self.align;
        v.float("align.min_rest_s", a.min_rest_s, 0.1, 600.0)?;
        v.float("align.min_fine_s", a.min_fine_s, 0.0, 600.0)?;
        v.float("align.tilt_std_deg", a.tilt_std_deg, 0.01, 45.0)?;
        v.float("align.yaw_std_deg", a.yaw_std_deg, 0.01, 180.0)?;
        v.float("align.air_start_after_s", a.air_start_after_s, 0.1, 600.0)?;
        v.float(
            "align.air_start_tilt_std_deg",
            a.air_start_tilt_std_deg,
            0.1,
            90.0,
        )?;

        let f = &self.filter;
        v.one_of(
            "filter.discretization",
            &f.discretization,
            &["first_order", "exact"],
        )?;
        v.float(
            "filter.covariance_period_ms",
            f.covariance_period_ms,
            0.0,
            100.0,
        )?;
        v.float("filter.default_lat_deg", f.default_lat_deg, -90.0, 90.0)?;
        v.float("filter.default_lon_deg", f.default_lon_deg, -180.0, 180.0)?;
        v.float("filter.default_alt_m", f.default_alt_m, -500.0, 20_000.0)?;
        v.float("filter.min_att_std_deg", f.min_att_std_deg, 0.0, 10.0)?;
        v.float("filter.min_vel_std_mps", f.min_vel_std_mps, 0.0, 10.0)?;
        v.float("filter.min_pos_std_m", f.min_pos_std_m, 0.0, 100.0)?;
        let o = &self.output;
        v.one_of("output.message", &o.message, &["odometry", "vision"])?;
        v.one_of(
            "output.autopilot",
            &o.autopilot,
            &["auto", "px4", "ardupilot"],
        )?;
        v.one_of(
            "output.mode",
            &o.mode,
            &["full", "velocity_attitude", "attitude"],
        )?;
        v.one_of(
            "output.estimator_type",
            &o.estimator_type,
            &["vio", "vision", "mocap", "lidar", "naive", "gps", "gps_ins"],
        )?;
        v.float("output.rate_hz", o.rate_hz, 5.0, 500.0)?;
        v.int("output.sysid", o.sysid as i64, 1, 255)?;
        v.int("output.compid", o.compid as i64, 1, 255)?;
        v.float("output.imu_rate_hz", o.imu_rate_hz, 1.0, 2000.0)?;
        v.float("output.baro_rate_hz", o.baro_rate_hz, 1.0, 500.0)?;
        v.float("output.gps_rate_hz", o.gps_rate_hz, 1.0, 100.0)?;
        v.float("output.timesync_rate_hz", o.timesync_rate_hz, 0.0, 100.0)?;
        Ok(())
    }
}

fn merge_tables(base: &mut toml::Table, over: toml::Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Range checks that produce errors naming the key and the allowed range.
pub(crate) struct Validator<'a> {
    pub origin: &'a str,
}

impl Validator<'_> {
    pub fn int(&mut self, key: &str, value: i64, lo: i64, hi: i64) -> Result<(), ConfigError> {
        if value < lo || value > hi {
            return Err(self.range(key, value.to_string(), format!("{lo} ..= {hi}")));
        }
        Ok(())
    }

    #[allow(dead_code)] // for float keys (estimator config)
    /// `lo < value <= hi` style checks for physical quantities; bounds inclusive.
    pub fn float(&mut self, key: &str, value: f64, lo: f64, hi: f64) -> Result<(), ConfigError> {
        if !value.is_finite() || value < lo || value > hi {
            return Err(self.range(key, value.to_string(), format!("{lo} ..= {hi}")));
        }
        Ok(())
    }

    pub fn one_of(&mut self, key: &str, value: &str, allowed: &[&str]) -> Result<(), ConfigError> {
        if !allowed.contains(&value) {
            return Err(self.range(key, format!("\"{value}\""), allowed.join(" | ")));
        }
        Ok(())
    }

    pub fn range(&self, key: &str, value: String, allowed: String) -> ConfigError {
        ConfigError::Range {
            origin: self.origin.to_string(),
            key: key.to_string(),
            value,
            allowed,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_default_and_presets_are_valid() {
        Config::embedded_default();
        Config::from_overrides(PX4_TOML, "px4").unwrap();
        Config::from_overrides(ARDUPILOT_TOML, "ardupilot").unwrap();
    }

    #[test]
    fn unknown_key_is_an_error_naming_it() {
        let e = Config::from_overrides("[decode]\nimu_instanse = 1\n", "user.toml").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("imu_instanse"), "{msg}");
        assert!(msg.contains("user.toml"), "{msg}");
    }

    #[test]
    fn out_of_range_names_key_and_range() {
        let e = Config::from_overrides("[decode]\nimu_instance = 7\n", "user.toml").unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains("decode.imu_instance"), "{msg}");
        assert!(msg.contains("0 ..= 2"), "{msg}");
    }

    #[test]
    fn source_keys_are_checked() {
        let e = Config::from_overrides("[decode]\nbaro_source = \"gps\"\n", "u.toml")
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("decode.baro_source") && e.contains("scaled_pressure"),
            "{e}"
        );
        let e = Config::from_overrides("[decode]\nimu_source = \"raw_imu\"\n", "u.toml")
            .unwrap_err()
            .to_string();
        assert!(e.contains("raw_imu_is_scaled"), "{e}");
        Config::from_overrides(
            "[decode]\nimu_source = \"raw_imu\"\nraw_imu_is_scaled = true\n",
            "u.toml",
        )
        .unwrap();
    }

    #[test]
    fn override_changes_only_given_keys() {
        let c = Config::from_overrides("[decode]\nimu_instance = 1\n", "t").unwrap();
        let d = Config::embedded_default();
        assert_eq!(c.decode.imu_instance, 1);
        assert_eq!(c.decode.reorder_window_ms, d.decode.reorder_window_ms);
    }
}
