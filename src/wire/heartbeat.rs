//! Which sender is an autopilot, from its HEARTBEAT's bytes: `autopilot !=
//! MAV_AUTOPILOT_INVALID` and `type != MAV_TYPE_GCS`, read from the raw
//! payload so an enum value newer than our dialect still works. The one
//! test the decoder (which system to decode), the UDP link (where to reply)
//! and the live loop (whom to talk to) all use.

use mavlink::MessageData;
use mavlink::dialects::common::HEARTBEAT_DATA;

use crate::wire::frame::Frame;

const MAV_AUTOPILOT_INVALID: u8 = 8;
const MAV_TYPE_GCS: u8 = 6;

/// HEARTBEAT from an autopilot? Payload: custom_mode u32, type u8, autopilot u8, …
pub fn is_autopilot_heartbeat(frame: &Frame) -> bool {
    let p = frame.payload();
    let byte = |i: usize| p.get(i).copied().unwrap_or(0); // MAVLink 2 trims trailing zeros
    frame.msgid == HEARTBEAT_DATA::ID && byte(5) != MAV_AUTOPILOT_INVALID && byte(4) != MAV_TYPE_GCS
}

/// The autopilot family an autopilot HEARTBEAT names (its `autopilot` byte),
/// for summaries: "ArduPilot", "PX4", or the MAV_AUTOPILOT number.
pub fn autopilot_family(frame: &Frame) -> Option<String> {
    if !is_autopilot_heartbeat(frame) {
        return None;
    }
    let ap = frame.payload().get(5).copied().unwrap_or(0);
    Some(match ap {
        3 => "ArduPilot".to_string(),
        12 => "PX4".to_string(),
        n => format!("MAV_AUTOPILOT {n}"),
    })
}
