//! The `[output]` config section: what `run` sends to the autopilot, and how
//! it sets up the streams.

use mavlink::dialects::common::MavEstimatorType;
use serde::{Deserialize, Serialize};

use super::odometry::FramePreset;
pub use super::odometry::OutputMode;
use crate::validate::{RangeError, Validator};

/// Which messages carry the estimate (`output.message`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum OutputMessage {
    /// ODOMETRY (#331).
    Odometry,
    /// VISION_POSITION_ESTIMATE + VISION_SPEED_ESTIMATE.
    Vision,
}

/// Whose frame conventions to follow (`output.autopilot`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Autopilot {
    /// From the autopilot's HEARTBEAT.
    Auto,
    Px4,
    Ardupilot,
}

impl Autopilot {
    /// The preset fixed by the config (`None`: from the HEARTBEAT).
    pub fn preset(self) -> Option<FramePreset> {
        match self {
            Autopilot::Auto => None,
            Autopilot::Px4 => Some(FramePreset::Px4),
            Autopilot::Ardupilot => Some(FramePreset::ArduPilot),
        }
    }
}

/// `MAV_ESTIMATOR_TYPE` sent with the estimate (`output.estimator_type`;
/// PX4 rejects `gps` and `gps_ins`, `naive` makes it drop the covariance).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum EstimatorType {
    Vio,
    Vision,
    Mocap,
    Lidar,
    Naive,
    Gps,
    GpsIns,
}

impl EstimatorType {
    pub fn mav(self) -> MavEstimatorType {
        match self {
            EstimatorType::Vio => MavEstimatorType::MAV_ESTIMATOR_TYPE_VIO,
            EstimatorType::Vision => MavEstimatorType::MAV_ESTIMATOR_TYPE_VISION,
            EstimatorType::Mocap => MavEstimatorType::MAV_ESTIMATOR_TYPE_MOCAP,
            EstimatorType::Lidar => MavEstimatorType::MAV_ESTIMATOR_TYPE_LIDAR,
            EstimatorType::Naive => MavEstimatorType::MAV_ESTIMATOR_TYPE_NAIVE,
            EstimatorType::Gps => MavEstimatorType::MAV_ESTIMATOR_TYPE_GPS,
            EstimatorType::GpsIns => MavEstimatorType::MAV_ESTIMATOR_TYPE_GPS_INS,
        }
    }
}

/// What `run` sends to the autopilot, and how it sets up the streams.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct OutputOptions {
    pub message: OutputMessage,
    pub autopilot: Autopilot,
    pub mode: OutputMode,
    pub estimator_type: EstimatorType,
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

impl OutputOptions {
    /// The ranges of the `[output]` keys.
    pub fn validate(&self) -> Result<(), RangeError> {
        let v = Validator::new("output");
        v.float("rate_hz", self.rate_hz, 5.0, 500.0)?;
        v.int("sysid", self.sysid as i64, 1, 255)?;
        v.int("compid", self.compid as i64, 1, 255)?;
        v.float("imu_rate_hz", self.imu_rate_hz, 1.0, 2000.0)?;
        v.float("baro_rate_hz", self.baro_rate_hz, 1.0, 500.0)?;
        v.float("gps_rate_hz", self.gps_rate_hz, 1.0, 100.0)?;
        v.float("timesync_rate_hz", self.timesync_rate_hz, 0.0, 100.0)?;
        Ok(())
    }
}
