//! What goes to the autopilot besides the stream requests: the estimate
//! (ODOMETRY, or VISION_POSITION_ESTIMATE + VISION_SPEED_ESTIMATE) at
//! `output.rate_hz` of autopilot time in the autopilot's conventions, our
//! HEARTBEAT and our STATUSTEXT.

use mavlink::dialects::common::{
    HEARTBEAT_DATA, MavAutopilot, MavEstimatorType, MavMessage, MavModeFlag, MavSeverity, MavState,
    MavType, STATUSTEXT_DATA,
};
use tracing::warn;

use crate::config::Config;
use crate::estimator::Estimate;
use crate::live::autopilot_fusion::FusionMonitor;
use crate::output::odometry::{FramePreset, OutputMode, odometry, vision_position, vision_speed};
use crate::output::options::{Autopilot, OutputMessage};

/// The estimate sender: which conventions, which message, how often.
pub(super) struct Sender {
    preset_cfg: Autopilot,
    /// The autopilot's kind (configured, or from its HEARTBEAT); nothing
    /// is sent before it is known.
    pub(super) preset: Option<FramePreset>,
    mode: OutputMode,
    est_type: MavEstimatorType,
    vision: bool,
    period_us: u64,
    last_sent_us: Option<u64>,
}

impl Sender {
    pub(super) fn new(cfg: &Config) -> Sender {
        let o = &cfg.output;
        let sender = Sender {
            preset_cfg: o.autopilot,
            preset: o.autopilot.preset(),
            mode: o.mode,
            est_type: o.estimator_type.mav(),
            vision: o.message == OutputMessage::Vision,
            period_us: (1e6 / o.rate_hz) as u64,
            last_sent_us: None,
        };
        if sender.vision && sender.preset == Some(FramePreset::Px4) {
            warn!(
                "PX4 has no VISION_SPEED_ESTIMATE handler: use output.message = \"odometry\" for velocity"
            );
        }
        sender
    }

    /// An autopilot HEARTBEAT: with `output.autopilot = "auto"`, the first
    /// one sets the conventions.
    pub(super) fn on_autopilot_heartbeat(&mut self, autopilot: MavAutopilot) {
        if self.preset_cfg == Autopilot::Auto && self.preset.is_none() {
            self.preset = Some(if autopilot == MavAutopilot::MAV_AUTOPILOT_PX4 {
                FramePreset::Px4
            } else {
                FramePreset::ArduPilot
            });
        }
    }

    /// The messages for `e` into `out` when one is due (a period of
    /// autopilot time since the last, or its clock went back) and the
    /// autopilot's kind is known; `fusion` learns what was sent. True
    /// when sent.
    pub(super) fn send(
        &mut self,
        e: &Estimate,
        fusion: &mut FusionMonitor,
        out: &mut Vec<MavMessage>,
    ) -> bool {
        let due = self
            .last_sent_us
            .is_none_or(|t| e.time_us.saturating_sub(t) + 500 >= self.period_us || e.time_us < t);
        let (true, Some(preset)) = (due, self.preset) else {
            return false;
        };
        if self.vision {
            out.push(MavMessage::VISION_POSITION_ESTIMATE(vision_position(e)));
            out.push(MavMessage::VISION_SPEED_ESTIMATE(vision_speed(e)));
        } else {
            let od = odometry(e, preset, self.mode, self.est_type);
            fusion.on_sent(&od, od.quality >= 0);
            out.push(MavMessage::ODOMETRY(od));
        }
        self.last_sent_us = Some(e.time_us);
        true
    }

    /// The autopilot rebooted: the next estimate is due at once.
    pub(super) fn reboot(&mut self) {
        self.last_sent_us = None;
    }
}

/// Our HEARTBEAT (1 Hz): an onboard controller, not an autopilot.
pub(super) fn heartbeat() -> MavMessage {
    MavMessage::HEARTBEAT(HEARTBEAT_DATA {
        custom_mode: 0,
        mavtype: MavType::MAV_TYPE_ONBOARD_CONTROLLER,
        autopilot: MavAutopilot::MAV_AUTOPILOT_INVALID,
        base_mode: MavModeFlag::empty(),
        system_status: MavState::MAV_STATE_ACTIVE,
        mavlink_version: 3,
    })
}

/// A STATUSTEXT of ours (mode changes).
pub(super) fn statustext(severity: MavSeverity, text: &str) -> MavMessage {
    MavMessage::STATUSTEXT(STATUSTEXT_DATA {
        severity,
        text: text.into(),
        id: 0,
        chunk_seq: 0,
    })
}
