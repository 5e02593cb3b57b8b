//! Configuration: TOML parsed into raw serde structs (unknown keys rejected),
//! then validated into the typed config the rest of the program uses. The
//! default config lives in `config/default.toml` and is embedded in the binary,
//! so every command works with no file. A user file is merged over the default
//! (only the keys it sets change).

use std::path::Path;

use serde::{Deserialize, Serialize};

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
        v.int(
            "decode.reboot_jump_ms",
            d.reboot_jump_ms as i64,
            100,
            60_000,
        )?;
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

    fn range(&self, key: &str, value: String, allowed: String) -> ConfigError {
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
