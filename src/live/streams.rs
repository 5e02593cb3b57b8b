//! What we ask the autopilot to stream (MAV_CMD_SET_MESSAGE_INTERVAL, on
//! connect and after a reboot; the COMMAND_ACKs are counted by the loop).

use mavlink::dialects::common::{COMMAND_LONG_DATA, MavCmd, MavMessage};

use crate::config::Config;
use crate::decode::options::ImuSource;
use crate::output::odometry::FramePreset;

/// `(message id, rate Hz)` to request from an autopilot of kind `preset`.
pub(super) fn stream_requests(cfg: &Config, preset: FramePreset) -> Vec<(u32, f64)> {
    let o = &cfg.output;
    let mut v = Vec::new();
    let imu_id = match (cfg.decode.imu_source, preset) {
        (ImuSource::HighresImu, _) | (ImuSource::Auto, FramePreset::Px4) => 105,
        (ImuSource::RawImu, _) => 27,
        _ => 26,
    };
    v.push((imu_id, o.imu_rate_hz));
    v.push((29, o.baro_rate_hz)); // SCALED_PRESSURE
    v.push((24, o.gps_rate_hz)); // GPS_RAW_INT
    v.push((2, 1.0)); // SYSTEM_TIME
    // The land detector: no rest while it says the vehicle flies
    // (`estimator::airborne`); ArduCopter streams it only when asked.
    v.push((245, 1.0)); // EXTENDED_SYS_STATE
    // What tells whether our estimate is fused (`super::autopilot_fusion`); ArduPilot
    // streams EKF_STATUS_REPORT in SRn_EXTRA3, off by default on many ports.
    v.push(match preset {
        FramePreset::Px4 => (230, 1.0),       // ESTIMATOR_STATUS
        FramePreset::ArduPilot => (193, 1.0), // EKF_STATUS_REPORT
    });
    if o.timesync_rate_hz > 0.0 {
        v.push((111, o.timesync_rate_hz)); // TIMESYNC (faster convergence where supported)
    }
    v
}

/// The request for `msg_id` at `rate_hz` to system `target`'s autopilot component.
pub(super) fn set_interval(target: u8, msg_id: u32, rate_hz: f64) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: msg_id as f32,
        param2: (1e6 / rate_hz) as f32,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command: MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        target_system: target,
        target_component: 1,
        confirmation: 0,
    })
}
