//! Replays every recorded tlog in the shared data folder (real vehicles and
//! ArduPilot SITL) through the full pipeline: no error, a summary printed,
//! and the message counts checked against the pymavlink read-back counts
//! where the folder has them. Skips, saying so, when the folder is absent.

use std::path::{Path, PathBuf};

use mavlink::Message;
use mavlink::dialects::common::MavMessage;
use mavnav::config::Config;
use mavnav::pipeline::{Event, replay_file};
use mavnav::sample::SensorKind;

use crate::common::data_dir_or_skip;

fn tlogs_in(dir: &Path, out: &mut Vec<PathBuf>) {
    let Ok(rd) = std::fs::read_dir(dir) else {
        return;
    };
    let mut entries: Vec<PathBuf> = rd.filter_map(|e| e.ok().map(|e| e.path())).collect();
    entries.sort();
    for p in entries {
        if p.is_dir() {
            tlogs_in(&p, out);
        } else if p.extension().is_some_and(|e| e == "tlog") {
            out.push(p);
        }
    }
}

#[test]
fn every_shared_tlog_replays_without_error() {
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    let mut files = Vec::new();
    tlogs_in(&dir.join("real"), &mut files);
    let mut sitl: Vec<PathBuf> = std::fs::read_dir(&dir)
        .map(|rd| rd.filter_map(|e| e.ok().map(|e| e.path())).collect())
        .unwrap_or_default();
    sitl.sort();
    for d in sitl.iter().filter(|p| {
        p.file_name()
            .is_some_and(|n| n.to_string_lossy().starts_with("sitl-ardupilot"))
    }) {
        tlogs_in(d, &mut files);
    }
    assert!(!files.is_empty(), "no tlogs under {}", dir.display());
    let (px4, ardupilot) = (
        Config::load(Some(Path::new("px4"))).unwrap(),
        Config::load(Some(Path::new("ardupilot"))).unwrap(),
    );
    for f in &files {
        // The preset for the autopilot that wrote the file.
        let cfg = if f.to_string_lossy().contains("px4") {
            &px4
        } else {
            &ardupilot
        };
        let mut last = 0u64;
        let mut last_gps = 0u64;
        let mut order_ok = true;
        let late_limit_us = cfg.decode.gps_late_ms as u64 * 1000;
        let summary = replay_file(f, cfg, false, |e| {
            if let Event::Sample(s) = e {
                if s.kind() == SensorKind::Gps {
                    // Late fixes are passed on out of order (bounded), in order among fixes.
                    order_ok &= s.time_us() >= last_gps && s.time_us() + late_limit_us >= last;
                    last_gps = s.time_us();
                } else {
                    order_ok &= s.time_us() >= last;
                    last = s.time_us();
                }
            }
            if let Event::Reboot { .. } = e {
                last = 0;
                last_gps = 0;
            }
        })
        .unwrap_or_else(|e| panic!("{e}"));
        println!("{summary}\n");
        assert!(order_ok, "{}: samples not in time order", f.display());
        assert_eq!(summary.frames.crc_failures, 0, "{}", f.display());
        assert_eq!(summary.frames.garbage_bytes, 0, "{}", f.display());
        assert!(
            summary.samples(SensorKind::Imu) > 0,
            "{}: no IMU samples",
            f.display()
        );
        assert_eq!(
            summary.timeline.late,
            [0; 5],
            "{}: samples dropped as late",
            f.display()
        );
        check_against_pymavlink_counts(f, &summary);
    }
}

/// The data folders hold message counts from reading each tlog back with
/// pymavlink (`*_counts.json`). Every message we know must have exactly that
/// count; the ones we do not know (ardupilotmega-only) must be among our
/// unknown ids.
fn check_against_pymavlink_counts(tlog: &Path, summary: &mavnav::pipeline::Summary) {
    let dir = tlog.parent().unwrap();
    let stem = tlog.file_stem().unwrap().to_string_lossy();
    let json = [
        format!("{stem}_tlog_readback_counts.json"),
        format!("{stem}_counts.json"),
    ]
    .into_iter()
    .map(|n| dir.join(n))
    .find(|p| p.is_file());
    let Some(json) = json else {
        println!(
            "(no pymavlink counts beside {}; not cross-checked)",
            tlog.display()
        );
        return;
    };
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    let mut unknown_expected = 0u64;
    for (name, m) in v["messages"].as_object().unwrap() {
        let want = m["count"].as_u64().unwrap();
        let got = summary.messages(name);
        if got == 0 && MavMessage::message_id_from_name(name).is_none() {
            unknown_expected += want;
            continue;
        }
        assert_eq!(got, want, "{}: {name}", tlog.display());
    }
    assert_eq!(
        summary.frames.unknown_frames(),
        unknown_expected,
        "{}: frames unknown to the common dialect",
        tlog.display()
    );
    println!("cross-checked message counts against {}", json.display());
}

#[test]
fn decoding_a_real_tlog_twice_gives_identical_bytes() {
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    let tlog = dir.join("real/px4_cubeorange_takeoff_land/px4_cubeorange_takeoff_land.tlog");
    if !tlog.is_file() {
        println!("SKIPPED: {} not found", tlog.display());
        return;
    }
    let out = tempfile::tempdir().unwrap();
    let cfg = Config::load(Some(Path::new("px4"))).unwrap();
    let (a, b) = (out.path().join("a.csv"), out.path().join("b.csv"));
    mavnav::decode_command::run_decode(&tlog, &a, &cfg, false).unwrap();
    mavnav::decode_command::run_decode(&tlog, &b, &cfg, false).unwrap();
    let (x, y) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(x.len() > 100_000);
    assert_eq!(x, y);
}

/// The real ArduCopter firmware's EKF_STATUS_REPORT (ardupilotmega #193),
/// decoded from its byte layout without that dialect: the same messages and
/// flags pymavlink reads with the ardupilotmega dialect (1215 reports; flags
/// 0 ×2, 0x0a7 ×179, 0x33f ×1024, 0x400 ×10; the largest position ratio
/// 0.117). Its STATUSTEXTs say "EKF3 IMU1 is using GPS", not external nav:
/// the fusion answer must not be "yes".
#[test]
fn ardupilot_sitl_ekf_status_reports_match_pymavlink() {
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    let path = dir.join("sitl-ardupilot/sitl_ardupilot_flight.tlog");
    let Ok(bytes) = std::fs::read(&path) else {
        println!("SKIPPED: {} not found", path.display());
        return;
    };
    let mut flags = std::collections::BTreeMap::new();
    let mut max_pos_ratio = 0f32;
    let mut monitor = mavnav::live::autopilot_fusion::FusionMonitor::default();
    mavnav::wire::ekf_status::scan_ekf_status_reports(&bytes, &mut |sysid, r| {
        assert_eq!(sysid, 1);
        *flags.entry(r.flags).or_insert(0u32) += 1;
        max_pos_ratio = max_pos_ratio.max(r.pos_horiz_variance);
        monitor.on_ekf_status_report(r);
    });
    assert_eq!(
        flags.into_iter().collect::<Vec<_>>(),
        vec![(0, 2), (0x0a7, 179), (0x33f, 1024), (0x400, 10)]
    );
    assert!((max_pos_ratio - 0.117_175).abs() < 1e-5, "{max_pos_ratio}");
    let mut d = mavnav::wire::frame::Deframer::tlog(path.display().to_string());
    let mut texts = 0;
    d.push(&bytes, &mut |rec| {
        if let Ok(MavMessage::STATUSTEXT(s)) = rec.frame.parse() {
            texts += 1;
            monitor.on_statustext(s.text.to_str().unwrap_or_default());
        }
    });
    assert!(texts > 5);
    let seen = monitor.seen(Some(mavnav::output::odometry::FramePreset::ArduPilot));
    println!("fusion seen: {seen}");
    assert_eq!(
        seen.fusion,
        mavnav::live::autopilot_fusion::Fusion::Unknown,
        "{seen}"
    );
}

#[test]
fn rest_on_real_logs_only_where_they_stand_still() {
    let Some(dir) = data_dir_or_skip() else {
        return;
    };
    let rest_s = |file: &Path, preset: &str| {
        let cfg = Config::load(Some(Path::new(preset))).unwrap();
        let rep = mavnav::replay::run_replay(file, &cfg, false, None, false).unwrap();
        println!(
            "{}: {}",
            file.display(),
            mavnav::replay::rest_line(&rep.counters)
        );
        rep.counters.rest_s()
    };
    // A bench log, no GPS and no baro: 2 s still, turned by hand, ≈ 62 s
    // still. Without GPS the hand rotation is no take-off (an early version
    // latched "in the air" at the air start and never rested again).
    let bench = dir.join("real/px4_auavx21_bench_rotation/px4_auavx21_bench_rotation.tlog");
    if bench.is_file() {
        let r = rest_s(&bench, "px4");
        assert!(r > 55.0, "bench rotation: rest {r:.1} s");
    }
    // The ArduCopter SITL flight: 42.8 s on the ground before the lift-off
    // and 12 s after the landing (with vibration, the IMU's test never
    // passes in flight).
    let sitl = dir.join("sitl-ardupilot/sitl_ardupilot_flight.tlog");
    if sitl.is_file() {
        let r = rest_s(&sitl, "ardupilot");
        assert!((45.0..=56.0).contains(&r), "SITL flight: rest {r:.1} s");
    }
}
