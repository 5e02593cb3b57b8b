//! Whole flows over real UDP sockets on loopback, faster than real time:
//! the mock autopilot (`mavnav-sitl`, its own physics and sensor models)
//! against `mavnav run`'s live loop, in both flavours, and with faults.

use mavnav::config::Config;
use mavnav::demo::run_demo;
use mavnav_sitl::{Flavour, Scenario};

fn runtime() -> tokio::runtime::Runtime {
    tokio::runtime::Builder::new_multi_thread()
        .worker_threads(2)
        .enable_all()
        .build()
        .unwrap()
}

#[test]
fn px4_flavour_full_survey_is_accepted_by_px4_rules_and_accurate() {
    let sc = Scenario::load("survey").unwrap();
    let cfg = Config::embedded_default();
    let r = runtime()
        .block_on(run_demo(&cfg, &sc, Flavour::Px4, 10.0, None, false))
        .unwrap();
    let e = &r.score.estimates;
    println!("{}\n{}", r.score, r.report);
    assert!(e.odometry > 8000, "{} ODOMETRY", e.odometry);
    assert!(e.rate_hz > 25.0, "rate {}", e.rate_hz);
    assert_eq!(r.report.acks_accepted, r.report.stream_requests);
    assert!(r.report.stream_requests >= 3);
    // Every rejection is the quality −1 we send while aligning.
    let rejected: u64 = e.px4.rejected.values().sum();
    assert!(e.px4.accepted > 7000, "{:?}", e.px4);
    assert_eq!(
        rejected,
        *e.px4
            .rejected
            .get("quality_below_ekf2_ev_qmin")
            .unwrap_or(&0)
    );
    // Gaps are measured in simulated time: a scheduling hiccup of the test
    // machine is multiplied by the speed-up, so allow a couple.
    assert!(e.px4.gaps_over_limit <= 5, "{:?}", e.px4);
    // Scored live by the mock on every estimate, aligning included.
    assert!(e.tilt_deg.rms() < 0.5, "tilt {}", e.tilt_deg.rms());
    assert!(e.yaw_deg.rms() < 2.0, "yaw {}", e.yaw_deg.rms());
    assert!(e.vel_mps.rms() < 0.1, "vel {}", e.vel_mps.rms());
    assert!(r.report.timesync_answers > 100);
}

#[test]
fn ardupilot_flavour_full_survey_at_50_hz_is_accepted_by_ardupilot_rules() {
    let sc = Scenario::load("survey").unwrap();
    let cfg = Config::embedded_default();
    let r = runtime()
        .block_on(run_demo(&cfg, &sc, Flavour::ArduPilot, 10.0, None, false))
        .unwrap();
    let e = &r.score.estimates;
    println!("{}\n{}", r.score, r.report);
    assert_eq!(
        r.report.autopilot,
        Some(mavnav::output::odometry::FramePreset::ArduPilot)
    );
    assert!(e.ardupilot.accepted > 7000, "{:?}", e.ardupilot);
    assert!(e.ardupilot.gaps_over_limit <= 5, "{:?}", e.ardupilot);
    assert!(
        r.report.samples[0] > 3000,
        "IMU samples {}",
        r.report.samples[0]
    );
    assert!(e.tilt_deg.rms() < 0.5, "tilt {}", e.tilt_deg.rms());
    assert!(e.vel_mps.rms() < 0.1, "vel {}", e.vel_mps.rms());
}

#[test]
fn faults_are_survived_reboot_resets_and_the_estimate_stays_finite() {
    let sc = Scenario::load("survey_faults").unwrap();
    let cfg = Config::embedded_default();
    let r = runtime()
        .block_on(run_demo(&cfg, &sc, Flavour::Px4, 30.0, None, false))
        .unwrap();
    println!("{}\n{}", r.score, r.report);
    assert!(r.report.reboots >= 1, "reboot detected");
    assert!(r.report.resets >= 1, "estimator reset");
    assert!(r.score.estimates.reset_counter_changes >= 2);
    // Streams re-requested after the reboot.
    assert!(
        r.report.stream_requests >= 8,
        "{}",
        r.report.stream_requests
    );
    let last = r.report.last_estimate.expect("estimates after the faults");
    assert!(last.q_nb.coords.iter().all(|v| v.is_finite()));
    assert!(last.vel_ned_mps.iter().all(|v| v.is_finite()));
    // The GPS jump (150–155 s) is rejected by the gate, not followed.
    let gps = r.report.aid.iter().find(|a| a.name == "gps_pos").unwrap();
    assert!(gps.rejected >= 10, "{gps:?}");
    // The 30 s outage is bridged: dead reckoning, then GPS taken back inside
    // the gate. The one reset to GPS allowed is the restart after the reboot
    // (a new estimator whose first fixes are far from its air start).
    assert!(r.report.modes_seen[mavnav::estimator::NavMode::DeadReckoning as usize]);
    assert!(r.report.gps_resets <= 1, "{}", r.report.gps_resets);
    // Lost, duplicated and reordered packets: counted by the mock, absorbed here.
    assert!(r.score.link.lost > 0 && r.score.link.duplicated > 0 && r.score.link.reordered > 0);
    // No estimate stamped on the old boot clock reaches the rebooted
    // autopilot (PX4 would then drop every newer-but-smaller stamp).
    let not_increasing = *r
        .score
        .estimates
        .px4
        .rejected
        .get("time_usec_not_increasing")
        .unwrap_or(&0);
    assert!(
        not_increasing < 50,
        "{not_increasing} PX4 rejections for non-increasing time_usec"
    );
    // After all that, the estimate is still good.
    assert!(
        r.score.estimates.vel_mps.rms() < 1.0,
        "vel {}",
        r.score.estimates.vel_mps.rms()
    );
}

#[test]
fn px4_timesync_converges_on_our_boot_clock_answers() {
    // PX4's offset filter needs 500 exchanges with RTT < 10 ms (in simulated
    // time here), so run near real time and ask for TIMESYNC at 50 Hz.
    let mut sc = Scenario::load("survey").unwrap();
    sc.duration_s = Some(16.0);
    let mut cfg = Config::embedded_default();
    cfg.output.timesync_rate_hz = 50.0;
    let r = runtime()
        .block_on(run_demo(&cfg, &sc, Flavour::Px4, 1.25, None, false))
        .unwrap();
    println!("{}\n{}", r.score, r.report);
    assert!(
        r.report.timesync_answers >= 500,
        "{}",
        r.report.timesync_answers
    );
    assert!(
        r.score.timesync_converged,
        "accepted {}",
        r.score.timesync_accepted
    );
    // We answer on the autopilot's own boot clock: the offset is the
    // transport delay, not the companion's clock.
    assert!(
        r.score.timesync_offset_us.abs() < 5_000,
        "offset {} µs",
        r.score.timesync_offset_us
    );
}
