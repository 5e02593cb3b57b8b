//! Accuracy and consistency against the mock autopilot's truth, through the
//! whole replay path (tlog → decoder → buffer → estimator → CSV), with the
//! issue's thresholds where the scenario meets them (see README for all figures).

use std::path::PathBuf;

use mavnav::config::Config;
use mavnav::estimator::options::GpsSpeed;
use mavnav::replay::{ReplayReport, run_replay};
use mavnav_sitl::faults::Fault;
use mavnav_sitl::{Flavour, Scenario, ScoreOptions, ScoreReport, record, score_csv_with};

/// A scenario recorded to a tlog and its truth in a temporary directory.
struct Recorded {
    dir: tempfile::TempDir,
    tlog: PathBuf,
    truth: PathBuf,
}

fn recorded(sc: &Scenario, flavour: Flavour) -> Recorded {
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("f.tlog");
    let truth = dir.path().join("truth.csv");
    record(sc, flavour, &tlog, &truth).unwrap();
    Recorded { dir, tlog, truth }
}

/// The survey (PX4 flavour) with one scripted fault, and its recording.
fn survey_with(fault: Fault) -> (Scenario, Recorded) {
    let mut sc = Scenario::load("survey").unwrap();
    sc.faults.push(fault);
    let rec = recorded(&sc, Flavour::Px4);
    (sc, rec)
}

impl Recorded {
    /// Replay with `cfg` into `name` (in the directory) and score it.
    fn replay_and_score(&self, cfg: &Config, name: &str) -> (ScoreReport, ReplayReport, PathBuf) {
        let est = self.dir.path().join(name);
        let rep = run_replay(&self.tlog, cfg, false, Some(&est), false).unwrap();
        let r = score_csv_with(&est, &self.truth, &ScoreOptions::default()).unwrap();
        (r, rep, est)
    }
}

/// Score `est` against the recording's truth between two times of the
/// scenario (its fault windows' clock), converted to the boot clock.
fn score_window(
    rec: &Recorded,
    est: &std::path::Path,
    sc: &Scenario,
    from_s: f64,
    to_s: f64,
) -> ScoreReport {
    let window = ScoreOptions {
        from_time_usec: Some(sc.boot_time_us(from_s)),
        to_time_usec: Some(sc.boot_time_us(to_s)),
    };
    score_csv_with(est, &rec.truth, &window).unwrap()
}

fn replay_and_score(name: &str, flavour: Flavour) -> ScoreReport {
    let rec = recorded(&Scenario::load(name).unwrap(), flavour);
    let (r, _, _) = rec.replay_and_score(&Config::embedded_default(), "est.csv");
    println!("{name} {flavour}:\n{r}");
    r
}

#[test]
fn survey_px4_meets_the_accuracy_and_consistency_targets() {
    let r = replay_and_score("survey", Flavour::Px4);
    assert!(r.tilt_rms_deg <= 0.3, "tilt {}", r.tilt_rms_deg);
    assert!(r.yaw_rms_deg <= 1.5, "yaw {}", r.yaw_rms_deg);
    assert!(r.vel_rms_mps <= 0.1, "vel {}", r.vel_rms_mps);
    assert!(r.vel_vert_rms_mps <= 0.1, "vd {}", r.vel_vert_rms_mps);
    assert!(r.pos_h_rms_m <= 1.0, "hpos {}", r.pos_h_rms_m);
    assert!(
        (0.90..=0.995).contains(&r.within_2sigma_all),
        "consistency {}",
        r.within_2sigma_all
    );
}

#[test]
fn survey_ardupilot_50_hz_meets_the_accuracy_targets() {
    let r = replay_and_score("survey", Flavour::ArduPilot);
    assert!(r.tilt_rms_deg <= 0.3, "tilt {}", r.tilt_rms_deg);
    assert!(r.yaw_rms_deg <= 1.5, "yaw {}", r.yaw_rms_deg);
    assert!(r.vel_rms_mps <= 0.1, "vel {}", r.vel_rms_mps);
    assert!(r.pos_h_rms_m <= 1.0, "hpos {}", r.pos_h_rms_m);
}

#[test]
fn cruise_meets_every_target_in_both_flavours() {
    // The fixed-wing cruise: 15 s static start, 18 m/s with banked turns.
    for flavour in [Flavour::Px4, Flavour::ArduPilot] {
        let r = replay_and_score("cruise", flavour);
        assert!(r.tilt_rms_deg <= 0.3, "{flavour} tilt {}", r.tilt_rms_deg);
        assert!(r.yaw_rms_deg <= 1.5, "{flavour} yaw {}", r.yaw_rms_deg);
        assert!(r.vel_rms_mps <= 0.1, "{flavour} vel {}", r.vel_rms_mps);
        assert!(
            r.vel_vert_rms_mps <= 0.1,
            "{flavour} vd {}",
            r.vel_vert_rms_mps
        );
        assert!(r.pos_h_rms_m <= 1.0, "{flavour} hpos {}", r.pos_h_rms_m);
        assert!(
            (0.90..=0.99).contains(&r.within_2sigma_all),
            "{flavour} consistency {}",
            r.within_2sigma_all
        );
    }
}

#[test]
fn figure8_stays_bounded() {
    // The figure-eight misses the 0.3° tilt target (README: 0.51°); this
    // guards the figures we have so that a regression shows.
    let r = replay_and_score("figure8", Flavour::Px4);
    assert!(r.tilt_rms_deg <= 0.6, "tilt {}", r.tilt_rms_deg);
    assert!(r.vel_rms_mps <= 0.1, "vel {}", r.vel_rms_mps);
    assert!(r.pos_h_rms_m <= 1.0, "hpos {}", r.pos_h_rms_m);
}

#[test]
fn replay_is_deterministic_to_the_byte() {
    let mut sc = Scenario::load("figure8").unwrap();
    sc.duration_s = Some(40.0);
    let rec = recorded(&sc, Flavour::Px4);
    let cfg = Config::embedded_default();
    let a = rec.dir.path().join("a.csv");
    let b = rec.dir.path().join("b.csv");
    run_replay(&rec.tlog, &cfg, false, Some(&a), false).unwrap();
    run_replay(&rec.tlog, &cfg, false, Some(&b), false).unwrap();
    // Over an existing file too (written beside it, then moved into place).
    run_replay(&rec.tlog, &cfg, false, Some(&b), false).unwrap();
    let (a_bytes, b_bytes) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert!(a_bytes.len() > 100_000);
    assert_eq!(a_bytes, b_bytes);
    // A replay that fails leaves the previous CSV as it was, and no partial file.
    let missing = rec.dir.path().join("no-such-flight.tlog");
    let Err(err) = run_replay(&missing, &cfg, false, Some(&b), false) else {
        panic!("a missing tlog must fail the replay");
    };
    assert!(
        format!("{err:#}").contains("no-such-flight.tlog"),
        "{err:#}"
    );
    assert_eq!(std::fs::read(&b).unwrap(), a_bytes);
    let partial = std::fs::read_dir(rec.dir.path())
        .unwrap()
        .filter(|e| {
            e.as_ref()
                .unwrap()
                .file_name()
                .to_string_lossy()
                .ends_with(".partial")
        })
        .count();
    assert_eq!(partial, 0);
}

#[test]
fn every_scripted_fault_gets_the_expected_response() {
    // survey_faults (scenario time): GPS outage 100–130 s, GPS jump 150–155 s, baro spikes
    // 160–170 s, magnetic disturbance 175–185 s, IMU dropout 190–190.5 s,
    // accelerometer clipping 195–200 s, reboot at 205 s, then packet loss,
    // duplication, reordering and delay jitter on the link.
    let sc = Scenario::load("survey_faults").unwrap();
    let rec = recorded(&sc, Flavour::Px4);
    let tlog = &rec.tlog;
    let est = rec.dir.path().join("est.csv");
    let cfg = Config::embedded_default();
    let rep = run_replay(tlog, &cfg, false, Some(&est), false).unwrap();
    println!("{rep}");
    let aid = |name: &str| *rep.aid.iter().find(|a| a.name == name).unwrap();
    // Reboot detected, estimator reset once, and it came back.
    assert_eq!(rep.reboots, 1);
    assert_eq!(rep.resets, 1);
    // Every jump an ODOMETRY consumer sees is counted: the origin set at the
    // first fix, the reset, the origin set again after it.
    assert_eq!(rep.counters.jumps, 3);
    // The GPS jump is rejected by the gate, not fused.
    assert!(aid("gps_pos").rejected >= 10, "{:?}", aid("gps_pos"));
    // Baro spikes are gated out.
    assert!(aid("baro").rejected > 0, "{:?}", aid("baro"));
    // Link duplicates and reordering are absorbed by the reorder buffer.
    assert!(rep.summary.timeline.duplicates.iter().sum::<u64>() > 0);
    // Outage bridged: during the outage (100–130 s of the scenario) the
    // position stays within 5 m and inside 3σ.
    let outage = score_window(&rec, &est, &sc, 100.0, 130.0);
    println!("outage:\n{outage}");
    assert!(outage.pos_h_max_m < 5.0, "{}", outage.pos_h_max_m);
    assert!(
        outage.within_3sigma_pos_h > 0.95,
        "{}",
        outage.within_3sigma_pos_h
    );
    // The glitch window (150–155 s and a second after): the position did
    // not follow the 25 m jump.
    let glitch = score_window(&rec, &est, &sc, 150.0, 156.0);
    assert!(glitch.pos_h_max_m < 3.0, "{}", glitch.pos_h_max_m);
    // Every row is finite.
    let text = std::fs::read_to_string(&est).unwrap();
    assert!(!text.contains("NaN") && !text.contains("inf"));
}

#[test]
fn reanchoring_keeps_the_estimate_continuous_and_accurate() {
    // The cruise flies up to 1.2 km from its start: with the origin moved
    // every 300 m it re-anchors several times (7); lat/lon must not jump, the reset
    // counter must count each move, and the accuracy must match the run that
    // never re-anchors.
    let rec = recorded(&Scenario::load("cruise").unwrap(), Flavour::Px4);
    let score = |reanchor_m: f64, name: &str| {
        let mut cfg = Config::embedded_default();
        cfg.estimator.filter.reanchor_distance_m = reanchor_m;
        let (r, _, est) = rec.replay_and_score(&cfg, name);
        (r, std::fs::read_to_string(est).unwrap())
    };
    let (fixed, _) = score(0.0, "fixed.csv");
    let (moving, csv) = score(300.0, "moving.csv");
    println!("fixed origin:\n{fixed}\nre-anchored:\n{moving}");
    assert!((moving.tilt_rms_deg - fixed.tilt_rms_deg).abs() < 0.05);
    assert!((moving.pos_h_rms_m - fixed.pos_h_rms_m).abs() < 0.1);
    assert!(moving.vel_rms_mps < 0.1, "vel {}", moving.vel_rms_mps);
    // Walk the CSV: lat/lon steps stay below 25 m/s × the sample interval
    // (+1 m), and the reset counter moves at least 3 times.
    let mut lines = csv.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let col = |n: &str| header.iter().position(|h| *h == n).unwrap();
    let (ci_t, ci_lat, ci_lon, ci_rc) = (
        col("time_usec"),
        col("lat_deg"),
        col("lon_deg"),
        col("reset_counter"),
    );
    let mut prev: Option<(f64, f64, f64, String)> = None;
    let mut counter_moves = 0;
    for line in lines {
        let f: Vec<&str> = line.split(',').collect();
        if f[ci_lat].is_empty() {
            continue;
        }
        let t = f[ci_t].parse::<f64>().unwrap() * 1e-6;
        let lat = f[ci_lat].parse::<f64>().unwrap();
        let lon = f[ci_lon].parse::<f64>().unwrap();
        if let Some((pt, plat, plon, prc)) = &prev {
            let dn = (lat - plat).to_radians() * 6.371e6;
            let de = (lon - plon).to_radians() * 6.371e6 * lat.to_radians().cos();
            assert!(
                dn.hypot(de) < 25.0 * (t - pt) + 1.0,
                "position jumped {} m at {t} s",
                dn.hypot(de)
            );
            counter_moves += (*prc != f[ci_rc]) as u32;
        }
        prev = Some((t, lat, lon, f[ci_rc].to_string()));
    }
    assert!(
        counter_moves >= 3,
        "reset counter moved {counter_moves} times"
    );
}

#[test]
fn a_3d_gps_speed_is_detected_and_read_as_such() {
    // PX4 with a DroneCAN GNSS sends |v_NED| in GPS_RAW_INT `vel`. Read as
    // ground speed (MAVLink's definition), the survey's vertical take-off
    // becomes a horizontal velocity along a noise-driven course. The default
    // "auto" must tell it from the climbs and meet the targets; forcing the
    // MAVLink reading must be measurably worse (so the test can fail).
    let mut sc = Scenario::load("survey").unwrap();
    sc.gps.speed_3d = true;
    let rec = recorded(&sc, Flavour::Px4);
    let score = |speed: GpsSpeed, name: &str| {
        let mut cfg = Config::embedded_default();
        cfg.estimator.gps.speed = speed;
        let (r, rep, _) = rec.replay_and_score(&cfg, name);
        println!("gps.speed = {speed:?} ({}):\n{r}", rep.gps_speed);
        (r, rep.gps_speed)
    };
    let (auto, meaning) = score(GpsSpeed::Auto, "auto.csv");
    assert!(meaning.starts_with("3-D speed"), "{meaning}");
    assert!(meaning.contains("detected at"), "{meaning}");
    assert!(auto.vel_rms_mps <= 0.1, "vel {}", auto.vel_rms_mps);
    assert!(auto.pos_h_rms_m <= 1.0, "hpos {}", auto.pos_h_rms_m);
    assert!(auto.tilt_rms_deg <= 0.3, "tilt {}", auto.tilt_rms_deg);
    let (forced, meaning) = score(GpsSpeed::Horizontal, "horizontal.csv");
    assert!(meaning.contains("configured"), "{meaning}");
    assert!(
        forced.vel_rms_mps > 2.0 * auto.vel_rms_mps,
        "vel read as ground speed {} vs auto {}",
        forced.vel_rms_mps,
        auto.vel_rms_mps
    );
}

#[test]
fn the_take_off_ground_effect_on_the_baro_is_absorbed() {
    // The mock's rotor wash: the baro reads 2 m low at the ground, fading
    // out by 1.5 m, while the rotors run (PX4 cubeorange log: 2.1 m). The
    // default's added baro noise near the ground absorbs it: every baro
    // window is fused and the vertical velocity stays right through the
    // take-off and landing. Without it (ground_effect_std_m = 0) the 2 m
    // error is some 5σ of a 25 Hz mean (σ 0.5/√2 m): the baro pulls v_D the
    // wrong way until the gate starts rejecting it (measured: v_D 0.0085
    // with, 0.0113 m/s and 74 rejections without; fused sample by sample,
    // 50 Hz at σ 0.5 m, none is rejected and v_D is 0.021 m/s).
    let mut sc = Scenario::load("survey").unwrap();
    sc.baro.ground_effect_m = 2.0;
    let rec = recorded(&sc, Flavour::Px4);
    let score = |std_m: f64, name: &str| {
        let mut cfg = Config::embedded_default();
        cfg.estimator.baro.ground_effect_std_m = std_m;
        let (r, rep, _) = rec.replay_and_score(&cfg, name);
        let baro = *rep.aid.iter().find(|a| a.name == "baro").unwrap();
        println!(
            "baro.ground_effect_std_m = {std_m}: baro fused {} rejected {}\n{r}",
            baro.fused, baro.rejected
        );
        (r, baro)
    };
    let (on, baro_on) = score(
        Config::embedded_default()
            .estimator
            .baro
            .ground_effect_std_m,
        "on.csv",
    );
    let (off, baro_off) = score(0.0, "off.csv");
    assert!(on.vel_vert_rms_mps <= 0.015, "vd {}", on.vel_vert_rms_mps);
    assert!(on.tilt_rms_deg <= 0.3, "tilt {}", on.tilt_rms_deg);
    assert_eq!(baro_on.rejected, 0, "rotor wash rejected, not absorbed");
    assert!(
        baro_off.rejected > 0,
        "without the added noise nothing was rejected"
    );
    assert!(
        on.vel_vert_rms_mps < 0.85 * off.vel_vert_rms_mps,
        "vd with {} vs without {}",
        on.vel_vert_rms_mps,
        off.vel_vert_rms_mps
    );
}

#[test]
fn a_gps_jump_held_longer_than_reset_after_s_resets_to_gps_and_is_counted() {
    // The survey with its GPS jumping 25 m for 20 s (scenario 100–120 s):
    // rejected by the gate at first, then, after `gps.reset_after_s` (7 s)
    // of rejections, the position is reset to the GPS (counted and shown in
    // the summary); when the jump ends, the same again back to the truth.
    let (sc, rec) = survey_with(Fault::GpsJump {
        start_s: 100.0,
        end_s: 120.0,
        offset_ned_m: [25.0, -10.0, 0.0],
    });
    let cfg = Config::embedded_default();
    let (_, rep, est) = rec.replay_and_score(&cfg, "est.csv");
    println!("{rep}");
    assert!(
        (1..=3).contains(&rep.gps_resets),
        "GPS resets {}",
        rep.gps_resets
    );
    assert!(
        rep.to_string()
            .contains(&format!("GPS resets          {}", rep.gps_resets)),
        "{rep}"
    );
    // Back on the truth 20 s after the jump ended.
    let after = score_window(&rec, &est, &sc, 140.0, 200.0);
    assert!(after.pos_h_max_m < 3.0, "{after}");
}

#[test]
fn a_baro_step_rejected_for_reset_after_s_resets_the_baro_bias_and_is_counted() {
    // The survey's baro reading 4 m high from scenario 100 s on (a pressure
    // step): beyond the gate of a 25 Hz mean, so rejected; after
    // `baro.reset_after_s` (7 s) the bias is reset so that the baro agrees
    // with the GPS height (counted, in the summary). Without the reset the
    // bias random walk keeps the gate shut for minutes and the vertical
    // channel runs on GPS height alone (measured: v_D 0.009 with, 0.033 m/s
    // without; vpos 0.75 / 1.14 m).
    let (_, rec) = survey_with(Fault::BaroStep {
        start_s: 100.0,
        end_s: 1000.0,
        offset_m: 4.0,
    });
    let cfg = Config::embedded_default();
    let (with, rep, _) = rec.replay_and_score(&cfg, "with.csv");
    println!("{rep}\n{with}");
    assert_eq!(rep.baro_resets, 1, "{rep}");
    assert!(rep.to_string().contains("baro resets         1"), "{rep}");
    assert!(with.vel_vert_rms_mps <= 0.015, "{with}");
    let mut never = Config::embedded_default();
    never.estimator.baro.reset_after_s = 600.0;
    let (without, rep, _) = rec.replay_and_score(&never, "without.csv");
    println!("without the reset:\n{without}");
    assert_eq!(rep.baro_resets, 0);
    assert!(
        with.vel_vert_rms_mps < 0.5 * without.vel_vert_rms_mps,
        "v_D with {} vs without {}",
        with.vel_vert_rms_mps,
        without.vel_vert_rms_mps
    );
}

#[test]
fn without_gps_the_loose_inclinometer_stays_out_of_banked_turns() {
    // The cruise flown with GPS off (dead reckoning throughout): its turns
    // pass the |f| ≈ g and rate tests, so the inclinometer used to be
    // offered the apparent vertical of a banked turn (83 gate rejections,
    // tilt 0.88°); vetoed by the estimated horizontal specific force, none
    // reaches the gate (tilt 0.75°; with the veto blocking every in-flight
    // update, 0.84°). Since the baro holds the height without GPS (its bias
    // is 0 ± the random walk relative to its own first reading, not ± 5 m),
    // 0.50°.
    let rec = recorded(&Scenario::load("cruise").unwrap(), Flavour::Px4);
    let mut cfg = Config::embedded_default();
    cfg.estimator.gps.enabled = false;
    let (r, rep, _) = rec.replay_and_score(&cfg, "est.csv");
    println!("{rep}\n{r}");
    let aid = |name: &str| *rep.aid.iter().find(|a| a.name == name).unwrap();
    let (tilt, zero_rate) = (aid("tilt"), aid("zero_rate"));
    // At rest the tilt and zero-rate updates go together; the rest of the
    // tilt updates are the dead-reckoning inclinometer's, in flight (148
    // here): the veto must not block it everywhere.
    assert!(tilt.fused > zero_rate.fused + 75, "{tilt:?} {zero_rate:?}");
    assert!(tilt.rejected <= 5, "{tilt:?}");
    assert!(r.tilt_rms_deg < 0.65, "tilt {}", r.tilt_rms_deg);
}

/// `replay --summary-json`: the mock survey's summary names the preset and
/// the autopilot, and its rest seconds stay within the 51 s the survey
/// spends on the ground (the live-path issue's bound).
#[test]
fn the_json_summary_of_the_survey_says_preset_autopilot_and_rest() {
    let rec = recorded(&Scenario::load("survey").unwrap(), Flavour::Px4);
    let json = rec.dir.path().join("summary.json");
    let out = std::process::Command::new(env!("CARGO_BIN_EXE_mavnav"))
        .args(["--config", "px4", "replay"])
        .arg(&rec.tlog)
        .arg("--summary-json")
        .arg(&json)
        .output()
        .unwrap();
    assert!(
        out.status.success(),
        "{}",
        String::from_utf8_lossy(&out.stderr)
    );
    let v: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(&json).unwrap()).unwrap();
    assert_eq!(v["command"], "replay");
    assert_eq!(v["preset"], "px4");
    assert_eq!(v["autopilot"], "PX4");
    let rest = v["rest_s"].as_f64().unwrap();
    assert!((40.0..=51.0).contains(&rest), "rest {rest} s");
    assert!((v["imu_rate_hz"].as_f64().unwrap() - 200.0).abs() < 5.0);
    assert!(v["aid"]["gps_pos"]["fused"].as_u64().unwrap() > 100);
    assert_eq!(v["estimator_resets"], 0);
    assert!(v["gps_latency_ms"].is_number());
}
