//! Rest only on the ground: a calm hover with no vibration is, to the IMU,
//! what rest looks like; no zero-velocity, zero-rate or tilt update may fall
//! between lift-off and touchdown, whether the autopilot says it flies
//! (EXTENDED_SYS_STATE, HEARTBEAT armed) or says nothing.

use mavnav::config::Config;
use mavnav::estimator::Estimator;
use mavnav::pipeline::{Event, replay_file};
use mavnav::replay::run_replay;
use mavnav_sitl::trajectory::Trajectory;
use mavnav_sitl::vehicle_state::AutopilotState;
use mavnav_sitl::{Flavour, Scenario, ScoreOptions, record, score_csv_with};

/// What the filter took as rest over a recorded flight.
struct RestSeen {
    /// Rest samples between lift-off and touchdown, more than `slack_s`
    /// from either (boot µs of the first).
    in_flight: usize,
    first_in_flight_us: Option<u64>,
    /// Rest samples before lift-off and after touchdown.
    on_ground_before: usize,
    on_ground_after: usize,
    rest_s: f64,
}

/// `slack_s`: without the land detector, the first moments of a lift-off
/// are rest to every test the filter has (the 0.5 s rest window's mean has
/// not yet seen the acceleration ramp up from zero: measured 0.34 s on the
/// hover's ArduPilot flight, at 0.04 m/s, and 0.6 s on the survey's gentler
/// take-off, at ≈ 0.2 m/s).
fn rest_over(sc: &Scenario, flavour: Flavour, slack_s: f64) -> RestSeen {
    let dir = tempfile::tempdir().unwrap();
    let (tlog, truth) = (dir.path().join("f.tlog"), dir.path().join("t.csv"));
    record(sc, flavour, &tlog, &truth).unwrap();
    let tr = Trajectory::new(sc).unwrap();
    let up = sc.boot_time_us(tr.liftoff_s.unwrap());
    let down = sc.boot_time_us(tr.touchdown_s.unwrap());
    let slack_us = (slack_s * 1e6) as u64;
    let cfg = Config::embedded_default();
    let mut est = Estimator::new(&cfg.estimator_options());
    let mut seen = RestSeen {
        in_flight: 0,
        first_in_flight_us: None,
        on_ground_before: 0,
        on_ground_after: 0,
        rest_s: 0.0,
    };
    replay_file(&tlog, &cfg, false, |ev| {
        if let Event::Sample(s) = ev
            && let Some(e) = est.process(s)
            && e.at_rest
        {
            // The window that ends at the lift-off instant is still rest.
            if e.time_us <= up {
                seen.on_ground_before += 1;
            } else if e.time_us >= down {
                seen.on_ground_after += 1;
            } else if e.time_us > up + slack_us && e.time_us + slack_us < down {
                seen.in_flight += 1;
                seen.first_in_flight_us.get_or_insert(e.time_us);
            }
        }
    })
    .unwrap();
    seen.rest_s = est.counters.rest_s();
    seen
}

#[test]
fn a_calm_hover_gets_no_rest_update_with_or_without_the_autopilots_state() {
    let base = Scenario::load("hover").unwrap();
    // The recorded ArduPilot stream has no EXTENDED_SYS_STATE (ArduCopter
    // sends it only when asked, as `run` does): its armed flag only.
    for (state, flavour, land_detector) in [
        (AutopilotState::Full, Flavour::Px4, true),
        (AutopilotState::Full, Flavour::ArduPilot, false),
        (AutopilotState::Armed, Flavour::Px4, false),
        (AutopilotState::None, Flavour::Px4, false),
        (AutopilotState::None, Flavour::ArduPilot, false),
    ] {
        let mut sc = base.clone();
        sc.autopilot_state = state;
        let r = rest_over(&sc, flavour, if land_detector { 0.0 } else { 1.0 });
        let what = format!("{state:?} {flavour}");
        assert_eq!(
            r.in_flight, 0,
            "{what}: rest in flight from {:?} µs",
            r.first_in_flight_us
        );
        // Rest is still found on the ground, before and after.
        let imu_hz = sc.imu_rate_hz(flavour);
        assert!(
            r.on_ground_before as f64 > 15.0 * imu_hz,
            "{what}: {} rest samples before lift-off",
            r.on_ground_before
        );
        assert!(
            r.on_ground_after as f64 > 10.0 * imu_hz,
            "{what}: {} rest samples after touchdown",
            r.on_ground_after
        );
        // 40 s on the ground in all.
        assert!(r.rest_s <= 40.5, "{what}: rest {:.1} s", r.rest_s);
    }
}

#[test]
fn the_survey_is_at_rest_no_longer_than_it_is_on_the_ground() {
    // 20 s before the take-off and 30 s after the landing: 50.5 s of
    // boot time between the samples of those spans.
    for flavour in [Flavour::Px4, Flavour::ArduPilot] {
        let slack_s = if flavour == Flavour::Px4 { 0.0 } else { 1.0 };
        let r = rest_over(&Scenario::load("survey").unwrap(), flavour, slack_s);
        assert_eq!(
            r.in_flight, 0,
            "{flavour}: rest in flight from {:?} µs",
            r.first_in_flight_us
        );
        assert!(r.rest_s <= 51.0, "{flavour}: rest {:.1} s", r.rest_s);
        assert!(r.rest_s >= 40.0, "{flavour}: rest {:.1} s", r.rest_s);
    }
}

#[test]
fn the_hover_holds_its_position_without_rest() {
    // Without the zero-velocity updates the hover is GPS/baro-inertial
    // navigation: its drift out and back is followed.
    let sc = Scenario::load("hover").unwrap();
    let dir = tempfile::tempdir().unwrap();
    let (tlog, truth, est) = (
        dir.path().join("f.tlog"),
        dir.path().join("t.csv"),
        dir.path().join("e.csv"),
    );
    record(&sc, Flavour::Px4, &tlog, &truth).unwrap();
    let rep = run_replay(&tlog, &Config::embedded_default(), false, Some(&est), false).unwrap();
    println!("{rep}");
    assert_eq!(rep.gps_resets, 0);
    let r = score_csv_with(&est, &truth, &ScoreOptions::default()).unwrap();
    println!("{r}");
    assert!(r.vel_rms_mps <= 0.1, "vel {}", r.vel_rms_mps);
    assert!(r.pos_h_rms_m <= 1.0, "hpos {}", r.pos_h_rms_m);
    // A vertical flight never separates a horizontal accelerometer bias
    // from a tilt (README): the tilt error is the mock's draw, ≈ b_a / g.
    assert!(r.tilt_rms_deg <= 1.0, "tilt {}", r.tilt_rms_deg);
}

#[test]
fn a_flight_that_starts_in_the_air_never_rests() {
    // The air start: in the air from the first sample; the ArduPilot stream
    // has only the armed flag, so it is the air start itself that says so.
    let sc = Scenario::load("air_start").unwrap();
    for flavour in [Flavour::Px4, Flavour::ArduPilot] {
        let dir = tempfile::tempdir().unwrap();
        let (tlog, truth) = (dir.path().join("f.tlog"), dir.path().join("t.csv"));
        record(&sc, flavour, &tlog, &truth).unwrap();
        let rep = run_replay(&tlog, &Config::embedded_default(), false, None, false).unwrap();
        assert_eq!(rep.counters.rest_us, 0, "{flavour}: {rep}");
    }
}
