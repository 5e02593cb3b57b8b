//! What the autopilot reports besides its frames: each step's truth for the
//! truth log, and the counters of its side of the conversation.

use std::collections::BTreeMap;

use nalgebra::Vector3;

use crate::live_score::Rms;
use crate::truth::TruthState;
use crate::wire::RxStats;

/// What one simulation step was, for the truth log.
#[derive(Debug, Clone, Copy)]
pub struct TickInfo {
    /// Scenario time, s.
    pub t_s: f64,
    /// Autopilot boot clock, µs (restarts from 0 at a reboot).
    pub boot_us: u64,
    /// The truth.
    pub truth: TruthState,
    /// True gyro bias of IMU 1, body rad/s.
    pub gyro_bias_radps: Vector3<f64>,
    /// True accelerometer bias of IMU 1, body m/s².
    pub accel_bias_mps2: Vector3<f64>,
    /// Whether the autopilot is up (not rebooting).
    pub up: bool,
}

/// Counters of the autopilot's side of the conversation.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct AutopilotStats {
    /// Frames sent by message name.
    pub sent_by_name: BTreeMap<&'static str, u64>,
    /// Frames sent.
    pub frames_sent: u64,
    /// Bytes sent.
    pub bytes_sent: u64,
    /// What arrived.
    pub rx: RxStats,
    /// SET_MESSAGE_INTERVAL accepted.
    pub intervals_accepted: u64,
    /// SET_MESSAGE_INTERVAL denied (unknown message, bad parameters).
    pub intervals_denied: u64,
    /// Other commands answered UNSUPPORTED.
    pub commands_unsupported: u64,
    /// TIMESYNC requests answered.
    pub timesync_answered: u64,
    /// PARAM_REQUEST_READs answered with a PARAM_VALUE.
    pub params_answered: u64,
    /// Companion HEARTBEATs.
    pub companion_heartbeats: u64,
    /// Messages ignored because the autopilot was rebooting.
    pub ignored_while_rebooting: u64,
    /// Reboots so far.
    pub reboots: u64,
    /// IMU samples with a clipped accelerometer.
    pub imu_clipped: u64,
    /// IMU samples not sent (dropout).
    pub imu_dropped: u64,
    /// |PX4 vision timestamp − estimate time_usec|: what PX4's TIMESYNC mapping
    /// (or arrival stamping before convergence) makes of our stamps, ms.
    pub px4_stamp_error_ms: Rms,
}
