//! The tlog reader on a damaged file: injected garbage (including bytes that
//! look like frame starts), a CRC error, a frame of an unknown message id and
//! a truncated tail. Every valid frame must still be read, in order, with its
//! timestamp; every problem counted.

use std::io::Write;

use mavlink::MavlinkVersion;
use mavlink::dialects::common::*;
use mavnav::wire::frame::{Deframer, STX_V1, STX_V2, encode_frame};
use mavnav::wire::tlog::{FileFormat, TlogReader};

use crate::common::header;

struct Built {
    bytes: Vec<u8>,
    /// (timestamp, msgid, seq) of every frame that must be read.
    expected: Vec<(u64, u32, u8)>,
}

fn attitude(i: u32) -> MavMessage {
    MavMessage::ATTITUDE(ATTITUDE_DATA {
        time_boot_ms: i * 20,
        roll: i as f32 * 0.01,
        ..Default::default()
    })
}

fn damaged_tlog() -> Built {
    let mut bytes = Vec::new();
    let mut expected = Vec::new();
    for i in 0..60u32 {
        let ts = 1_700_000_000_000_000 + i as u64 * 20_000;
        let version = if i % 2 == 0 {
            MavlinkVersion::V1
        } else {
            MavlinkVersion::V2
        };
        let msg = if i % 10 == 0 {
            MavMessage::SYSTEM_TIME(SYSTEM_TIME_DATA {
                time_unix_usec: ts,
                time_boot_ms: i * 20,
            })
        } else {
            attitude(i)
        };
        let mut frame = Vec::new();
        encode_frame(version, header(1, i as u8), &msg, &mut frame);
        match i {
            // Garbage before this record, with fake frame starts in it.
            7 => bytes.extend_from_slice(&[0x00, STX_V2, 0x05, 0xAA, STX_V1, 0x01, 0x02, 0x33]),
            // CRC error: flip a payload byte.
            13 => frame[12] ^= 0x40,
            // An unknown message id (ardupilotmega-only 193, EKF_STATUS_REPORT): patch the id.
            21 => {
                frame.clear();
                encode_frame(MavlinkVersion::V2, header(1, 21), &attitude(21), &mut frame);
                frame[7] = 193;
            }
            // Garbage right after a CRC-valid record, then a long run.
            30 => bytes.extend(std::iter::repeat_n(STX_V2, 40)),
            _ => {}
        }
        bytes.extend_from_slice(&ts.to_be_bytes());
        bytes.extend_from_slice(&frame);
        if i != 13 && i != 21 {
            expected.push((ts, msg_id(&msg), i as u8));
        }
    }
    // A truncated tail: a record cut mid-frame.
    let mut last = Vec::new();
    encode_frame(MavlinkVersion::V2, header(1, 99), &attitude(99), &mut last);
    bytes.extend_from_slice(&1_700_000_002_000_000u64.to_be_bytes());
    bytes.extend_from_slice(&last[..last.len() - 5]);
    Built { bytes, expected }
}

fn msg_id(m: &MavMessage) -> u32 {
    use mavlink::Message;
    m.message_id()
}

#[test]
fn every_valid_frame_is_read_from_a_damaged_tlog_at_every_chunk_size() {
    let b = damaged_tlog();
    for chunk in [1usize, 2, 3, 7, 13, 64, 255, 256, 1000, b.bytes.len()] {
        let mut d = Deframer::tlog("damaged.tlog");
        let mut got = Vec::new();
        for c in b.bytes.chunks(chunk) {
            d.push(c, &mut |r| {
                got.push((r.timestamp_us.unwrap(), r.frame.msgid, r.frame.seq))
            });
        }
        d.finish(&mut |r| got.push((r.timestamp_us.unwrap(), r.frame.msgid, r.frame.seq)));
        assert_eq!(got, b.expected, "chunk {chunk}");
        let s = d.stats();
        assert_eq!(s.crc_failures, 1, "chunk {chunk}: {s:?}");
        assert_eq!(s.unknown_ids.get(&193), Some(&1), "chunk {chunk}: {s:?}");
        assert_eq!(s.garbage_runs, 3, "chunk {chunk}: {s:?}");
        assert!(s.truncated_tail_bytes > 0, "chunk {chunk}: {s:?}");
        assert_eq!(s.frames as usize, b.expected.len());
    }
}

#[test]
fn tlog_reader_reads_a_damaged_file() {
    let b = damaged_tlog();
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(&b.bytes).unwrap();
    let mut r = TlogReader::open(f.path(), FileFormat::Tlog).unwrap();
    let mut n = 0;
    let mut progress = 0;
    r.read_all(|_| n += 1, |p| progress = p).unwrap();
    assert_eq!(n, b.expected.len());
    assert_eq!(progress, b.bytes.len() as u64);
}

#[test]
fn raw_stream_mode_reads_frames_without_timestamps() {
    let mut bytes = vec![0x42, 0x42];
    for i in 0..20u32 {
        encode_frame(
            MavlinkVersion::V2,
            header(1, i as u8),
            &attitude(i),
            &mut bytes,
        );
    }
    let mut f = tempfile::NamedTempFile::new().unwrap();
    f.write_all(&bytes).unwrap();
    let mut r = TlogReader::open(f.path(), FileFormat::Raw).unwrap();
    let mut got = Vec::new();
    r.read_all(|rec| got.push((rec.timestamp_us, rec.frame.seq)), |_| {})
        .unwrap();
    assert_eq!(got, (0..20u8).map(|s| (None, s)).collect::<Vec<_>>());
    assert_eq!(r.stats().garbage_bytes, 2);
}

#[test]
fn missing_file_is_one_line_naming_it() {
    let e = TlogReader::open(
        std::path::Path::new("no/such/flight.tlog"),
        FileFormat::Tlog,
    )
    .err()
    .unwrap();
    let msg = e.to_string();
    assert!(
        msg.contains("no/such/flight.tlog") && !msg.contains('\n'),
        "{msg}"
    );
}

/// `mavnav ARGS…`: (exit success, stderr).
fn mavnav(args: &[&std::ffi::OsStr]) -> (bool, String) {
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mavnav"))
        .args(args)
        .output()
        .unwrap();
    (
        out.status.success(),
        String::from_utf8_lossy(&out.stderr).into_owned(),
    )
}

/// 10 kB of xorshift bytes: no MAVLink in it (fixed seed, checked below).
fn pseudo_random_bytes() -> Vec<u8> {
    let mut x = 0x9E37_79B9_7F4A_7C15u64;
    (0..10_000)
        .map(|_| {
            x ^= x << 13;
            x ^= x >> 7;
            x ^= x << 17;
            (x >> 56) as u8
        })
        .collect()
}

#[test]
fn a_file_without_mavlink_fails_replay_and_decode_with_one_line_naming_it() {
    let dir = tempfile::tempdir().unwrap();
    let empty = dir.path().join("empty.tlog");
    let noise = dir.path().join("noise.bin");
    std::fs::write(&empty, b"").unwrap();
    std::fs::write(&noise, pseudo_random_bytes()).unwrap();
    let csv = dir.path().join("x.csv");
    for (file, bytes) in [(&empty, 0), (&noise, 10_000)] {
        for raw in [false, true] {
            for cmd in ["replay", "decode"] {
                let mut args = vec![cmd.as_ref(), file.as_os_str(), "--out".as_ref()];
                args.push(csv.as_os_str());
                if raw {
                    args.push("--raw".as_ref());
                }
                let (ok, stderr) = mavnav(&args);
                let what = format!("{cmd} {} raw={raw}: {stderr}", file.display());
                assert!(!ok, "{what}");
                let err: Vec<&str> = stderr.lines().filter(|l| l.starts_with("error:")).collect();
                assert_eq!(err.len(), 1, "{what}");
                let name = file.file_name().unwrap().to_str().unwrap();
                assert!(err[0].contains(name), "{what}");
                assert!(
                    err[0].contains(&format!("no valid MAVLink frame found in {bytes} bytes")),
                    "{what}"
                );
                // The fix: the other layout.
                let hint = if raw { "drop --raw" } else { "add --raw" };
                assert!(err[0].contains(hint), "{what}");
                assert!(!csv.exists(), "no output written: {what}");
            }
        }
    }
    // A good small tlog still replays.
    let good = dir.path().join("good.tlog");
    std::fs::write(&good, mavnav::fixture::synthetic_stream(2, false)).unwrap();
    let (ok, stderr) = mavnav(&[
        "replay".as_ref(),
        good.as_os_str(),
        "--out".as_ref(),
        csv.as_os_str(),
    ]);
    assert!(ok, "{stderr}");
    assert!(csv.exists());
}
