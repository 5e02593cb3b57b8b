//! What we ask the autopilot to stream (MAV_CMD_SET_MESSAGE_INTERVAL, on
//! connect and after a reboot; the COMMAND_ACKs are counted by the loop).

use mavlink::dialects::common::{COMMAND_LONG_DATA, MavCmd, MavMessage};

use crate::config::Config;
use crate::decode::options::ImuSource;
use crate::output::odometry::FramePreset;

/// HIGHRES_IMU's message id.
pub(super) const HIGHRES_IMU_ID: u32 = 105;
/// SCALED_IMU's message id.
pub(super) const SCALED_IMU_ID: u32 = 26;
/// SCALED_IMU's rate on a PX4, for EKF2's bias (slow: a 2 s low pass).
pub(super) const PX4_SCALED_IMU_HZ: f64 = 50.0;
/// Asked for HIGHRES_IMU and none came this long after: ask for SCALED_IMU.
pub(super) const HIGHRES_FALLBACK_AFTER: std::time::Duration = std::time::Duration::from_secs(3);

/// The IMU message to ask for. With `imu_source = "auto"` that is
/// HIGHRES_IMU from either autopilot: floats with a µs stamp. ArduPilot's
/// SCALED_IMU carries integer mrad/s and mg converted by truncation toward
/// zero (`GCS_MAVLINK::send_scaled_imu`), so on a quiet IMU a rotation
/// slower than 1 mrad/s (0.06 °/s) never shows and an acceleration under
/// 1 mg is lost: on ArduCopter SITL's noiseless sensors mavnav's tilt drifted
/// 0.2° in a hover and its velocity lagged by 0.1 m/s. ArduPilot builds
/// for small boards leave HIGHRES_IMU out: then SCALED_IMU, asked for
/// [`HIGHRES_FALLBACK_AFTER`] without a HIGHRES_IMU (the session does it).
pub(super) fn imu_request(cfg: &Config) -> u32 {
    match cfg.decode.imu_source {
        ImuSource::HighresImu | ImuSource::Auto => HIGHRES_IMU_ID,
        ImuSource::RawImu => 27,
        ImuSource::ScaledImu => SCALED_IMU_ID,
    }
}

/// `(message id, rate Hz)` to request from an autopilot of kind `preset`.
pub(super) fn stream_requests(cfg: &Config, preset: FramePreset) -> Vec<(u32, f64)> {
    let o = &cfg.output;
    let mut v = vec![
        (imu_request(cfg), o.imu_rate_hz),
        (29, o.baro_rate_hz), // SCALED_PRESSURE
        (24, o.gps_rate_hz),  // GPS_RAW_INT
        (2, 1.0),             // SYSTEM_TIME
        // The land detector: no rest while it says the vehicle flies
        // (`estimator::airborne`); ArduCopter streams it only when asked.
        (245, 1.0), // EXTENDED_SYS_STATE
        // What tells whether our estimate is fused (`super::autopilot_fusion`); ArduPilot
        // streams EKF_STATUS_REPORT in SRn_EXTRA3, off by default on many ports.
        match preset {
            FramePreset::Px4 => (230, 1.0),       // ESTIMATOR_STATUS
            FramePreset::ArduPilot => (193, 1.0), // EKF_STATUS_REPORT
        },
    ];
    // PX4's HIGHRES_IMU lacks EKF2's bias estimates; SCALED_IMU has the IMU
    // without them, and their difference restores it (`decode::px4_bias`).
    if preset == FramePreset::Px4
        && cfg.decode.restore_px4_bias
        && imu_request(cfg) == HIGHRES_IMU_ID
    {
        v.push((SCALED_IMU_ID, PX4_SCALED_IMU_HZ));
    }
    if o.timesync_rate_hz > 0.0 {
        v.push((111, o.timesync_rate_hz)); // TIMESYNC (faster convergence where supported)
    }
    v
}

/// The request for `msg_id` at `rate_hz` to system `target`'s autopilot component.
pub(super) fn set_interval(target: u8, msg_id: u32, rate_hz: f64) -> MavMessage {
    command(
        target,
        MavCmd::MAV_CMD_SET_MESSAGE_INTERVAL,
        msg_id,
        (1e6 / rate_hz) as f32,
    )
}

/// MAV_CMD_REQUEST_MESSAGE for `msg_id`, once, to system `target`'s autopilot.
pub(super) fn request_message(target: u8, msg_id: u32) -> MavMessage {
    command(target, MavCmd::MAV_CMD_REQUEST_MESSAGE, msg_id, 0.0)
}

/// A COMMAND_LONG about one message id (param1) to the autopilot component.
fn command(target: u8, command: MavCmd, msg_id: u32, param2: f32) -> MavMessage {
    MavMessage::COMMAND_LONG(COMMAND_LONG_DATA {
        param1: msg_id as f32,
        param2,
        param3: 0.0,
        param4: 0.0,
        param5: 0.0,
        param6: 0.0,
        param7: 0.0,
        command,
        target_system: target,
        target_component: 1,
        confirmation: 0,
    })
}
