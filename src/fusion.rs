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
//!   compile, so it is decoded here from its documented byte layout
//!   ([`parse_ekf_status_report`]), its CRC checked with its `crc_extra`.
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

/// ArduPilot `EKF_STATUS_REPORT` message id (ardupilotmega dialect).
pub const EKF_STATUS_REPORT_ID: u32 = 193;
/// Its `crc_extra` (from the field list of ardupilotmega.xml; checked in a test).
pub const EKF_STATUS_REPORT_CRC_EXTRA: u8 = 71;
/// Payload length without / with the `airspeed_variance` extension.
const EKF_STATUS_REPORT_LEN: usize = 22;
const EKF_STATUS_REPORT_LEN_EXT: usize = 26;

/// `EKF_STATUS_FLAGS` bits (ardupilotmega.xml).
pub mod ekf_flags {
    pub const ATTITUDE: u16 = 1;
    pub const VELOCITY_HORIZ: u16 = 2;
    pub const VELOCITY_VERT: u16 = 4;
    pub const POS_HORIZ_REL: u16 = 8;
    pub const POS_HORIZ_ABS: u16 = 16;
    pub const POS_VERT_ABS: u16 = 32;
    pub const POS_VERT_AGL: u16 = 64;
    pub const CONST_POS_MODE: u16 = 128;
    pub const PRED_POS_HORIZ_REL: u16 = 256;
    pub const PRED_POS_HORIZ_ABS: u16 = 512;
    pub const UNINITIALIZED: u16 = 1024;
    pub const GPS_GLITCHING: u16 = 32768;
}

/// ArduPilot `EKF_STATUS_REPORT`. The "variances" are innovation test
/// ratios (below 0.5 good, 0.8 or more bad), despite their names.
#[derive(Debug, Clone, Copy, PartialEq, Default)]
pub struct EkfStatusReport {
    pub flags: u16,
    pub velocity_variance: f32,
    pub pos_horiz_variance: f32,
    pub pos_vert_variance: f32,
    pub compass_variance: f32,
    pub terrain_alt_variance: f32,
    /// Extension field: `None` when the sender did not include it.
    pub airspeed_variance: Option<f32>,
}

/// Decode an `EKF_STATUS_REPORT` payload. MAVLink 2 trims trailing zero
/// bytes, so a short payload is zero-extended. Wire order (fields sorted by
/// size): five f32 at 0, 4, 8, 12, 16; `flags` u16 at 20; extension f32 at 22.
pub fn parse_ekf_status_report(payload: &[u8]) -> Option<EkfStatusReport> {
    if payload.len() > EKF_STATUS_REPORT_LEN_EXT {
        return None;
    }
    let mut b = [0u8; EKF_STATUS_REPORT_LEN_EXT];
    b[..payload.len()].copy_from_slice(payload);
    let f = |i: usize| f32::from_le_bytes([b[i], b[i + 1], b[i + 2], b[i + 3]]);
    Some(EkfStatusReport {
        velocity_variance: f(0),
        pos_horiz_variance: f(4),
        pos_vert_variance: f(8),
        compass_variance: f(12),
        terrain_alt_variance: f(16),
        flags: u16::from_le_bytes([b[20], b[21]]),
        airspeed_variance: (payload.len() > EKF_STATUS_REPORT_LEN).then(|| f(22)),
    })
}

/// Every CRC-checked `EKF_STATUS_REPORT` frame (MAVLink 1 or 2) in `bytes`,
/// with its sender's system id. Anything else is skipped.
pub fn scan_ekf_status_reports(bytes: &[u8], on: &mut impl FnMut(u8, EkfStatusReport)) {
    let mut i = 0;
    while i < bytes.len() {
        let b = &bytes[i..];
        let (hdr, sig, sysid, msgid) = match b[0] {
            0xFD if b.len() >= 10 => (
                10,
                if b[2] & 1 != 0 { 13 } else { 0 },
                b[5],
                u32::from_le_bytes([b[7], b[8], b[9], 0]),
            ),
            0xFE if b.len() >= 6 => (6, 0, b[3], b[5] as u32),
            _ => {
                i += 1;
                continue;
            }
        };
        let len = b[1] as usize;
        let total = hdr + len + 2 + sig;
        if msgid != EKF_STATUS_REPORT_ID || b.len() < total {
            i += 1;
            continue;
        }
        let crc = u16::from_le_bytes([b[hdr + len], b[hdr + len + 1]]);
        if mavlink::calculate_crc(&b[1..hdr + len], EKF_STATUS_REPORT_CRC_EXTRA) == crc
            && let Some(r) = parse_ekf_status_report(&b[hdr..hdr + len])
        {
            on(sysid, r);
            i += total;
        } else {
            i += 1;
        }
    }
}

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
            "no ODOMETRY echo (set MAV_ODOM_LP = 1 to see what PX4 received)".to_string()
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
        ) && !flags.contains(EstimatorStatusFlags::ESTIMATOR_CONST_POS_MODE);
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

    /// X.25 CRC of the message's field list (MAVLink's `crc_extra` rule):
    /// name, then type and name of each base field in wire order.
    fn crc_extra(name: &str, fields: &[(&str, &str)]) -> u8 {
        let mut crc: u16 = 0xFFFF;
        let mut acc = |b: u8| {
            let mut t = b ^ (crc & 0xFF) as u8;
            t ^= t << 4;
            crc = (crc >> 8) ^ ((t as u16) << 8) ^ ((t as u16) << 3) ^ ((t as u16) >> 4);
        };
        for b in name.bytes().chain(std::iter::once(b' ')) {
            acc(b);
        }
        for (ty, n) in fields {
            for b in ty.bytes().chain(std::iter::once(b' ')) {
                acc(b);
            }
            for b in n.bytes().chain(std::iter::once(b' ')) {
                acc(b);
            }
        }
        ((crc & 0xFF) ^ (crc >> 8)) as u8
    }

    #[test]
    fn crc_extra_follows_the_xml_field_list() {
        let ekf = [
            ("float", "velocity_variance"),
            ("float", "pos_horiz_variance"),
            ("float", "pos_vert_variance"),
            ("float", "compass_variance"),
            ("float", "terrain_alt_variance"),
            ("uint16_t", "flags"),
        ];
        assert_eq!(
            crc_extra("EKF_STATUS_REPORT", &ekf),
            EKF_STATUS_REPORT_CRC_EXTRA
        );
        // The same rule reproduces a common-dialect crc_extra the crate knows.
        let ts = [("int64_t", "tc1"), ("int64_t", "ts1")];
        assert_eq!(
            crc_extra("TIMESYNC", &ts),
            <mavlink::dialects::common::MavMessage as mavlink::Message>::extra_crc(111)
        );
    }

    fn frame(payload: &[u8], seq: u8) -> Vec<u8> {
        let mut f = vec![0xFD, payload.len() as u8, 0, 0, seq, 1, 1, 193, 0, 0];
        f.extend_from_slice(payload);
        let crc = mavlink::calculate_crc(&f[1..], EKF_STATUS_REPORT_CRC_EXTRA);
        f.extend_from_slice(&crc.to_le_bytes());
        f
    }

    #[test]
    fn ekf_status_report_decodes_from_its_byte_layout_trimmed_or_not() {
        let mut p = vec![];
        for v in [0.1f32, 0.2, 0.3, 0.4, 0.0] {
            p.extend_from_slice(&v.to_le_bytes());
        }
        p.extend_from_slice(&(ekf_flags::ATTITUDE | ekf_flags::POS_HORIZ_ABS).to_le_bytes());
        let r = parse_ekf_status_report(&p).unwrap();
        assert_eq!(r.flags, 17);
        assert_eq!(r.pos_horiz_variance, 0.2);
        assert_eq!(r.terrain_alt_variance, 0.0);
        assert_eq!(r.airspeed_variance, None);
        // MAVLink 2 trims trailing zeros: flags 0 and terrain 0 vanish.
        let short = &p[..16];
        assert_eq!(parse_ekf_status_report(short).unwrap().flags, 0);
        assert!(parse_ekf_status_report(&[0u8; 30]).is_none());
        // In a byte stream with garbage, a corrupt copy and another message.
        let good = frame(&p, 1);
        let mut bad = good.clone();
        bad[12] ^= 0x40;
        let mut stream = vec![0x00, 0xFD, 0x55];
        stream.extend_from_slice(&bad);
        stream.extend_from_slice(&good);
        stream.extend_from_slice(&good[..7]);
        let mut seen = vec![];
        scan_ekf_status_reports(&stream, &mut |sys, r| seen.push((sys, r)));
        assert_eq!(seen.len(), 1);
        assert_eq!(seen[0].0, 1);
        assert_eq!(seen[0].1.flags, 17);
    }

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
