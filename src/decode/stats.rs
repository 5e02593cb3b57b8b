//! What the decoder counts (messages, other systems, rejections, sources),
//! and where a frame came from (for its log lines).

use std::collections::BTreeMap;
use std::fmt;

use crate::decode::check::Rejected;
use crate::decode::clock::GpsTimeSource;

/// Counters, all in deterministic (sorted) order.
#[derive(Debug, Clone, Default)]
pub struct DecodeStats {
    /// Valid frames per message id (all systems), with the message name.
    pub messages: BTreeMap<u32, (&'static str, u64)>,
    /// Frames from systems other than the autopilot, per sysid.
    pub other_systems: BTreeMap<u8, u64>,
    /// Frames of messages we decode, dropped before any autopilot was seen.
    pub before_autopilot: u64,
    /// Frames whose payload did not parse (e.g. an enum value out of range).
    pub parse_errors: BTreeMap<&'static str, u64>,
    /// Samples rejected for a bad field: (message, reason) → count.
    pub rejected: BTreeMap<(&'static str, Rejected), u64>,
    /// Messages deliberately not used: (message, why) → count.
    pub ignored: BTreeMap<(&'static str, &'static str), u64>,
    /// How GPS times were put on the boot clock.
    pub gps_time: BTreeMap<GpsTimeSource, u64>,
    pub autopilot_sysid: Option<u8>,
    /// The autopilot family its HEARTBEAT names ("ArduPilot", "PX4", …).
    pub autopilot_family: Option<String>,
    /// The IMU message family in use at the end.
    pub imu_source: Option<&'static str>,
    pub unix_resyncs: u64,
    /// PX4 HIGHRES_IMU samples with EKF2's bias added back, and those left
    /// as they came because SCALED_IMU is another IMU (`decode::px4_bias`).
    pub px4_bias_restored: u64,
    pub px4_bias_not_one_imu: u64,
}

/// Where a frame came from, for log lines.
#[derive(Debug, Clone, Copy, Default)]
pub struct FrameOrigin {
    /// Arrival time (tlog record time or wall clock), UNIX µs.
    pub arrival_unix_us: Option<u64>,
    /// Byte offset in the file, when reading one.
    pub offset: Option<u64>,
}

impl fmt::Display for FrameOrigin {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.offset {
            Some(o) => write!(f, "at byte offset {o}"),
            None => write!(f, "on the link"),
        }
    }
}
