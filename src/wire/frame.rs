//! MAVLink v1/v2 framing: turns a byte stream into CRC-checked frames.
//!
//! Contract (the same for links, raw streams and tlogs):
//! - bytes arrive in chunks of any size; a partial frame is kept until the rest
//!   arrives (streaming), so the frames found never depend on how the stream
//!   was cut ([`Deframer::push`], tested at every chunk size);
//! - a frame is returned only after its CRC (with the common dialect's
//!   `crc_extra`) matched; nothing here panics on any input;
//! - whatever is not a valid frame is skipped and counted: garbage bytes (one
//!   log line per contiguous run, with the stream byte offset), CRC failures,
//!   unknown message ids (their CRC cannot be checked, so they are accepted as
//!   "unknown" only when the next record starts right after them) and a
//!   truncated tail at the end of the input.
//!
//! A tlog is the same stream with an 8-byte big-endian UNIX-µs timestamp before
//! every frame: the deframer takes that as a fixed-length record prefix, so
//! the timestamps are never mistaken for garbage or for frame starts.

use std::collections::BTreeMap;
use std::fmt;

use crc::{CRC_16_MCRF4XX, Crc, Table};
use mavlink::dialects::common::MavMessage;
use mavlink::{MavHeader, MavlinkVersion, Message};

/// Start-of-frame marker of MAVLink 1.
pub const STX_V1: u8 = 0xFE;
/// Start-of-frame marker of MAVLink 2.
pub const STX_V2: u8 = 0xFD;
/// MAVLink 2 incompatibility flag: the frame carries a 13-byte signature.
const IFLAG_SIGNED: u8 = 0x01;
const V1_HEADER: usize = 6; // STX, len, seq, sysid, compid, msgid
const V2_HEADER: usize = 10; // STX, len, incompat, compat, seq, sysid, compid, msgid[3]
const CRC_LEN: usize = 2;
const SIGNATURE_LEN: usize = 13;
/// The longest frame on the wire (signed MAVLink 2, 255-byte payload).
pub const MAX_FRAME_LEN: usize = V2_HEADER + 255 + CRC_LEN + SIGNATURE_LEN;

/// Messages outside the common dialect that mavnav reads from the raw
/// bytes with a parser of its own (the deframer only counts them).
fn read_raw_elsewhere(msgid: u32) -> Option<&'static str> {
    match msgid {
        193 => Some("ArduPilot's EKF_STATUS_REPORT, ardupilotmega dialect"),
        _ => None,
    }
}

/// Garbage runs logged at `warn` before further runs go to `debug` (the
/// counters keep counting; the summary reports them all).
const GARBAGE_RUNS_LOGGED: u64 = 20;

/// One CRC-checked MAVLink frame, payload copied inline (no allocation).
#[derive(Clone, Copy)]
pub struct Frame {
    pub version: MavlinkVersion,
    pub seq: u8,
    pub sysid: u8,
    pub compid: u8,
    pub msgid: u32,
    len: u8,
    payload: [u8; 255],
}

impl Frame {
    /// The payload as sent (MAVLink 2 trims trailing zero bytes).
    pub fn payload(&self) -> &[u8] {
        &self.payload[..self.len as usize]
    }

    /// Decode the payload into a common-dialect message.
    pub fn parse(&self) -> Result<MavMessage, mavlink::error::ParserError> {
        MavMessage::parse(self.version, self.msgid, self.payload())
    }

    /// Build a frame from a message, as it would arrive (used by tests,
    /// benchmarks and the mock autopilot).
    pub fn from_message(version: MavlinkVersion, header: MavHeader, msg: &MavMessage) -> Frame {
        let mut bytes = Vec::with_capacity(MAX_FRAME_LEN);
        encode_frame(version, header, msg, &mut bytes);
        match check_frame(&bytes) {
            Check::Valid { .. } => frame_from_bytes(&bytes),
            _ => unreachable!("a frame we serialized ourselves is valid"),
        }
    }
}

impl Frame {
    /// The frame as it goes on the wire, unsigned, its CRC computed anew
    /// (the bytes a tlog records), into `out`; returns the length, or
    /// `None` for an id outside the common dialect (its `crc_extra` is
    /// unknown here). Allocates nothing.
    pub fn write_wire(&self, out: &mut [u8; MAX_FRAME_LEN]) -> Option<usize> {
        let extra = crc_extra(self.msgid)?;
        let n = self.len as usize;
        let header = match self.version {
            MavlinkVersion::V1 => {
                out[..V1_HEADER].copy_from_slice(&[
                    STX_V1,
                    self.len,
                    self.seq,
                    self.sysid,
                    self.compid,
                    self.msgid as u8,
                ]);
                V1_HEADER
            }
            MavlinkVersion::V2 => {
                let id = self.msgid.to_le_bytes();
                out[..V2_HEADER].copy_from_slice(&[
                    STX_V2,
                    self.len,
                    0, // incompat flags: the signature is not kept
                    0,
                    self.seq,
                    self.sysid,
                    self.compid,
                    id[0],
                    id[1],
                    id[2],
                ]);
                V2_HEADER
            }
        };
        out[header..header + n].copy_from_slice(self.payload());
        let crc = frame_crc(&out[1..header + n], extra).to_le_bytes();
        out[header + n..header + n + CRC_LEN].copy_from_slice(&crc);
        Some(header + n + CRC_LEN)
    }
}

impl fmt::Debug for Frame {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.debug_struct("Frame")
            .field("version", &self.version)
            .field("seq", &self.seq)
            .field("sysid", &self.sysid)
            .field("compid", &self.compid)
            .field("msgid", &self.msgid)
            .field("payload", &self.payload())
            .finish()
    }
}

impl PartialEq for Frame {
    fn eq(&self, o: &Frame) -> bool {
        self.version == o.version
            && self.seq == o.seq
            && self.sysid == o.sysid
            && self.compid == o.compid
            && self.msgid == o.msgid
            && self.payload() == o.payload()
    }
}

/// Serialize `msg` as one MAVLink frame appended to `out`.
pub fn encode_frame(
    version: MavlinkVersion,
    header: MavHeader,
    msg: &MavMessage,
    out: &mut Vec<u8>,
) {
    mavlink::write_versioned_msg(out, version, header, msg).expect("writing to a Vec cannot fail");
}

/// `crc_extra` of a common-dialect message id, `None` when the id is unknown.
/// (`extra_crc` returns 0 for unknown ids, so 0 is double-checked.)
pub fn crc_extra(msgid: u32) -> Option<u8> {
    let e = MavMessage::extra_crc(msgid);
    if e != 0 || MavMessage::default_message_from_id(msgid).is_some() {
        Some(e)
    } else {
        None
    }
}

/// The common-dialect name of a message id, if known.
pub fn message_name(msgid: u32) -> Option<&'static str> {
    MavMessage::default_message_from_id(msgid).map(|m| m.message_name())
}

/// The MAVLink checksum, CRC-16/MCRF4XX (X.25 polynomial, reflected, init
/// 0xFFFF), computed slicing-by-16 (16 bytes a step from a 8 KiB table built
/// at compile time): the same value as `mavlink::calculate_crc`, whose
/// byte-at-a-time loop was the deframer's cost.
static MAVLINK_CRC: Crc<u16, Table<16>> = Crc::<u16, Table<16>>::new(&CRC_16_MCRF4XX);

/// CRC of a frame's bytes after the STX (header and payload), then its
/// message's `crc_extra`, as the MAVLink spec defines it.
pub fn frame_crc(header_and_payload: &[u8], crc_extra: u8) -> u16 {
    let mut d = MAVLINK_CRC.digest();
    d.update(header_and_payload);
    d.update(&[crc_extra]);
    d.finalize()
}

/// What the bytes at a frame start are.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Check {
    Valid { len: usize },
    Unknown { msgid: u32, len: usize },
    NeedMore,
    Invalid(Reject),
}

/// Why bytes were skipped.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Reject {
    /// No frame start where one was expected.
    NoFrameStart,
    /// A frame whose checksum did not match.
    BadCrc { msgid: u32 },
    /// MAVLink 2 incompatibility flags we cannot handle.
    BadFlags(u8),
    /// An unknown message id not followed by the next record.
    Unverifiable { msgid: u32 },
}

impl fmt::Display for Reject {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Reject::NoFrameStart => write!(f, "no MAVLink frame start"),
            Reject::BadCrc { msgid } => match message_name(*msgid) {
                Some(n) => write!(f, "CRC failure of {n} (id {msgid})"),
                None => write!(f, "CRC failure of id {msgid}"),
            },
            Reject::BadFlags(x) => {
                write!(f, "unsupported MAVLink 2 incompatibility flags 0x{x:02x}")
            }
            Reject::Unverifiable { msgid } => {
                write!(
                    f,
                    "unknown message id {msgid} not followed by another frame"
                )
            }
        }
    }
}

/// Length of the frame starting at `b[0]` and whether its CRC matches.
fn check_frame(b: &[u8]) -> Check {
    let Some(&stx) = b.first() else {
        return Check::NeedMore;
    };
    let (header, msgid, extra_len) = match stx {
        STX_V1 => {
            if b.len() < V1_HEADER {
                return Check::NeedMore;
            }
            (V1_HEADER, b[5] as u32, 0)
        }
        STX_V2 => {
            if b.len() < V2_HEADER {
                return Check::NeedMore;
            }
            let incompat = b[2];
            if incompat & !IFLAG_SIGNED != 0 {
                return Check::Invalid(Reject::BadFlags(incompat));
            }
            let sig = if incompat & IFLAG_SIGNED != 0 {
                SIGNATURE_LEN
            } else {
                0
            };
            (V2_HEADER, u32::from_le_bytes([b[7], b[8], b[9], 0]), sig)
        }
        _ => return Check::Invalid(Reject::NoFrameStart),
    };
    let payload_len = b[1] as usize;
    let len = header + payload_len + CRC_LEN + extra_len;
    if b.len() < len {
        return Check::NeedMore;
    }
    let Some(extra) = crc_extra(msgid) else {
        return Check::Unknown { msgid, len };
    };
    let crc_end = header + payload_len;
    let crc = u16::from_le_bytes([b[crc_end], b[crc_end + 1]]);
    if frame_crc(&b[1..crc_end], extra) == crc {
        Check::Valid { len }
    } else {
        Check::Invalid(Reject::BadCrc { msgid })
    }
}

/// Copy a checked frame out of the stream.
fn frame_from_bytes(b: &[u8]) -> Frame {
    let len = b[1];
    let mut payload = [0u8; 255];
    let (version, seq, sysid, compid, msgid, start) = if b[0] == STX_V1 {
        (MavlinkVersion::V1, b[2], b[3], b[4], b[5] as u32, V1_HEADER)
    } else {
        let id = u32::from_le_bytes([b[7], b[8], b[9], 0]);
        (MavlinkVersion::V2, b[4], b[5], b[6], id, V2_HEADER)
    };
    payload[..len as usize].copy_from_slice(&b[start..start + len as usize]);
    Frame {
        version,
        seq,
        sysid,
        compid,
        msgid,
        len,
        payload,
    }
}

/// Counters of everything the deframer saw (deterministic order: BTreeMap).
#[derive(Debug, Clone, Default, PartialEq)]
pub struct FrameStats {
    /// Bytes pushed in.
    pub bytes: u64,
    /// Frames returned (CRC checked).
    pub frames: u64,
    /// Bytes skipped because they were not part of a valid frame (this
    /// includes the bytes of frames that failed their CRC).
    pub garbage_bytes: u64,
    /// Contiguous runs of skipped bytes.
    pub garbage_runs: u64,
    /// Frames whose CRC did not match (counted where a frame was expected).
    pub crc_failures: u64,
    /// Frames skipped because of unsupported MAVLink 2 flags.
    pub bad_flags: u64,
    /// Frames of message ids the common dialect does not know, per id.
    pub unknown_ids: BTreeMap<u32, u64>,
    /// Bytes of an incomplete record at the end of the input.
    pub truncated_tail_bytes: u64,
}

impl FrameStats {
    pub fn unknown_frames(&self) -> u64 {
        self.unknown_ids.values().sum()
    }
}

/// One record: a frame, where it started, and (tlog) its timestamp.
#[derive(Debug, Clone, Copy)]
pub struct Record {
    /// Byte offset of the record (timestamp, or frame when there is none) in the stream.
    pub offset: u64,
    /// The tlog record time, UNIX µs (`None` for raw streams).
    pub timestamp_us: Option<u64>,
    pub frame: Frame,
}

#[derive(Debug, Clone, Copy)]
struct GarbageRun {
    offset: u64,
    len: u64,
    reason: Reject,
}

/// Streaming deframer: push bytes, get records. See the module docs.
pub struct Deframer {
    /// 8 for tlogs (timestamp before every frame), 0 for raw streams and links.
    prefix_len: usize,
    /// Named in log lines (file name or link URL).
    source: String,
    buf: Vec<u8>,
    /// Stream offset of `buf[0]`.
    base_offset: u64,
    run: Option<GarbageRun>,
    stats: FrameStats,
}

impl Deframer {
    /// A deframer for a raw MAVLink byte stream (links, raw files).
    pub fn raw(source: impl Into<String>) -> Deframer {
        Deframer::with_prefix(0, source)
    }

    /// A deframer for tlog records `[u64 big-endian UNIX µs][frame]`.
    pub fn tlog(source: impl Into<String>) -> Deframer {
        Deframer::with_prefix(8, source)
    }

    fn with_prefix(prefix_len: usize, source: impl Into<String>) -> Deframer {
        Deframer {
            prefix_len,
            source: source.into(),
            buf: Vec::with_capacity(64 * 1024 + MAX_FRAME_LEN),
            base_offset: 0,
            run: None,
            stats: FrameStats::default(),
        }
    }

    pub fn stats(&self) -> &FrameStats {
        &self.stats
    }

    /// Feed the next chunk of the stream; complete records go to `on_record`.
    pub fn push(&mut self, bytes: &[u8], on_record: &mut impl FnMut(&Record)) {
        self.stats.bytes += bytes.len() as u64;
        self.buf.extend_from_slice(bytes);
        self.process(false, on_record);
    }

    /// The stream ended: whatever is left is a truncated tail or garbage.
    pub fn finish(&mut self, on_record: &mut impl FnMut(&Record)) {
        self.process(true, on_record);
        self.end_run();
    }

    fn process(&mut self, eof: bool, on_record: &mut impl FnMut(&Record)) {
        let p = self.prefix_len;
        let mut pos = 0usize;
        while pos < self.buf.len() {
            let check = self.check_record(pos, eof);
            match check {
                Check::Valid { len } => {
                    self.end_run();
                    let rec = self.record_at(pos);
                    self.stats.frames += 1;
                    on_record(&rec);
                    pos += p + len;
                }
                Check::Unknown { msgid, len } => {
                    self.end_run();
                    let n = self.stats.unknown_ids.entry(msgid).or_insert(0);
                    if *n == 0 {
                        match read_raw_elsewhere(msgid) {
                            Some(what) => tracing::info!(
                                "{}: message id {msgid} ({what}) is not in the common dialect (first at byte offset {}); counted here and read by its own parser",
                                self.source,
                                self.base_offset + pos as u64
                            ),
                            None => tracing::info!(
                                "{}: message id {msgid} is not in the common dialect (first at byte offset {}); counted and skipped",
                                self.source,
                                self.base_offset + pos as u64
                            ),
                        }
                    }
                    *n += 1;
                    pos += p + len;
                }
                Check::NeedMore if !eof => break,
                Check::NeedMore if self.run.is_none() => {
                    // In sync, at the end of the input, mid-record: a truncated tail.
                    let n = (self.buf.len() - pos) as u64;
                    self.stats.truncated_tail_bytes += n;
                    tracing::warn!(
                        "{}: truncated record at byte offset {} ({n} bytes; the input ends mid-frame); skipped",
                        self.source,
                        self.base_offset + pos as u64
                    );
                    pos = self.buf.len();
                }
                Check::NeedMore | Check::Invalid(_) => {
                    let reason = match check {
                        Check::Invalid(r) => r,
                        _ => Reject::NoFrameStart,
                    };
                    self.skip_byte(pos, reason);
                    pos += 1;
                }
            }
        }
        self.buf.drain(..pos);
        self.base_offset += pos as u64;
    }

    /// Classify the record starting at `pos`.
    fn check_record(&self, pos: usize, eof: bool) -> Check {
        let p = self.prefix_len;
        let rest = &self.buf[pos..];
        if rest.len() <= p {
            return Check::NeedMore;
        }
        match check_frame(&rest[p..]) {
            Check::Unknown { msgid, len } => {
                // Cannot check the CRC: trust the length only when the next
                // record starts right after it (or the input ends there).
                let next = p + len + p;
                match rest.get(next) {
                    Some(&b) if b == STX_V1 || b == STX_V2 => Check::Unknown { msgid, len },
                    Some(_) => Check::Invalid(Reject::Unverifiable { msgid }),
                    None if eof => Check::Unknown { msgid, len },
                    None => Check::NeedMore,
                }
            }
            c => c,
        }
    }

    fn record_at(&self, pos: usize) -> Record {
        let p = self.prefix_len;
        let timestamp_us = (p == 8).then(|| {
            let mut ts = [0u8; 8];
            ts.copy_from_slice(&self.buf[pos..pos + 8]);
            u64::from_be_bytes(ts)
        });
        Record {
            offset: self.base_offset + pos as u64,
            timestamp_us,
            frame: frame_from_bytes(&self.buf[pos + p..]),
        }
    }

    fn skip_byte(&mut self, pos: usize, reason: Reject) {
        self.stats.garbage_bytes += 1;
        match &mut self.run {
            Some(run) => run.len += 1,
            None => {
                // The first rejection of a run is where a record was expected:
                // that is where a CRC failure or bad flags are counted.
                match reason {
                    Reject::BadCrc { .. } => self.stats.crc_failures += 1,
                    Reject::BadFlags(_) => self.stats.bad_flags += 1,
                    _ => {}
                }
                self.run = Some(GarbageRun {
                    offset: self.base_offset + pos as u64,
                    len: 1,
                    reason,
                });
            }
        }
    }

    fn end_run(&mut self) {
        if let Some(run) = self.run.take() {
            self.stats.garbage_runs += 1;
            let end = run.offset + run.len;
            if self.stats.garbage_runs <= GARBAGE_RUNS_LOGGED {
                tracing::warn!(
                    "{}: skipped {} bytes at byte offset {}..{} ({}); resynchronised{}",
                    self.source,
                    run.len,
                    run.offset,
                    end,
                    run.reason,
                    if self.stats.garbage_runs == GARBAGE_RUNS_LOGGED {
                        "; further skipped runs are counted, not logged"
                    } else {
                        ""
                    }
                );
            } else {
                tracing::debug!(
                    "{}: skipped {} bytes at byte offset {}..{} ({})",
                    self.source,
                    run.len,
                    run.offset,
                    end,
                    run.reason
                );
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use mavlink::dialects::common::{ATTITUDE_DATA, HEARTBEAT_DATA};

    fn header(seq: u8) -> MavHeader {
        MavHeader {
            system_id: 1,
            component_id: 1,
            sequence: seq,
        }
    }

    fn attitude(i: u32) -> MavMessage {
        MavMessage::ATTITUDE(ATTITUDE_DATA {
            time_boot_ms: 1000 + i,
            roll: 0.1 * i as f32,
            pitch: -0.2,
            yaw: 1.5,
            rollspeed: 0.0,
            pitchspeed: 0.0,
            yawspeed: 0.0,
        })
    }

    fn stream(n: u32) -> (Vec<u8>, Vec<Frame>) {
        let mut bytes = Vec::new();
        let mut frames = Vec::new();
        for i in 0..n {
            let v = if i % 3 == 0 {
                MavlinkVersion::V1
            } else {
                MavlinkVersion::V2
            };
            let msg = if i % 4 == 0 {
                MavMessage::HEARTBEAT(HEARTBEAT_DATA::default())
            } else {
                attitude(i)
            };
            encode_frame(v, header(i as u8), &msg, &mut bytes);
            frames.push(Frame::from_message(v, header(i as u8), &msg));
        }
        (bytes, frames)
    }

    #[test]
    fn write_wire_gives_back_the_bytes_the_frame_came_from() {
        let (bytes, frames) = stream(12);
        let mut again = Vec::new();
        let mut buf = [0u8; MAX_FRAME_LEN];
        for f in &frames {
            let n = f.write_wire(&mut buf).expect("common-dialect id");
            again.extend_from_slice(&buf[..n]);
        }
        assert_eq!(again, bytes);
        // An id outside the common dialect has no crc_extra here.
        let mut odd = frames[1];
        odd.msgid = 193;
        assert_eq!(odd.write_wire(&mut buf), None);
    }

    fn collect(d: &mut Deframer, bytes: &[u8], chunk: usize) -> Vec<Frame> {
        let mut out = Vec::new();
        for c in bytes.chunks(chunk) {
            d.push(c, &mut |r| out.push(r.frame));
        }
        d.finish(&mut |r| out.push(r.frame));
        out
    }

    #[test]
    fn fragmented_stream_gives_identical_frames_at_every_chunk_size() {
        let (bytes, frames) = stream(12);
        for chunk in 1..=bytes.len() {
            let mut d = Deframer::raw("test");
            assert_eq!(collect(&mut d, &bytes, chunk), frames, "chunk size {chunk}");
            assert_eq!(d.stats().garbage_bytes, 0);
        }
    }

    #[test]
    fn garbage_is_counted_and_skipped() {
        let (good, frames) = stream(6);
        let mut bytes = vec![0x00, 0x11, STX_V2, 0x03];
        bytes.extend_from_slice(&good);
        let mut d = Deframer::raw("test");
        assert_eq!(collect(&mut d, &bytes, 7), frames);
        assert_eq!(d.stats().garbage_bytes, 4);
        assert_eq!(d.stats().garbage_runs, 1);
    }

    #[test]
    fn crc_failure_is_counted_and_next_frame_found() {
        let (mut bytes, frames) = stream(5);
        // Flip a payload byte of the second frame (v2 ATTITUDE).
        let first_len = {
            let mut v = Vec::new();
            encode_frame(
                MavlinkVersion::V1,
                header(0),
                &MavMessage::HEARTBEAT(HEARTBEAT_DATA::default()),
                &mut v,
            );
            v.len()
        };
        bytes[first_len + 12] ^= 0x55;
        let mut d = Deframer::raw("test");
        let got = collect(&mut d, &bytes, 64);
        let mut want = frames.clone();
        want.remove(1);
        assert_eq!(got, want);
        assert_eq!(d.stats().crc_failures, 1);
    }

    #[test]
    fn truncated_tail_is_counted() {
        let (bytes, frames) = stream(4);
        let cut = &bytes[..bytes.len() - 3];
        let mut d = Deframer::raw("test");
        let got = collect(&mut d, cut, 5);
        assert_eq!(got, frames[..3].to_vec());
        assert!(d.stats().truncated_tail_bytes > 0);
    }

    #[test]
    fn signed_v2_frame_is_read_and_its_signature_skipped() {
        let msg = attitude(3);
        let mut b = Vec::new();
        encode_frame(MavlinkVersion::V2, header(9), &msg, &mut b);
        // Mark it signed: the flag is inside the CRC, so recompute it, then
        // append a 13-byte signature (link id, timestamp, signature).
        b[2] = IFLAG_SIGNED;
        let crc_end = b.len() - CRC_LEN;
        let crc = mavlink::calculate_crc(&b[1..crc_end], crc_extra(30).unwrap());
        b[crc_end..].copy_from_slice(&crc.to_le_bytes());
        b.extend_from_slice(&[7u8; SIGNATURE_LEN]);
        let (next, frames) = stream(2);
        b.extend_from_slice(&next);
        let mut d = Deframer::raw("signed");
        let got = collect(&mut d, &b, 5);
        assert_eq!(got.len(), 3);
        assert_eq!(got[0].seq, 9);
        assert_eq!(got[1..], frames[..]);
        assert_eq!(d.stats().garbage_bytes, 0);
    }

    #[test]
    fn frame_crc_equals_mavlinks_own() {
        // Every length up to a full frame, every crc_extra class.
        let mut x: u32 = 777;
        let bytes: Vec<u8> = (0..300)
            .map(|_| {
                x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
                (x >> 16) as u8
            })
            .collect();
        for len in 0..bytes.len() {
            for extra in [0u8, 1, 50, 124, 255] {
                assert_eq!(
                    frame_crc(&bytes[..len], extra),
                    mavlink::calculate_crc(&bytes[..len], extra),
                    "len {len} extra {extra}"
                );
            }
        }
        // The catalogue check value of CRC-16/MCRF4XX on "123456789".
        assert_eq!(MAVLINK_CRC.checksum(b"123456789"), 0x6F91);
    }

    #[test]
    fn random_bytes_never_panic() {
        // A deterministic LCG: no dependency, reproducible.
        let mut x: u32 = 12345;
        let mut bytes = Vec::new();
        for _ in 0..20_000 {
            x = x.wrapping_mul(1_103_515_245).wrapping_add(12345);
            let b = (x >> 16) as u8;
            bytes.push(if b.is_multiple_of(7) {
                STX_V2
            } else if b.is_multiple_of(11) {
                STX_V1
            } else {
                b
            });
        }
        for prefix in [0, 8] {
            let mut d = Deframer::with_prefix(prefix, "fuzz");
            collect(&mut d, &bytes, 333);
            let s = d.stats();
            assert_eq!(s.bytes, bytes.len() as u64);
        }
    }
}
