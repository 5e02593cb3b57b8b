//! MAVLink 2 framing of the autopilot's side: our frames (system 1,
//! component 1, our own sequence counter) and the checked split of incoming
//! datagrams.

use std::collections::BTreeMap;

use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

/// Autopilot system id.
pub const SYSTEM_ID: u8 = 1;
/// Autopilot component id (MAV_COMP_ID_AUTOPILOT1).
pub const COMPONENT_ID: u8 = 1;

/// Encodes messages as MAVLink 2 frames with a running sequence number.
#[derive(Debug, Clone, Default)]
pub struct FrameWriter {
    seq: u8,
}

impl FrameWriter {
    /// Restart the sequence (an autopilot reboot).
    pub fn reset(&mut self) {
        self.seq = 0;
    }

    /// One complete MAVLink 2 frame.
    pub fn encode(&mut self, msg: &MavMessage) -> Vec<u8> {
        let mut out = Vec::with_capacity(64);
        self.encode_into(msg, &mut out);
        out
    }

    /// Append one complete MAVLink 2 frame to `out`.
    pub fn encode_into(&mut self, msg: &MavMessage, out: &mut Vec<u8>) {
        let header = MavHeader {
            system_id: SYSTEM_ID as u32,
            component_id: COMPONENT_ID,
            sequence: self.seq,
        };
        self.seq = self.seq.wrapping_add(1);
        // Writing to a Vec cannot fail.
        let _ = mavlink::write_versioned_msg(out, MavlinkVersion::V2, header, msg);
    }
}

impl FrameWriter {
    /// Append one MAVLink 2 frame of a message outside the common dialect
    /// (e.g. ArduPilot's EKF_STATUS_REPORT), from its payload and `crc_extra`.
    /// Trailing zero bytes are trimmed, as MAVLink 2 senders do.
    pub fn encode_raw_into(
        &mut self,
        msgid: u32,
        crc_extra: u8,
        payload: &[u8],
        out: &mut Vec<u8>,
    ) {
        let mut len = payload.len().min(255);
        while len > 1 && payload[len - 1] == 0 {
            len -= 1;
        }
        let start = out.len();
        let id = msgid.to_le_bytes();
        out.extend_from_slice(&[
            0xFD,
            len as u8,
            0,
            0,
            self.seq,
            SYSTEM_ID,
            COMPONENT_ID,
            id[0],
            id[1],
            id[2],
        ]);
        out.extend_from_slice(&payload[..len]);
        let crc = mavlink::calculate_crc(&out[start + 1..], crc_extra);
        out.extend_from_slice(&crc.to_le_bytes());
        self.seq = self.seq.wrapping_add(1);
    }
}

/// A message received from the companion.
#[derive(Debug, Clone)]
pub struct Received {
    /// Sender system id.
    pub system_id: u8,
    /// Sender component id.
    pub component_id: u8,
    /// The message.
    pub msg: MavMessage,
}

/// Counts of what arrived, including what could not be used.
#[derive(Debug, Clone, Default, PartialEq)]
pub struct RxStats {
    /// Good messages by name.
    pub by_name: BTreeMap<&'static str, u64>,
    /// Frames with a bad checksum.
    pub crc_errors: u64,
    /// Frames of messages outside the common dialect, or undecodable payloads.
    pub unknown_or_bad: u64,
    /// Bytes skipped looking for a frame start (garbage, truncated frames).
    pub skipped_bytes: u64,
}

/// Split a datagram into messages; corrupt parts are counted in `stats`.
pub fn parse_datagram(buf: &[u8], stats: &mut RxStats, out: &mut Vec<Received>) {
    let mut i = 0;
    while i < buf.len() {
        let (hdr, sig_len) = match buf[i] {
            0xFD => (
                10usize,
                if buf.get(i + 2).is_some_and(|f| f & 1 != 0) {
                    13
                } else {
                    0
                },
            ),
            0xFE => (6usize, 0),
            _ => {
                stats.skipped_bytes += 1;
                i += 1;
                continue;
            }
        };
        let Some(&len) = buf.get(i + 1) else {
            stats.skipped_bytes += (buf.len() - i) as u64;
            break;
        };
        let total = hdr + len as usize + 2 + sig_len;
        if i + total > buf.len() {
            // Either a truncated frame or a stray start byte: skip the byte and
            // keep scanning, so a good frame behind a stray 0xFD is not lost.
            stats.skipped_bytes += 1;
            i += 1;
            continue;
        }
        let f = &buf[i..i + total];
        let (version, sys, comp, id) = if hdr == 10 {
            (
                MavlinkVersion::V2,
                f[5],
                f[6],
                u32::from_le_bytes([f[7], f[8], f[9], 0]),
            )
        } else {
            (MavlinkVersion::V1, f[3], f[4], f[5] as u32)
        };
        let payload = &f[hdr..hdr + len as usize];
        let crc_got = u16::from_le_bytes([f[hdr + len as usize], f[hdr + len as usize + 1]]);
        let extra = MavMessage::extra_crc(id);
        if extra == 0 && MavMessage::default_message_from_id(id).is_none() {
            // Outside the common dialect (e.g. our own EKF_STATUS_REPORT):
            // its CRC cannot be checked, so its length is not trusted
            // either; count it and resynchronise on the next byte.
            stats.unknown_or_bad += 1;
            i += 1;
            continue;
        }
        let crc = mavlink::calculate_crc(&f[1..hdr + len as usize], extra);
        if crc != crc_got {
            stats.crc_errors += 1;
            // Resynchronise on the next byte: the length may be garbage too.
            i += 1;
            continue;
        }
        match MavMessage::parse(version, id, payload) {
            Ok(msg) => {
                *stats.by_name.entry(msg.message_name()).or_default() += 1;
                out.push(Received {
                    system_id: sys,
                    component_id: comp,
                    msg,
                });
            }
            Err(_) => stats.unknown_or_bad += 1,
        }
        i += total;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{HEARTBEAT_DATA, TIMESYNC_DATA};

    /// `n` TIMESYNC frames from one writer: `tc1` = i, `ts1` = `ts1_from` + i.
    fn timesync_frames(n: i64, ts1_from: i64) -> Vec<u8> {
        let mut w = FrameWriter::default();
        let mut out = vec![];
        for i in 0..n {
            w.encode_into(
                &MavMessage::TIMESYNC(TIMESYNC_DATA {
                    tc1: i,
                    ts1: ts1_from + i,
                    target_system: 0,
                    target_component: 0,
                }),
                &mut out,
            );
        }
        out
    }

    /// Garbage, every truncation of a valid stream, and random corruption are
    /// counted and skipped, never a panic; intact frames after them still parse.
    #[test]
    fn bad_input_never_panics() {
        use rand::{Rng, SeedableRng};
        let good = timesync_frames(4, 0);
        for cut in 0..good.len() {
            let mut st = RxStats::default();
            let mut out = vec![];
            parse_datagram(&good[..cut], &mut st, &mut out);
            assert!(out.len() <= 4);
        }
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(9);
        for _ in 0..2000 {
            let mut buf = good.clone();
            for _ in 0..rng.random_range(1..6) {
                let i = rng.random_range(0..buf.len());
                buf[i] = rng.random();
            }
            let junk: Vec<u8> = (0..rng.random_range(0..300))
                .map(|_| rng.random())
                .collect();
            buf.extend_from_slice(&junk);
            buf.extend_from_slice(&good);
            let mut st = RxStats::default();
            let mut out = vec![];
            parse_datagram(&buf, &mut st, &mut out);
            assert!(out.len() >= 4, "the intact copy at the end parses");
        }
    }

    /// Our frames read back with the mavlink crate's own reader (its framing
    /// and CRC check, not ours): header ids, sequence, and the message.
    #[test]
    fn mavlink_crate_reader_accepts_our_frames() {
        let stream = timesync_frames(3, 10);
        let mut r = mavlink::MavlinkReader::new(std::io::Cursor::new(stream));
        for i in 0..3 {
            let (h, m): (MavHeader, MavMessage) = r.read_message(MavlinkVersion::V2).unwrap();
            assert_eq!((h.system_id, h.component_id, h.sequence), (1, 1, i as u8));
            assert!(matches!(m, MavMessage::TIMESYNC(t) if t.tc1 == i && t.ts1 == 10 + i));
        }
    }

    #[test]
    fn frames_round_trip_and_corruption_is_counted() {
        let mut w = FrameWriter::default();
        let a = w.encode(&MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()));
        let b = w.encode(&MavMessage::TIMESYNC(TIMESYNC_DATA {
            tc1: 0,
            ts1: 42,
            target_system: 0,
            target_component: 0,
        }));
        assert_eq!(a[0], 0xFD);
        assert_eq!(b[4], 1, "sequence increments");
        let mut buf = vec![0x55, 0x00];
        buf.extend_from_slice(&a);
        let mut bad = b.clone();
        let n = bad.len();
        bad[n - 3] ^= 0xFF;
        buf.extend_from_slice(&bad);
        buf.extend_from_slice(&b);
        buf.extend_from_slice(&a[..5]); // truncated
        let mut stats = RxStats::default();
        let mut out = vec![];
        parse_datagram(&buf, &mut stats, &mut out);
        assert_eq!(out.len(), 2);
        assert_eq!(stats.crc_errors, 1);
        assert!(matches!(
            out[1].msg,
            MavMessage::TIMESYNC(TIMESYNC_DATA { ts1: 42, .. })
        ));
        assert_eq!(out[0].system_id, 1);
        assert_eq!(stats.by_name.get("HEARTBEAT"), Some(&1));
        assert!(stats.skipped_bytes >= 7);
    }
}
