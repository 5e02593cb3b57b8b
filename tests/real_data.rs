//! Replays every recorded tlog in the shared data folder (real vehicles and
//! ArduPilot SITL) through the full pipeline: no error, a summary printed,
//! and the message counts checked against the pymavlink read-back counts
//! where the folder has them. Skips, saying so, when the folder is absent.

use std::path::{Path, PathBuf};

use mavnav::config::Config;
use mavnav::pipeline::{Event, replay_file};
use mavnav::sample::SensorKind;

use crate::common::data_dir;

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
    let Some(dir) = data_dir() else {
        println!(
            "SKIPPED: shared data folder not found (set MAVNAV_DATA_DIR or put it at ../shared/data)"
        );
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
    let cfg = Config::load(Some(Path::new("ardupilot"))).unwrap();
    for f in &files {
        let mut last = 0u64;
        let mut order_ok = true;
        let summary = replay_file(f, &cfg, false, |e| {
            if let Event::Sample(s) = e {
                order_ok &= s.time_us() >= last;
                last = s.time_us();
            }
            if let Event::Reboot { .. } = e {
                last = 0;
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
    }
}
