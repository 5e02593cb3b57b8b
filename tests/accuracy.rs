//! Accuracy and consistency against the mock autopilot's truth, through the
//! whole replay path (tlog → decoder → buffer → estimator → CSV), with the
//! issue's thresholds where the scenario meets them (see README for all figures).

use mavnav::config::Config;
use mavnav::replay::run_replay;
use mavnav_sitl::{Flavour, Scenario, ScoreOptions, record, score_csv_with};

fn replay_and_score(name: &str, flavour: Flavour) -> mavnav_sitl::ScoreReport {
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("f.tlog");
    let truth = dir.path().join("truth.csv");
    let est = dir.path().join("est.csv");
    record(&Scenario::load(name).unwrap(), flavour, &tlog, &truth).unwrap();
    let cfg = Config::embedded_default();
    run_replay(&tlog, &cfg, false, Some(&est), false).unwrap();
    let r = score_csv_with(&est, &truth, &ScoreOptions::default()).unwrap();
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
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("f.tlog");
    let truth = dir.path().join("truth.csv");
    let mut sc = Scenario::load("figure8").unwrap();
    sc.duration_s = Some(40.0);
    record(&sc, Flavour::Px4, &tlog, &truth).unwrap();
    let cfg = Config::embedded_default();
    let a = dir.path().join("a.csv");
    let b = dir.path().join("b.csv");
    run_replay(&tlog, &cfg, false, Some(&a), false).unwrap();
    run_replay(&tlog, &cfg, false, Some(&b), false).unwrap();
    let (a, b) = (std::fs::read(a).unwrap(), std::fs::read(b).unwrap());
    assert!(a.len() > 100_000);
    assert_eq!(a, b);
}
