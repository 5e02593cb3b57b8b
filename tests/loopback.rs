//! Whole flows over real UDP sockets on loopback, faster than real time:
//! the mock autopilot (`mavnav-sitl`, its own physics and sensor models)
//! against `mavnav run`'s live loop, in both flavours, and with faults.

use mavnav::config::Config;
use mavnav::demo::run_demo;
use mavnav::output::options::OutputMode;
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
    // Gaps are measured in simulated time: at 12× a 17 ms scheduling hiccup
    // of a loaded 2-core CI machine is a 200 ms gap, so allow some (a real
    // stall of our sender, one per few seconds, would give dozens).
    assert!(e.px4.gaps_over_limit <= 20, "{:?}", e.px4);
    // Scored live by the mock on every estimate, aligning included.
    assert!(e.tilt_deg.rms() < 0.5, "tilt {}", e.tilt_deg.rms());
    assert!(e.yaw_deg.rms() < 2.0, "yaw {}", e.yaw_deg.rms());
    assert!(e.vel_mps.rms() < 0.1, "vel {}", e.vel_mps.rms());
    assert!(r.report.timesync_answers > 100);
    // PX4 streams its own ODOMETRY (MAV_ODOM_LP off): not taken for an echo of ours.
    assert_eq!(r.report.odometry_echoes, 0);
    assert_eq!(
        r.report.fusion.fusion,
        mavnav::live::autopilot_fusion::Fusion::Unknown,
        "{}",
        r.report.fusion
    );
    assert!(r.report.fusion.why.contains("no ODOMETRY echo"));
}

/// The px4 preset guesses PX4's default EKF2_GPS_DELAY (110 ms); this PX4
/// (like its SIH simulator) has a receiver with no latency and says so in
/// its parameters. mavnav reads them and uses 0 ms; a config file that sets
/// `gps.delay_ms` would be kept.
#[test]
fn px4_parameters_replace_the_presets_gps_delay() {
    let mut sc = Scenario::load("survey").unwrap();
    sc.gps.latency_ms = 0.0;
    sc.duration_s = Some(60.0);
    let cfg = Config::load(Some(std::path::Path::new("px4"))).unwrap();
    assert_eq!(cfg.estimator.gps.delay_ms, 110.0);
    let r = runtime()
        .block_on(run_demo(&cfg, &sc, Flavour::Px4, 10.0, None, false))
        .unwrap();
    println!("{}\n{}", r.score, r.report);
    assert!(r.score.autopilot.params_answered >= 3, "{}", r.score);
    assert_eq!(r.report.gps_delay_from, Some("EKF2_GPS_DELAY"));
    assert_eq!(r.report.gps_delay_ms, 0.0);
    assert_eq!(r.report.imu_integ_rate_hz, Some(sc.imu.rate_hz));
    assert_eq!(r.report.ev_delay_ms, Some(0.0));
    assert!(
        r.report
            .to_string()
            .contains("GPS latency 0 ms (the autopilot's EKF2_GPS_DELAY)")
    );
    let e = &r.score.estimates;
    assert!(e.vel_mps.rms() < 0.1, "vel {}", e.vel_mps.rms());
}

/// A 250 Hz IMU asked for at 200 Hz: a stream scheduler that sends on the
/// sensor's ticks (PX4's SITL, and the mock) grants 125 Hz. mavnav sees the
/// rate that comes, knows PX4's IMU_INTEG_RATE, and asks for that instead.
#[test]
fn px4_imu_asked_again_at_its_integration_rate() {
    let mut sc = Scenario::load("survey").unwrap();
    sc.imu.rate_hz = 250.0;
    sc.duration_s = Some(70.0);
    let cfg = Config::embedded_default();
    assert_eq!(cfg.output.imu_rate_hz, 200.0);
    let r = runtime()
        .block_on(run_demo(&cfg, &sc, Flavour::Px4, 5.0, None, false))
        .unwrap();
    println!("{}\n{}", r.score, r.report);
    assert_eq!(r.report.imu_integ_rate_hz, Some(250.0));
    assert_eq!(r.report.asked_hz[0], 250.0, "{}", r.report);
    let got = r.report.recent_imu_rate_hz().unwrap();
    assert!((got - 250.0).abs() < 5.0, "IMU {got} Hz at the end");
}

/// PX4's HIGHRES_IMU lacks EKF2's bias estimates, which wander as EKF2
/// learns (the mock subtracts a wander of ±0.2 m/s², ±2 mrad/s, ±0.02 G).
/// mavnav asks for SCALED_IMU too and adds the difference back: its
/// estimate is that of the sensor's IMU, not of one whose bias moves.
#[test]
fn px4_highres_imu_gets_ekf2s_bias_back() {
    let mut sc = Scenario::load("survey").unwrap();
    sc.px4_ekf2_bias_wander = true;
    sc.duration_s = Some(150.0);
    let run = |restore: bool| {
        let mut cfg = Config::embedded_default();
        cfg.decode.restore_px4_bias = restore;
        cfg.decode.restore_px4_mag_bias = restore;
        let r = runtime()
            .block_on(run_demo(&cfg, &sc, Flavour::Px4, 10.0, None, false))
            .unwrap();
        println!("restore {restore}:\n{}\n{}", r.score, r.report);
        r
    };
    let (on, off) = (run(true), run(false));
    let (e_on, e_off) = (&on.score.estimates, &off.score.estimates);
    assert!(
        on.score
            .autopilot
            .sent_by_name
            .get("SCALED_IMU")
            .copied()
            .unwrap_or(0)
            > 3000
    );
    assert!(e_on.tilt_deg.rms() < 0.5, "tilt {}", e_on.tilt_deg.rms());
    assert!(e_on.vel_mps.rms() < 0.1, "vel {}", e_on.vel_mps.rms());
    // Without: the wander is in the estimate.
    assert!(
        e_off.tilt_deg.rms() > 1.5 * e_on.tilt_deg.rms()
            || e_off.yaw_deg.rms() > 1.5 * e_on.yaw_deg.rms(),
        "tilt {} / {}, yaw {} / {}",
        e_off.tilt_deg.rms(),
        e_on.tilt_deg.rms(),
        e_off.yaw_deg.rms(),
        e_on.yaw_deg.rms()
    );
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
    assert!(e.ardupilot.gaps_over_limit <= 20, "{:?}", e.ardupilot);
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
fn px4_timesync_converges_on_our_boot_clock_answers_with_a_slow_autopilot_clock() {
    // PX4's offset filter needs 500 exchanges with RTT < 10 ms (in simulated
    // time here), so run near real time and ask for TIMESYNC at 50 Hz. The
    // mock's clock runs at 0.9 × wall time, as PX4's SITL does on a loaded
    // machine (2–7 % slow): a mapping that took the two clocks to run at
    // one rate would be off by 10 % of its window (hundreds of ms).
    let mut sc = Scenario::load("survey").unwrap();
    sc.duration_s = Some(15.0);
    let mut cfg = Config::embedded_default();
    cfg.output.timesync_rate_hz = 50.0;
    let r = runtime()
        .block_on(run_demo(&cfg, &sc, Flavour::Px4, 0.9, None, false))
        .unwrap();
    println!("{}\n{}", r.score, r.report);
    let rate = r.report.clock_rate.expect("a fitted clock rate");
    assert!((rate - 0.9).abs() < 0.01, "clock rate {rate}");
    // The latency is measured on the autopilot's clock: the reorder wait
    // and the transport, not the clocks' drift.
    let p99 = r.report.latency.quantile_ms(0.99).unwrap();
    assert!(p99 < 60.0, "latency p99 {p99} ms");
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

/// One figure-eight flight (the nose follows the path, so the heading sweeps
/// through ±180°) with both sides recording what each ODOMETRY claimed.
fn figure8(flavour: Flavour) -> mavnav::demo::DemoResult {
    let mut sc = Scenario::load("figure8").unwrap();
    // PX4 MAV_ODOM_LP = 1: it streams back the ODOMETRY it received.
    sc.px4_odom_loopback = true;
    // Static start, climb, accelerate, then two full turns (one each way).
    sc.duration_s = Some(80.0);
    let cfg = Config::embedded_default();
    let opts = mavnav::demo::DemoOptions {
        speed: 10.0,
        record_covariance: true,
        ..Default::default()
    };
    let r = runtime()
        .block_on(mavnav::demo::run_demo_with(&cfg, &sc, flavour, &opts))
        .unwrap();
    println!("{}\n{}", r.score, r.report);
    r
}

/// The mock reads the velocity as `child_frame_id` says (BODY_FRD) and
/// rotates it by the received `q`: it must match the true NED velocity
/// while the vehicle turns, and the same numbers taken as NED must not.
fn assert_body_frame_velocity(r: &mavnav::demo::DemoResult, frame_id: &str) {
    let f = &r.score.estimates.frame_check;
    assert!(f.n > 500, "{} checked samples", f.n);
    assert!(
        f.yaw_range_deg.0 < -135.0 && f.yaw_range_deg.1 > 135.0,
        "heading swept {:?}",
        f.yaw_range_deg
    );
    assert_eq!(f.frame_ids.keys().collect::<Vec<_>>(), vec![frame_id]);
    assert!(
        f.rotated_err_mps.rms() < 0.15,
        "rotated by q: {} m/s",
        f.rotated_err_mps.rms()
    );
    assert!(
        f.unrotated_err_mps.rms() > 3.0,
        "unrotated: {} m/s",
        f.unrotated_err_mps.rms()
    );
}

/// The covariance diagonal that arrived is the filter's `P` (its reported
/// standard deviations at the same `time_usec`, squared, to f32 precision),
/// and the mock's truth errors mostly lie inside 3σ of it.
fn assert_covariance_is_the_filters(r: &mavnav::demo::DemoResult) {
    let sent: std::collections::BTreeMap<u64, &mavnav::live::SentRecord> =
        r.report.sent_log.iter().map(|s| (s.time_us, s)).collect();
    let got = &r.score.estimates.covariance_log;
    // 30 Hz asked; on a 50 Hz IMU (ArduPilot) that is every other sample, 25 Hz.
    assert!(got.len() > 1500, "{} ODOMETRY recorded", got.len());
    let close = |a: f32, b: f64| ((a as f64) - b).abs() <= 2e-6 * b.abs() + 1e-12;
    let mut matched = 0;
    for c in got {
        let Some(s) = sent.get(&c.time_usec) else {
            continue;
        };
        matched += 1;
        for k in 0..3 {
            assert!(
                close(c.pose_diag[k], s.pos_std_ned_m[k].powi(2)),
                "pos {k} at {}: {} vs {}",
                c.time_usec,
                c.pose_diag[k],
                s.pos_std_ned_m[k].powi(2)
            );
            assert!(
                close(c.pose_diag[3 + k], s.att_std_rpy_rad[k].powi(2)),
                "att {k} at {}: {} vs {}",
                c.time_usec,
                c.pose_diag[3 + k],
                s.att_std_rpy_rad[k].powi(2)
            );
        }
        // Velocity goes in body axes: its trace is the NED one.
        let trace: f64 = c.vel_diag.iter().map(|v| *v as f64).sum();
        let ned: f64 = s.vel_std_ned_mps.iter().map(|v| v * v).sum();
        assert!(
            (trace - ned).abs() <= 1e-5 * ned,
            "velocity trace at {}: {trace} vs {ned}",
            c.time_usec
        );
    }
    assert!(
        matched * 100 >= got.len() * 99,
        "{matched} of {} matched a sent estimate",
        got.len()
    );
    // Truth errors against the claimed σ. Measured (figure-eight, 10×):
    // PX4 ≥ 97% within 3σ on every axis but roll (87–92%: overconfident in
    // the turn reversals); ArduPilot (50 Hz IMU) ≥ 90% but body vy (65%: in
    // the turns its velocity fits the truth 10–20 ms later than time_usec).
    // A σ ten times too small would put ~25% inside: the bounds catch that.
    let k = &r.score.estimates.consistency;
    assert!(k.n > 1500, "{} scored", k.n);
    let all: u64 = k.within_3_sigma.iter().sum();
    assert!(
        all as f64 > 0.9 * 6.0 * k.n as f64,
        "{:.1}% within 3σ over all axes",
        100.0 * all as f64 / (6.0 * k.n as f64)
    );
    for (i, name) in ["vx", "vy", "vz", "roll", "pitch", "yaw"]
        .iter()
        .enumerate()
    {
        let frac = k.fraction_within_3_sigma(i);
        assert!(frac > 0.6, "{name}: {:.1}% within 3σ", 100.0 * frac);
        assert!(k.mean_z2(i) < 10.0, "{name}: mean z² {}", k.mean_z2(i));
    }
}

#[test]
fn px4_figure8_frames_and_covariance_over_the_wire() {
    let r = figure8(Flavour::Px4);
    assert_body_frame_velocity(&r, "MAV_FRAME_LOCAL_NED");
    assert_covariance_is_the_filters(&r);
    // PX4 names no fused sources over MAVLink: the honest answer is
    // "unknown", with the loopback echo and ESTIMATOR_STATUS as evidence.
    let f = &r.report.fusion;
    assert_eq!(
        f.fusion,
        mavnav::live::autopilot_fusion::Fusion::Unknown,
        "{f}"
    );
    assert!(f.why.contains("echo of ours"), "{f}");
    assert!(f.why.contains("horizontal aiding active"), "{f}");
    assert!(
        r.report.odometry_echoes > 1000,
        "{}",
        r.report.odometry_echoes
    );
}

/// ArduPilot's `LOCAL_FRD` here carries the same north-aligned axes as
/// `LOCAL_NED` (AP_VisualOdom reads them as NED; see `output::odometry`), so
/// the same rotation by `q` must give the true NED velocity.
#[test]
fn ardupilot_figure8_frames_and_covariance_over_the_wire() {
    let r = figure8(Flavour::ArduPilot);
    assert_body_frame_velocity(&r, "MAV_FRAME_LOCAL_FRD");
    assert_covariance_is_the_filters(&r);
    // EKF3 announced it; EKF_STATUS_REPORT (ardupilotmega, decoded raw) arrived at 1 Hz.
    let f = &r.report.fusion;
    assert_eq!(f.fusion, mavnav::live::autopilot_fusion::Fusion::Yes, "{f}");
    assert!(f.why.contains("is using external nav data"), "{f}");
    assert!(
        r.report.ekf_status_reports >= 70,
        "{}",
        r.report.ekf_status_reports
    );
}

/// ArduPilot loses GPS and gets nothing it can use from us (attitude-only
/// output has no position or velocity): its EKF_STATUS_REPORT shows
/// constant-position mode while we send valid estimates, so "no".
#[test]
fn ardupilot_without_usable_estimates_reports_fusion_no() {
    let mut sc = Scenario::load("survey").unwrap();
    sc.duration_s = Some(60.0);
    sc.faults = vec![mavnav_sitl::faults::Fault::GpsOutage {
        start_s: 30.0,
        end_s: 60.0,
    }];
    let mut cfg = Config::embedded_default();
    cfg.output.mode = OutputMode::Attitude;
    let r = runtime()
        .block_on(run_demo(&cfg, &sc, Flavour::ArduPilot, 10.0, None, false))
        .unwrap();
    println!("{}\n{}", r.score, r.report);
    let f = &r.report.fusion;
    assert_eq!(f.fusion, mavnav::live::autopilot_fusion::Fusion::No, "{f}");
    assert!(f.why.contains("EKF_STATUS_REPORT"), "{f}");
}

/// `run --record`: every frame mavnav received, as a tlog that `replay`
/// reads back — the same IMU samples, and an estimate that navigates. With
/// the ArduPilot flavour and `imu_source = "auto"`, mavnav asks for
/// HIGHRES_IMU (float, µs stamps) rather than the integer SCALED_IMU.
#[test]
fn a_live_run_records_what_it_received_and_the_recording_replays() {
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("live.tlog");
    let mut sc = Scenario::load("hover").unwrap();
    sc.duration_s = Some(40.0);
    let cfg = Config::load(Some(std::path::Path::new("ardupilot"))).unwrap();
    let opts = mavnav::demo::DemoOptions {
        speed: 10.0,
        record: Some(tlog.clone()),
        ..Default::default()
    };
    let r = runtime()
        .block_on(mavnav::demo::run_demo_with(
            &cfg,
            &sc,
            Flavour::ArduPilot,
            &opts,
        ))
        .unwrap();
    println!("{}", r.report);
    let live_imu = r.report.samples[mavnav::sample::SensorKind::Imu.index()];
    assert!(live_imu > 1500, "{live_imu} IMU samples live (50 Hz)");
    let rep = mavnav::replay::run_replay(&tlog, &cfg, false, None, false).unwrap();
    let s = &rep.summary;
    println!("{s}");
    assert_eq!(
        s.decode.imu_source,
        Some("HIGHRES_IMU"),
        "the IMU stream asked for"
    );
    let replay_imu = s.samples(mavnav::sample::SensorKind::Imu);
    // The live run stops with the reorder window's last samples unreleased
    // (30 ms: one or two at 50 Hz); the replay releases them at the end.
    assert!(
        (live_imu..=live_imu + 3).contains(&replay_imu),
        "the recording holds every IMU sample: {replay_imu} replayed, {live_imu} live"
    );
    assert_eq!(s.frames.crc_failures, 0);
    assert!(rep.first_navigating_us.is_some(), "the replay navigates");
}
