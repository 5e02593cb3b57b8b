//! Which system is the autopilot. `decode.sysid`, or auto-detected from the
//! first autopilot HEARTBEAT (`crate::wire::heartbeat`). A sensor message
//! that arrives before any heartbeat locks its sender provisionally (no data
//! is lost waiting for the 1 Hz heartbeat); a later autopilot heartbeat from
//! another system takes over (logged). Frames of other systems are counted and ignored.

use mavlink::MessageData;
use mavlink::dialects::common::{HEARTBEAT_DATA, SYSTEM_TIME_DATA};

use super::messages::is_decoded;
use super::stats::{DecodeStats, FrameOrigin};
use crate::wire::frame::Frame;
use crate::wire::heartbeat::{autopilot_family, is_autopilot_heartbeat};

#[derive(Debug, Clone)]
pub(super) struct SystemFilter {
    sysid: Option<u8>,
    provisional: bool,
}

impl SystemFilter {
    /// `configured` = 0: auto-detect.
    pub(super) fn new(configured: u8) -> SystemFilter {
        SystemFilter {
            sysid: (configured != 0).then_some(configured),
            provisional: false,
        }
    }

    /// Whether `frame` comes from the autopilot (counting the others).
    pub(super) fn accept(
        &mut self,
        frame: &Frame,
        name: &'static str,
        origin: FrameOrigin,
        stats: &mut DecodeStats,
    ) -> bool {
        let autopilot_hb = is_autopilot_heartbeat(frame);
        let accepted = self.pick(frame, autopilot_hb, name, origin, stats);
        if accepted && autopilot_hb && stats.autopilot_family.is_none() {
            stats.autopilot_family = autopilot_family(frame);
        }
        accepted
    }

    fn pick(
        &mut self,
        frame: &Frame,
        autopilot_hb: bool,
        name: &'static str,
        origin: FrameOrigin,
        stats: &mut DecodeStats,
    ) -> bool {
        match self.sysid {
            Some(id) if id == frame.sysid => {
                if autopilot_hb && self.provisional {
                    self.provisional = false;
                    tracing::info!("autopilot system id {id} confirmed by its HEARTBEAT {origin}");
                }
                true
            }
            Some(id) if autopilot_hb && self.provisional => {
                tracing::warn!(
                    "autopilot HEARTBEAT from system {} {origin}: switching from system {id}, which sent sensor data before any heartbeat",
                    frame.sysid
                );
                self.lock(frame.sysid, false, stats);
                true
            }
            Some(_) => {
                *stats.other_systems.entry(frame.sysid).or_insert(0) += 1;
                false
            }
            None if autopilot_hb => {
                tracing::info!(
                    "autopilot is system {} (first autopilot HEARTBEAT {origin})",
                    frame.sysid
                );
                self.lock(frame.sysid, false, stats);
                true
            }
            None if is_decoded(frame.msgid)
                && frame.msgid != HEARTBEAT_DATA::ID
                && frame.msgid != SYSTEM_TIME_DATA::ID =>
            {
                tracing::info!(
                    "system {} sent {name} before any autopilot HEARTBEAT {origin}: using it provisionally",
                    frame.sysid
                );
                self.lock(frame.sysid, true, stats);
                true
            }
            None => {
                if is_decoded(frame.msgid) {
                    stats.before_autopilot += 1;
                }
                false
            }
        }
    }

    fn lock(&mut self, id: u8, provisional: bool, stats: &mut DecodeStats) {
        self.sysid = Some(id);
        self.provisional = provisional;
        stats.autopilot_sysid = Some(id);
    }
}
