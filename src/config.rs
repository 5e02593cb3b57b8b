//! Configuration: the composition of the sections' option structs
//! (`decode::options`, `estimator::options`, `output::options`, each with
//! its `validate()`). The default config lives in `config/default.toml` and
//! is embedded in the binary, so every command works with no file. A user
//! file is merged over the default (only the keys it sets change); a key the
//! default does not have is an error naming it.

use std::path::Path;

use serde::Serialize;
use serde::de::DeserializeOwned;

pub use crate::decode::options::DecodeOptions;
use crate::estimator::options::EstimatorOptions;
pub use crate::output::options::OutputOptions;
use crate::validate::RangeError;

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
    #[error("config {origin}: {error}")]
    Range { origin: String, error: RangeError },
}

/// The whole configuration: `[decode]`, the estimator's sections (`[imu]`
/// … `[filter]`, at the top level) and `[output]`.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Config {
    pub decode: DecodeOptions,
    #[serde(flatten)]
    pub estimator: EstimatorOptions,
    pub output: OutputOptions,
}

impl Config {
    /// The embedded default.
    pub fn embedded_default() -> Config {
        Config::from_toml_str(DEFAULT_TOML, "config/default.toml (embedded)")
            .expect("the embedded default config is valid (tested)")
    }

    /// Parse a complete config from TOML text and validate it.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Config, ConfigError> {
        Config::from_table(parse_table(text, origin)?, origin)
    }

    /// Merge a user TOML (any subset of keys) over the embedded default.
    pub fn from_overrides(text: &str, origin: &str) -> Result<Config, ConfigError> {
        let over = parse_table(text, origin)?;
        let mut base = default_table();
        unknown_keys(&base, &over, "").map_err(|message| parse_error(origin, message))?;
        merge_tables(&mut base, over);
        Config::from_table(base, origin)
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

    /// Whether the config `path` names (a file; the presets and the
    /// embedded default are not the user's choice) sets `section.key` —
    /// what the autopilot's own parameters must not override. A file that
    /// cannot be read or parsed sets nothing ([`Config::load`] says why).
    pub fn file_sets(path: Option<&Path>, section: &str, key: &str) -> bool {
        let Some(p) = path.filter(|p| !matches!(p.to_str(), Some("px4" | "ardupilot"))) else {
            return false;
        };
        std::fs::read_to_string(p)
            .ok()
            .and_then(|t| parse_table(&t, "").ok())
            .and_then(|t| t.get(section)?.as_table()?.get(key).cloned())
            .is_some()
    }

    /// The estimator's part of the config.
    pub fn estimator_options(&self) -> EstimatorOptions {
        self.estimator.clone()
    }

    /// The effective config as TOML (what `mavnav config` prints).
    pub fn to_toml(&self) -> String {
        toml::to_string(self).expect("config serializes")
    }

    /// A complete table (every key known, checked against the default's)
    /// into the typed sections, each validated.
    fn from_table(mut table: toml::Table, origin: &str) -> Result<Config, ConfigError> {
        unknown_keys(&default_table(), &table, "")
            .map_err(|message| parse_error(origin, message))?;
        let mut section = |name: &str| match table.remove(name) {
            Some(v) => Ok((v, Some(name.to_string()))),
            None => Err(parse_error(origin, format!("missing section `[{name}]`"))),
        };
        let decode = section("decode")?;
        let output = section("output")?;
        let cfg = Config {
            decode: typed(decode, origin)?,
            output: typed(output, origin)?,
            estimator: typed((toml::Value::Table(table), None), origin)?,
        };
        cfg.validate().map_err(|error| ConfigError::Range {
            origin: origin.to_string(),
            error,
        })?;
        Ok(cfg)
    }

    fn validate(&self) -> Result<(), RangeError> {
        self.decode.validate()?;
        self.estimator.validate()?;
        self.output.validate()
    }
}

fn parse_error(origin: &str, message: String) -> ConfigError {
    ConfigError::Parse {
        origin: origin.to_string(),
        message,
    }
}

fn parse_table(text: &str, origin: &str) -> Result<toml::Table, ConfigError> {
    toml::from_str(text).map_err(|e| parse_error(origin, e.to_string().trim().to_string()))
}

fn default_table() -> toml::Table {
    toml::from_str(DEFAULT_TOML).expect("the embedded default config is valid TOML")
}

/// A value (at `prefix`, `None` for the top level) as `T`; a bad type or
/// choice names its key: "`gps.speed`: unknown variant `x`, expected one of …".
fn typed<T: DeserializeOwned>(
    (value, prefix): (toml::Value, Option<String>),
    origin: &str,
) -> Result<T, ConfigError> {
    T::deserialize(value.clone()).map_err(|e| {
        // Without a source text, toml's message ends with "in `keys`".
        let text = e.to_string();
        let (mut inner, keys) = match text.trim_end().rsplit_once("\nin `") {
            Some((m, k)) => (m.to_string(), Some(k.trim_end_matches('`').to_string())),
            None => (text.trim_end().to_string(), None),
        };
        // A choice (a serde enum) given a number, a bool, ...: toml says
        // "unit variant"; say what was given, as for any other string key.
        let given = keys
            .iter()
            .flat_map(|k| k.split('.'))
            .try_fold(&value, |v, k| v.get(k));
        if let Some(given) = given.filter(|v| !v.is_str() && inner.contains("unit variant")) {
            inner = format!(
                "invalid type: {} `{given}`, expected a string",
                given.type_str()
            );
        }
        let key = match (prefix, keys) {
            (Some(p), Some(k)) => Some(format!("{p}.{k}")),
            (p, k) => p.or(k),
        };
        parse_error(
            origin,
            match key {
                Some(k) => format!("`{k}`: {inner}"),
                None => inner,
            },
        )
    })
}

/// The first key of `table` (at `path`) that `default` does not have.
fn unknown_keys(default: &toml::Table, table: &toml::Table, path: &str) -> Result<(), String> {
    for (k, v) in table {
        let key = if path.is_empty() {
            k.clone()
        } else {
            format!("{path}.{k}")
        };
        match (default.get(k), v) {
            (None, _) => {
                let known: Vec<String> = default.keys().map(|k| format!("`{k}`")).collect();
                return Err(format!(
                    "unknown key `{key}`, expected one of {}",
                    known.join(", ")
                ));
            }
            (Some(toml::Value::Table(d)), toml::Value::Table(t)) => unknown_keys(d, t, &key)?,
            _ => {}
        }
    }
    Ok(())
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

#[cfg(test)]
mod tests {
    use super::*;

    fn error(text: &str) -> String {
        Config::from_overrides(text, "u.toml")
            .unwrap_err()
            .to_string()
    }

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
        let e = error("[decode]\nbaro_source = \"gps\"\n");
        assert!(
            e.contains("decode.baro_source") && e.contains("scaled_pressure"),
            "{e}"
        );
        let e = error("[decode]\nimu_source = \"raw_imu\"\n");
        assert!(e.contains("raw_imu_is_scaled"), "{e}");
        Config::from_overrides(
            "[decode]\nimu_source = \"raw_imu\"\nraw_imu_is_scaled = true\n",
            "u.toml",
        )
        .unwrap();
    }

    #[test]
    fn a_bad_choice_names_the_key_and_the_choices() {
        let e = error("[gps]\nspeed = \"x\"\n");
        assert!(e.contains("u.toml") && e.contains("`gps.speed`"), "{e}");
        assert!(e.contains("`auto`, `horizontal`, `3d`"), "{e}");
        let e = error("[gps]\nspeed = 3\n");
        assert!(e.contains("`gps.speed`: invalid type: integer `3`"), "{e}");
    }

    #[test]
    fn an_unknown_section_is_named() {
        let e = error("[gpss]\nspeed = \"auto\"\n");
        assert!(e.contains("`gpss`") && e.contains("`decode`"), "{e}");
    }

    #[test]
    fn the_printed_config_reads_back_the_same() {
        for c in [
            Config::embedded_default(),
            Config::from_overrides(PX4_TOML, "px4").unwrap(),
            Config::from_overrides(ARDUPILOT_TOML, "ardupilot").unwrap(),
        ] {
            assert_eq!(Config::from_toml_str(&c.to_toml(), "printed").unwrap(), c);
        }
    }

    #[test]
    fn file_sets_tells_a_users_key_from_a_presets() {
        let dir = std::env::temp_dir().join(format!("mavnav-file-sets-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let with = dir.join("with.toml");
        std::fs::write(&with, "[gps]\ndelay_ms = 80.0\n").unwrap();
        let without = dir.join("without.toml");
        std::fs::write(&without, "[gps]\nvel_noise_mps = 0.2\n").unwrap();
        assert!(Config::file_sets(Some(&with), "gps", "delay_ms"));
        assert!(!Config::file_sets(Some(&without), "gps", "delay_ms"));
        // The presets and the embedded default are not the user's choice.
        assert!(!Config::file_sets(
            Some(Path::new("px4")),
            "gps",
            "delay_ms"
        ));
        assert!(!Config::file_sets(None, "gps", "delay_ms"));
        assert!(!Config::file_sets(
            Some(&dir.join("absent.toml")),
            "gps",
            "delay_ms"
        ));
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn override_changes_only_given_keys() {
        let c = Config::from_overrides("[decode]\nimu_instance = 1\n", "t").unwrap();
        let d = Config::embedded_default();
        assert_eq!(c.decode.imu_instance, 1);
        assert_eq!(c.decode.reorder_window_ms, d.decode.reorder_window_ms);
    }
}
