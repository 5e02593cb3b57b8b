//! The shared ingest path end to end: reboot detection, time order and
//! duplicates through the reorder buffer, `decode` CSV determinism (two runs,
//! identical bytes) and the summary on a generated fixture.

use mavlink::MavlinkVersion;
use mavlink::dialects::common::*;
use mavnav::config::Config;
use mavnav::decode_command::run_decode;
use mavnav::fixture::synthetic_stream;
use mavnav::output::samples_csv::HEADER;
use mavnav::pipeline::{Event, Pipeline, replay_file};
use mavnav::replay::run_replay;
use mavnav::sample::{Sample, SensorKind};
use mavnav::wire::frame::Deframer;

use crate::common::TlogWriter;
use crate::decode::px4_heartbeat;

fn imu(time_usec: u64) -> MavMessage {
    MavMessage::HIGHRES_IMU(HIGHRES_IMU_DATA {
        time_usec,
        zacc: -9.8,
        fields_updated: HighresImuUpdatedFlags::from_bits_retain(0x3F),
        ..Default::default()
    })
}

fn run(bytes: &[u8], cfg: &Config) -> Vec<Event> {
    let mut d = Deframer::tlog("mem");
    let mut p = Pipeline::new(cfg);
    let mut out = Vec::new();
    d.push(bytes, &mut |r| p.push_record(r, &mut |e| out.push(*e)));
    d.finish(&mut |r| p.push_record(r, &mut |e| out.push(*e)));
    p.finish(&mut |e| out.push(*e));
    out
}

#[test]
fn boot_time_jumping_back_is_a_reboot() {
    let mut w = TlogWriter::default();
    let t0 = 1_700_000_000_000_000;
    w.v2(t0, &px4_heartbeat());
    for i in 0..100u64 {
        w.v2(t0 + i * 5000, &imu(600_000_000 + i * 5000)); // 600 s of uptime
    }
    for i in 0..100u64 {
        w.v2(t0 + 2_000_000 + i * 5000, &imu(1_000_000 + i * 5000)); // rebooted: 1 s
    }
    let ev = run(&w.bytes, &Config::embedded_default());
    let reboots: Vec<usize> = ev
        .iter()
        .enumerate()
        .filter(|(_, e)| matches!(e, Event::Reboot { .. }))
        .map(|(i, _)| i)
        .collect();
    assert_eq!(
        reboots,
        vec![100],
        "all old-boot samples first, then the reboot"
    );
    assert_eq!(
        ev[100],
        Event::Reboot {
            last_us: 600_495_000,
            new_us: 1_000_000
        }
    );
    assert_eq!(ev.len(), 201);
    assert!(matches!(ev[101], Event::Sample(Sample::Imu(s)) if s.time_us == 1_000_000));
}

#[test]
fn out_of_order_and_duplicate_samples_come_out_ordered_once() {
    let mut w = TlogWriter::default();
    let t0 = 1_700_000_000_000_000;
    w.v2(t0, &px4_heartbeat());
    for t in [10_000u64, 20_000, 15_000, 20_000, 30_000, 25_000, 400_000] {
        w.v2(t0 + t, &imu(t));
    }
    let times: Vec<u64> = run(&w.bytes, &Config::embedded_default())
        .iter()
        .filter_map(|e| {
            if let Event::Sample(s) = e {
                Some(s.time_us())
            } else {
                None
            }
        })
        .collect();
    assert_eq!(times, vec![10_000, 15_000, 20_000, 25_000, 30_000, 400_000]);
}

#[test]
fn v1_frames_and_other_systems() {
    let mut w = TlogWriter::default();
    let t0 = 1_700_000_000_000_000;
    w.record(t0, 1, MavlinkVersion::V1, &px4_heartbeat());
    w.record(t0 + 1, 255, MavlinkVersion::V1, &imu(5)); // GCS: ignored
    w.record(t0 + 2, 1, MavlinkVersion::V1, &imu(10));
    let ev = run(&w.bytes, &Config::embedded_default());
    assert_eq!(ev.len(), 1);
}

#[test]
fn decode_csv_is_deterministic_and_exact() {
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("synthetic.tlog");
    std::fs::write(&tlog, synthetic_stream(4, false)).unwrap();
    let cfg = Config::embedded_default();
    let (a, b) = (dir.path().join("a.csv"), dir.path().join("b.csv"));
    let sa = run_decode(&tlog, &a, &cfg, false).unwrap();
    run_decode(&tlog, &b, &cfg, false).unwrap();
    let (ba, bb) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_eq!(ba, bb, "two decodes of the same file differ");
    let text = String::from_utf8(ba).unwrap();
    let mut lines = text.lines();
    assert_eq!(lines.next(), Some(HEADER));
    let rows: Vec<&str> = lines.collect();
    // 4 s: IMU 200 Hz, mag 50 Hz, baro 25 Hz (SCALED_PRESSURE), GPS 5 Hz.
    assert_eq!(sa.samples(SensorKind::Imu), 800);
    assert_eq!(sa.samples(SensorKind::Mag), 200);
    assert_eq!(sa.samples(SensorKind::Baro), 100);
    assert_eq!(sa.samples(SensorKind::Gps), 20);
    assert_eq!(rows.len(), 1120);
    assert!(rows.iter().all(|r| r.split(',').count() == 23));
    let mut prev = 0u64;
    for r in &rows {
        let t: u64 = r.split(',').next().unwrap().parse().unwrap();
        assert!(t >= prev, "time order: {r}");
        prev = t;
    }
    println!("{sa}");
}

#[test]
fn raw_stream_replay_matches_tlog_samples() {
    let dir = tempfile::tempdir().unwrap();
    let (t, r) = (dir.path().join("s.tlog"), dir.path().join("s.raw"));
    std::fs::write(&t, synthetic_stream(2, false)).unwrap();
    std::fs::write(&r, synthetic_stream(2, true)).unwrap();
    let cfg = Config::embedded_default();
    let collect = |p: &std::path::Path, raw: bool| {
        let mut v = Vec::new();
        replay_file(p, &cfg, raw, |e| {
            if let Event::Sample(s) = e {
                v.push(*s)
            }
        })
        .unwrap();
        v
    };
    let (a, b) = (collect(&t, false), collect(&r, true));
    // 560 sensor samples and the autopilot's one HEARTBEAT after its first
    // time-stamped message (stamped with that message's time, so the same
    // in both).
    assert_eq!(a.len(), 561);
    assert_eq!(a, b);
}

#[test]
fn decode_of_missing_file_names_it() {
    let dir = tempfile::tempdir().unwrap();
    let e = run_decode(
        std::path::Path::new("missing.tlog"),
        &dir.path().join("o.csv"),
        &Config::embedded_default(),
        false,
    )
    .unwrap_err();
    assert!(format!("{e:#}").contains("missing.tlog"), "{e:#}");
}

/// The synthetic stream with the HIGHRES_IMU stamped `at_us` re-stamped
/// `to_us` (every record re-encoded, the rest unchanged).
fn one_imu_restamped(bytes: &[u8], at_us: u64, to_us: u64) -> Vec<u8> {
    let mut w = TlogWriter::default();
    let mut d = Deframer::tlog("synthetic");
    let mut put = |r: &mavnav::wire::frame::Record| {
        let mut msg = r.frame.parse().unwrap();
        if let MavMessage::HIGHRES_IMU(m) = &mut msg
            && m.time_usec == at_us
        {
            m.time_usec = to_us;
        }
        w.record(
            r.timestamp_us.unwrap(),
            r.frame.sysid,
            r.frame.version,
            &msg,
        );
    };
    d.push(bytes, &mut put);
    d.finish(&mut put);
    w.bytes
}

#[test]
fn a_lone_imu_stamp_an_hour_ahead_or_back_is_one_counted_drop_not_two_resets() {
    let dir = tempfile::tempdir().unwrap();
    let cfg = Config::embedded_default();
    let clean = synthetic_stream(30, false);
    let replay = |name: &str, bytes: &[u8]| {
        let p = dir.path().join(name);
        std::fs::write(&p, bytes).unwrap();
        run_replay(&p, &cfg, false, None, false).unwrap()
    };
    let base = replay("clean.tlog", &clean);
    // Jumped at 25.005 s (HIGHRES_IMU without mag or baro, no HEARTBEAT
    // next to it), well after the estimator started.
    let at = 25_005_000;
    assert_eq!(base.resets, 0);
    assert!(
        base.first_navigating_us.is_some_and(|t| t < at),
        "navigating before the jump"
    );
    for to in [at + 3_600_000_000, 1_000_000] {
        let r = replay("jumped.tlog", &one_imu_restamped(&clean, at, to));
        let t = &r.summary.timeline;
        assert_eq!((r.resets, r.reboots, t.reboots), (0, 0, 0), "to {to}: {r}");
        assert_eq!(r.counters.imu_gaps, 0, "to {to}");
        assert_eq!(t.unconfirmed_jumps, [1, 0, 0, 0, 0], "to {to}");
        // The estimates went on: all but the dropped sample's.
        assert_eq!(r.estimates, base.estimates - 1, "to {to}");
        assert!(
            r.to_string()
                .contains("not confirmed by the samples after them")
        );
    }
}
