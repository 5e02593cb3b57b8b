//! The `[decode]` config section: how MAVLink messages become samples.

use serde::{Deserialize, Serialize};

use crate::validate::{RangeError, Validator};

/// Where accel+gyro come from (`decode.imu_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum ImuSource {
    /// HIGHRES_IMU if present, else SCALED_IMU*.
    Auto,
    HighresImu,
    ScaledImu,
    /// Only with `raw_imu_is_scaled` (RAW_IMU units depend on the sensor).
    RawImu,
}

/// Where the static pressure comes from (`decode.baro_source`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum BaroSource {
    /// SCALED_PRESSURE* if present, else HIGHRES_IMU abs_pressure.
    Auto,
    ScaledPressure,
    HighresImu,
}

/// How MAVLink messages become samples.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct DecodeOptions {
    /// Autopilot system id to listen to; 0 = auto-detect from the first
    /// autopilot HEARTBEAT.
    pub sysid: u8,
    /// Which IMU instance to use: 0 = HIGHRES_IMU id 0 / SCALED_IMU,
    /// 1 = HIGHRES_IMU id 1 / SCALED_IMU2, 2 = id 2 / SCALED_IMU3.
    pub imu_instance: u8,
    /// Where accel+gyro come from.
    pub imu_source: ImuSource,
    /// ArduPilot fills RAW_IMU with the same units as SCALED_IMU (mg, mrad/s,
    /// mgauss); accept it as such only when this is true.
    pub raw_imu_is_scaled: bool,
    /// Where the static pressure comes from.
    pub baro_source: BaroSource,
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
    /// Baro samples up to this far behind, ms, likewise (fused against the
    /// state history at their time; PX4's SIH sends them 150 ms late).
    pub baro_late_ms: u32,
    /// On a PX4, add EKF2's bias estimates back to HIGHRES_IMU's accel and
    /// gyro (they are subtracted there; SCALED_IMU has the IMU without
    /// them): `decode::px4_bias`.
    pub restore_px4_bias: bool,
    /// Likewise the magnetometer: only the bias's movement since it was
    /// first known (SCALED_IMU's field is uncalibrated).
    pub restore_px4_mag_bias: bool,
}

impl DecodeOptions {
    /// The ranges of the `[decode]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("decode");
        v.int("imu_instance", self.imu_instance as i64, 0, 2)?;
        if self.imu_source == ImuSource::RawImu && !self.raw_imu_is_scaled {
            return Err(v.error(
                "imu_source",
                "\"raw_imu\"".to_string(),
                "\"raw_imu\" only with decode.raw_imu_is_scaled = true (RAW_IMU units depend on the sensor)".to_string(),
            ));
        }
        v.int("baro_instance", self.baro_instance as i64, 0, 2)?;
        v.int("gps_instance", self.gps_instance as i64, 0, 1)?;
        v.int("reorder_window_ms", self.reorder_window_ms as i64, 0, 2000)?;
        v.int("gps_late_ms", self.gps_late_ms as i64, 0, 2000)?;
        v.int("baro_late_ms", self.baro_late_ms as i64, 0, 2000)?;
        v.int("reboot_jump_ms", self.reboot_jump_ms as i64, 100, 60_000)?;
        Ok(())
    }
}
