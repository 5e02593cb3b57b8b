//! ArduPilot's `EKF_STATUS_REPORT` (#193, ardupilotmega dialect) from its
//! bytes. The message is outside the common dialect we compile, so the
//! deframer only counts it as an unknown id; it is decoded here from its
//! documented byte layout ([`parse_ekf_status_report`]), found in a byte
//! stream with its CRC checked against its `crc_extra`
//! ([`scan_ekf_status_reports`]). The link picks it up from the bytes it
//! reads; the live side's fusion monitor reads its flags.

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
}
