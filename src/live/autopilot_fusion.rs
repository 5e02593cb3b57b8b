//! Is the autopilot fusing our estimate? Only what the autopilot itself
//! tells counts, and the answer says which evidence it rests on:
//!
//! - ArduPilot: EKF3 announces `STATUSTEXT` "EKF3 IMU0 is using external nav
//!   data" when it starts fusing the external-navigation source (yes; "EKF3
//!   IMU0 stopped aiding" after it: no), and
//!   streams `EKF_STATUS_REPORT` (#193, ardupilotmega dialect): its flags
//!   say whether the EKF has a position/velocity solution at all
//!   (constant-position mode or uninitialised while we send accepted
//!   estimates means no). The message is outside the common dialect we
//!   compile: `crate::wire::ekf_status` decodes it from its bytes.
//! - PX4: nothing PX4 streams names the sources EKF2 fuses — the EV start
//!   ("starting vision position fusion") goes to its console, and
//!   `ESTIMATOR_STATUS.flags` (`ESTIMATOR_STATUS_FLAGS`) has no per-source
//!   bits. What it does tell: `ESTIMATOR_STATUS` says whether EKF2 has
//!   horizontal aiding at all (none while we send accepted estimates means
//!   no), and with `MAV_ODOM_LP = 1` it streams back the ODOMETRY it
//!   received (an echo of ours: received and parsed, not proof of fusion).
//!   So a PX4 answer is "unknown" with the evidence, or "no".

use std::fmt;

use mavlink::dialects::common::{ESTIMATOR_STATUS_DATA, EstimatorStatusFlags, ODOMETRY_DATA};

use crate::output::odometry::FramePreset;
use crate::wire::ekf_status::{EkfStatusReport, ekf_flags};

/// The answer.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Fusion {
    Yes,
    No,
    Unknown,
}

impl Fusion {
    pub fn name(self) -> &'static str {
        match self {
            Fusion::Yes => "yes",
            Fusion::No => "no",
            Fusion::Unknown => "unknown",
        }
    }
}

/// The answer and the evidence it rests on.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct FusionSeen {
    pub fusion: Fusion,
    pub why: String,
}

impl Default for FusionSeen {
    fn default() -> Self {
        FusionSeen {
            fusion: Fusion::Unknown,
            why: "nothing from the autopilot yet".into(),
        }
    }
}

impl fmt::Display for FusionSeen {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{} ({})", self.fusion.name(), self.why)
    }
}

/// Our recent ODOMETRY, to recognise PX4's loopback echo of it.
const ECHO_RING: usize = 64;

/// Evidence gathered from the autopilot's messages.
#[derive(Debug, Clone)]
pub struct FusionMonitor {
    /// The "is using external nav data" text, when seen (and not stopped since).
    using_ext_nav_text: Option<String>,
    /// "EKFn IMUm stopped aiding" after it: all aiding lost.
    stopped_text: Option<String>,
    /// Which run of valid estimates the announcement came in (see `run`).
    using_run: u64,
    /// Runs of valid estimates without a gap over the autopilots' timeout.
    run: u64,
    ekf_status: Option<EkfStatusReport>,
    ekf_status_count: u64,
    estimator_status: Option<(EstimatorStatusFlags, f32)>,
    estimator_status_count: u64,
    /// ODOMETRY from the autopilot that matched one we sent / that did not.
    echoes: u64,
    foreign_odometry: u64,
    sent: [[f32; 7]; ECHO_RING],
    sent_len: usize,
    sent_next: usize,
    /// Autopilot time we have been sending valid estimates for, µs.
    sending_since_us: Option<u64>,
    last_sent_us: u64,
}

impl Default for FusionMonitor {
    fn default() -> Self {
        FusionMonitor {
            using_ext_nav_text: None,
            stopped_text: None,
            using_run: 0,
            run: 0,
            ekf_status: None,
            ekf_status_count: 0,
            estimator_status: None,
            estimator_status_count: 0,
            echoes: 0,
            foreign_odometry: 0,
            sent: [[0.0; 7]; ECHO_RING],
            sent_len: 0,
            sent_next: 0,
            sending_since_us: None,
            last_sent_us: 0,
        }
    }
}

/// How long valid estimates must have been flowing before a missing
/// solution on the autopilot's side counts as "not fused", µs.
const SETTLE_US: u64 = 5_000_000;

fn odom_key(o: &ODOMETRY_DATA) -> [f32; 7] {
    [o.x, o.y, o.z, o.q[0], o.q[1], o.q[2], o.q[3]]
}

impl FusionMonitor {
    /// A STATUSTEXT from the autopilot.
    pub fn on_statustext(&mut self, text: &str) {
        let lower = text.to_ascii_lowercase();
        let text = text.trim_end_matches('\0').to_string();
        if lower.contains("is using external nav data") {
            self.using_ext_nav_text = Some(text);
            self.using_run = self.run;
            self.stopped_text = None;
        } else if lower.contains("stopped aiding") {
            self.using_ext_nav_text = None;
            self.stopped_text = Some(text);
        }
    }

    pub fn on_ekf_status_report(&mut self, r: EkfStatusReport) {
        self.ekf_status = Some(r);
        self.ekf_status_count += 1;
    }

    pub fn on_estimator_status(&mut self, s: &ESTIMATOR_STATUS_DATA) {
        self.estimator_status = Some((s.flags, s.pos_horiz_accuracy));
        self.estimator_status_count += 1;
    }

    /// An ODOMETRY from the autopilot: an echo when it carries the pose of
    /// one we sent recently (PX4 `MAV_ODOM_LP = 1`), else its own estimate.
    pub fn on_autopilot_odometry(&mut self, o: &ODOMETRY_DATA) {
        let k = odom_key(o);
        let echo = self.sent[..self.sent_len].iter().any(|s| {
            s.iter()
                .zip(k.iter())
                .all(|(a, b)| (a - b).abs() <= 1e-4 * (1.0 + a.abs()))
        });
        if echo {
            self.echoes += 1;
        } else {
            self.foreign_odometry += 1;
        }
    }

    /// We sent `o`; `valid` = a navigating-quality estimate.
    pub fn on_sent(&mut self, o: &ODOMETRY_DATA, valid: bool) {
        self.sent[self.sent_next] = odom_key(o);
        self.sent_next = (self.sent_next + 1) % ECHO_RING;
        self.sent_len = (self.sent_len + 1).min(ECHO_RING);
        if valid {
            // A gap longer than the autopilots' timeouts restarts the clock.
            if self.sending_since_us.is_none_or(|_| {
                o.time_usec < self.last_sent_us || o.time_usec - self.last_sent_us > 300_000
            }) {
                self.sending_since_us = Some(o.time_usec);
                self.run += 1;
            }
            self.last_sent_us = o.time_usec;
        } else {
            self.sending_since_us = None;
        }
    }

    /// The autopilot rebooted: what it said before means nothing now.
    pub fn reboot(&mut self) {
        *self = FusionMonitor {
            sent: self.sent,
            sent_len: self.sent_len,
            sent_next: self.sent_next,
            ..FusionMonitor::default()
        };
    }

    fn settled(&self) -> bool {
        self.sending_since_us
            .is_some_and(|s| self.last_sent_us.saturating_sub(s) >= SETTLE_US)
    }

    /// ODOMETRY echoes of ours seen (PX4 `MAV_ODOM_LP`).
    pub fn echoes(&self) -> u64 {
        self.echoes
    }

    /// The answer for an autopilot of kind `preset` (unknown: not yet known).
    pub fn seen(&self, preset: Option<FramePreset>) -> FusionSeen {
        let (fusion, why) = match preset {
            None => (Fusion::Unknown, "no autopilot heartbeat yet".to_string()),
            Some(FramePreset::ArduPilot) => self.ardupilot(),
            Some(FramePreset::Px4) => self.px4(),
        };
        FusionSeen { fusion, why }
    }

    fn ardupilot(&self) -> (Fusion, String) {
        if let Some(t) = &self.using_ext_nav_text {
            // ArduPilot drops the source after 300 ms without valid data and
            // announces again when it takes it back up.
            if self.using_run == self.run && self.sending_since_us.is_some() {
                return (Fusion::Yes, format!("STATUSTEXT \"{t}\""));
            }
            return (
                Fusion::Unknown,
                format!(
                    "STATUSTEXT \"{t}\" came before our valid estimates paused for over 300 ms; not announced again since"
                ),
            );
        }
        if let Some(t) = &self.stopped_text {
            return (
                Fusion::No,
                format!("STATUSTEXT \"{t}\": the EKF has no aiding source"),
            );
        }
        let Some(r) = self.ekf_status else {
            return (
                Fusion::Unknown,
                "no EKF_STATUS_REPORT or \"is using external nav data\" STATUSTEXT yet".into(),
            );
        };
        use ekf_flags::*;
        let lost = r.flags & (CONST_POS_MODE | UNINITIALIZED) != 0
            || r.flags & (VELOCITY_HORIZ | POS_HORIZ_REL | POS_HORIZ_ABS) == 0;
        if lost && self.settled() {
            return (
                Fusion::No,
                format!(
                    "EKF_STATUS_REPORT flags 0x{:04x}: no horizontal solution while we send valid estimates (VISO_TYPE, EK3_SRC1_POSXY/VELXY = 6?)",
                    r.flags
                ),
            );
        }
        (
            Fusion::Unknown,
            format!(
                "EKF_STATUS_REPORT flags 0x{:04x}, velocity ratio {:.2}, position ratio {:.2}; no \"is using external nav data\" STATUSTEXT since we connected",
                r.flags, r.velocity_variance, r.pos_horiz_variance
            ),
        )
    }

    fn px4(&self) -> (Fusion, String) {
        let echo = if self.echoes > 0 {
            format!(
                "ODOMETRY echo of ours seen {} times: PX4 receives and parses it",
                self.echoes
            )
        } else {
            "no ODOMETRY echo (PX4 versions with MAV_ODOM_LP stream back what they received when it is 1)".to_string()
        };
        let Some((flags, acc)) = self.estimator_status else {
            return (
                Fusion::Unknown,
                format!("PX4 streams no fused-source bits; no ESTIMATOR_STATUS yet; {echo}"),
            );
        };
        let aided = flags.intersects(
            EstimatorStatusFlags::ESTIMATOR_VELOCITY_HORIZ
                | EstimatorStatusFlags::ESTIMATOR_POS_HORIZ_REL
                | EstimatorStatusFlags::ESTIMATOR_POS_HORIZ_ABS,
        );
        // CONST_POS_MODE alone is no aiding; PX4 main sets it beside the
        // aiding bits while the vehicle rests (0x01ef after landing with
        // vision fused throughout), so it does not veto them.
        if !aided && self.settled() {
            return (
                Fusion::No,
                format!(
                    "ESTIMATOR_STATUS flags 0x{:04x}: EKF2 has no horizontal aiding while we send valid estimates (EKF2_EV_CTRL?); {echo}",
                    flags.bits()
                ),
            );
        }
        (
            Fusion::Unknown,
            format!(
                "PX4 streams no fused-source bits; ESTIMATOR_STATUS: horizontal aiding {}, position σ {acc:.2} m; {echo}",
                if aided { "active" } else { "none yet" }
            ),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn odom(t: u64, x: f32) -> ODOMETRY_DATA {
        ODOMETRY_DATA {
            time_usec: t,
            x,
            q: [1.0, 0.0, 0.0, 0.0],
            ..ODOMETRY_DATA::default()
        }
    }

    #[test]
    fn answers_say_what_they_rest_on() {
        let mut m = FusionMonitor::default();
        assert_eq!(m.seen(None).fusion, Fusion::Unknown);
        assert_eq!(m.seen(Some(FramePreset::ArduPilot)).fusion, Fusion::Unknown);
        // ArduPilot: EKF in constant-position mode while we have been sending for 6 s.
        for k in 0..200u64 {
            m.on_sent(&odom(1_000_000 + k * 33_000, k as f32), true);
        }
        m.on_ekf_status_report(EkfStatusReport {
            flags: ekf_flags::ATTITUDE | ekf_flags::CONST_POS_MODE,
            ..Default::default()
        });
        let s = m.seen(Some(FramePreset::ArduPilot));
        assert_eq!(s.fusion, Fusion::No, "{s}");
        m.on_statustext("EKF3 IMU0 is using external nav data");
        let s = m.seen(Some(FramePreset::ArduPilot));
        assert_eq!(s.fusion, Fusion::Yes);
        assert!(s.why.contains("EKF3 IMU0"), "{s}");
        m.on_statustext("EKF3 IMU0 stopped aiding");
        assert_eq!(m.seen(Some(FramePreset::ArduPilot)).fusion, Fusion::No);
        m.on_statustext("EKF3 IMU0 is using external nav data");
        assert_eq!(m.seen(Some(FramePreset::ArduPilot)).fusion, Fusion::Yes);
        // PX4: never "yes"; the echo is recognised, PX4's own estimate is not an echo.
        m.on_autopilot_odometry(&odom(7_000_000, 199.0));
        m.on_autopilot_odometry(&odom(7_000_000, 199.5));
        assert_eq!((m.echoes, m.foreign_odometry), (1, 1));
        let s = m.seen(Some(FramePreset::Px4));
        assert_eq!(s.fusion, Fusion::Unknown);
        assert!(s.why.contains("echo of ours seen 1"), "{s}");
        m.on_estimator_status(&ESTIMATOR_STATUS_DATA {
            flags: EstimatorStatusFlags::ESTIMATOR_ATTITUDE,
            ..Default::default()
        });
        assert_eq!(m.seen(Some(FramePreset::Px4)).fusion, Fusion::No);
        // Our estimates pause (invalid, then a new run): the old announcement is stale.
        m.on_sent(&odom(8_000_000, 1.0), false);
        m.on_sent(&odom(8_033_000, 1.0), true);
        let s = m.seen(Some(FramePreset::ArduPilot));
        assert_eq!(s.fusion, Fusion::Unknown, "{s}");
        m.on_statustext("EKF3 IMU0 is using external nav data");
        assert_eq!(m.seen(Some(FramePreset::ArduPilot)).fusion, Fusion::Yes);
        m.reboot();
        assert_eq!(m.seen(Some(FramePreset::ArduPilot)).fusion, Fusion::Unknown);
    }
}
