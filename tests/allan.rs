//! `mavnav allan` end to end on samples: synthetic static IMU records with
//! known white noise, bias instability and rate random walk must come back
//! from the fit; the ADEV values must match two independent implementations
//! (the `allan` crate, and a stored `allantools` fixture); bad records are
//! refused with the place and the reason; the writers keep their promised
//! shapes.

#[path = "allan_fixture.rs"]
mod fixture;
#[path = "allan_synthetic.rs"]
mod synthetic;

use std::sync::OnceLock;

use mavnav::allan::{self, AllanError, AllanOptions, AllanReport, AllanSensor};
use mavnav::sample::{ImuSample, Sample};
use nalgebra::Vector3;

use synthetic::{ChannelNoise, ImuGenerator};

/// Truth of the 2-hour 200 Hz record: gyro (rad/s) and accel (m/s²) axes.
// Crossings: white meets the flat floor at τ ≈ 0.2 s, the floor meets the
// random walk at τ ≈ 4 s. A 2-hour record holds ~1800 independent 4 s
// spans, which pins the random walk to a few percent; a later crossing
// (fewer spans) makes K from 2 hours a ±10 % (1σ) affair, whatever the fit.
// Even so, the random walk read off one 2-hour realisation scatters by
// ~3–5 % (1σ, measured over seeds with MAVNAV_ALLAN_SEED): the ±10 % holds
// for the fixed seed and 53 of 54 axes over 9 seeds, not for every realisation.
const GYRO: [ChannelNoise; 3] = [
    ChannelNoise {
        n: 0.45e-4,
        b: 1.5e-4,
        k: 0.85e-4,
    },
    ChannelNoise {
        n: 0.6e-4,
        b: 2.0e-4,
        k: 1.15e-4,
    },
    ChannelNoise {
        n: 0.38e-4,
        b: 1.25e-4,
        k: 0.72e-4,
    },
];
const ACCEL: [ChannelNoise; 3] = [
    ChannelNoise {
        n: 0.45e-3,
        b: 1.5e-3,
        k: 0.85e-3,
    },
    ChannelNoise {
        n: 0.6e-3,
        b: 2.0e-3,
        k: 1.15e-3,
    },
    ChannelNoise {
        n: 0.36e-3,
        b: 1.2e-3,
        k: 0.7e-3,
    },
];
const RATE_HZ: f64 = 200.0;
const HOURS: f64 = 2.0;

/// The 2-hour analysis, computed once for all the tests that read it.
fn two_hour_report() -> &'static AllanReport {
    static REPORT: OnceLock<AllanReport> = OnceLock::new();
    REPORT.get_or_init(|| {
        let n = (HOURS * 3600.0 * RATE_HZ) as u64;
        // MAVNAV_ALLAN_SEED re-runs the check on another realisation.
        let seed = std::env::var("MAVNAV_ALLAN_SEED")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(0x5eed_a11a);
        let generator = ImuGenerator::new(seed, RATE_HZ, GYRO, ACCEL).take(n as usize);
        allan::run_allan(generator, &AllanOptions::default())
            .expect("a static synthetic record is accepted")
    })
}

fn check_within(name: &str, got: f64, want: f64, tol: f64) -> Option<String> {
    let rel = got / want - 1.0;
    (rel.abs() > tol).then(|| {
        format!(
            "{name}: got {got:.4e}, truth {want:.4e} ({:+.1} %, allowed ±{:.0} %)",
            rel * 100.0,
            tol * 100.0
        )
    })
}

#[test]
fn two_hours_of_200_hz_give_back_white_noise_bias_instability_and_random_walk() {
    let r = two_hour_report();
    eprintln!("{}", allan::report::summary(r));
    let mut failures = Vec::new();
    for (group, truth) in [("gyro", GYRO), ("accel", ACCEL)] {
        for (axis, t) in ["x", "y", "z"].iter().zip(truth) {
            let f = r.fit(group, axis).expect("every axis is fitted");
            let name = format!("{group}.{axis}");
            failures.extend(check_within(
                &format!("{name} N"),
                f.white_noise.value,
                t.n,
                0.10,
            ));
            failures.extend(check_within(
                &format!("{name} B"),
                f.bias_instability.value,
                t.b,
                0.25,
            ));
            failures.extend(check_within(
                &format!("{name} K"),
                f.random_walk.value,
                t.k,
                0.10,
            ));
            // Each term is read where it dominates, in the right order.
            let (wn, bi, rw) = (
                f.white_noise.tau_range_s.expect("white range"),
                f.bias_instability.tau_range_s.expect("flat range"),
                f.random_walk.tau_range_s.expect("random-walk range"),
            );
            assert!(
                wn.1 < bi.0 && bi.1 < rw.0,
                "{name}: ranges {wn:?} {bi:?} {rw:?}"
            );
        }
    }
    assert!(failures.is_empty(), "{}", failures.join("\n"));
    assert_eq!(r.timing.gaps, 0);
    assert!((r.duration_s - 7200.0).abs() < 1e-6);
}

#[test]
fn config_section_pastes_as_toml_with_the_four_keys() {
    let r = two_hour_report();
    let text = allan::report::imu_config_section(r).expect("IMU report has a config section");
    let t: toml::Table = toml::from_str(&text).unwrap_or_else(|e| panic!("{e}\n{text}"));
    let imu = t["imu"].as_table().unwrap();
    let keys: Vec<&str> = imu.keys().map(|k| k.as_str()).collect();
    assert_eq!(keys.len(), 4, "{keys:?}");
    // The largest axis, SI.
    let n = imu["gyro_noise_density"].as_float().unwrap();
    assert!((n / 0.6e-4 - 1.0).abs() < 0.1, "{n}");
    let k = imu["accel_bias_random_walk"].as_float().unwrap();
    assert!((k / 1.15e-3 - 1.0).abs() < 0.1, "{k}");
}

#[test]
fn json_has_exactly_the_promised_shape() {
    let r = two_hour_report();
    let text = allan::report::to_json(r);
    let v: serde_json::Value = serde_json::from_str(&text).unwrap();
    let groups: Vec<&String> = v.as_object().unwrap().keys().collect();
    assert_eq!(
        groups,
        ["accel", "gyro"]
            .iter()
            .map(|s| s.to_string())
            .collect::<Vec<_>>()
            .iter()
            .collect::<Vec<_>>()
    );
    for g in ["gyro", "accel"] {
        for a in ["x", "y", "z"] {
            let terms = v[g][a].as_object().unwrap();
            assert_eq!(terms.len(), 3);
            for key in ["white_noise", "bias_instability", "random_walk"] {
                assert!(terms[key].as_f64().unwrap() > 0.0, "{g}.{a}.{key}");
            }
        }
    }
    assert!(
        text.starts_with("{\"gyro\": {\"x\": {\"white_noise\": "),
        "{text}"
    );
}

#[test]
fn csv_and_svg_describe_the_curve() {
    let r = two_hour_report();
    let mut buf = Vec::new();
    allan::report::write_csv(r, &mut buf).unwrap();
    let text = String::from_utf8(buf).unwrap();
    let mut lines = text.lines();
    assert_eq!(
        lines.next().unwrap(),
        "tau_s,gyro_x_radps,gyro_y_radps,gyro_z_radps,accel_x_mps2,accel_y_mps2,accel_z_mps2,n_clusters"
    );
    assert_eq!(lines.count(), r.curve.len());
    let svg = allan::plot::render_svg(r).unwrap();
    assert!(
        svg.starts_with("<svg") && svg.contains("gyro Allan deviation") && svg.contains("accel.z")
    );
    // MAVNAV_ALLAN_PLOT_DIR keeps the files for a look; else a temp folder.
    let dir = std::env::var("MAVNAV_ALLAN_PLOT_DIR")
        .map(std::path::PathBuf::from)
        .unwrap_or_else(|_| {
            std::env::temp_dir().join(format!("mavnav-allan-test-{}", std::process::id()))
        });
    let written = allan::report::write_outputs(r, &dir).unwrap();
    assert_eq!(std::fs::read_to_string(&written[0]).unwrap(), text);
    assert_eq!(std::fs::read_to_string(&written[1]).unwrap(), svg);
    if std::env::var("MAVNAV_ALLAN_PLOT_DIR").is_err() {
        std::fs::remove_dir_all(&dir).unwrap();
    }
}

fn static_imu(i: u64, period_us: u64) -> Sample {
    // Deterministic small wobble so the curve is not degenerate.
    let w = ((i * 2654435761) % 1000) as f64 * 1e-6;
    Sample::Imu(ImuSample {
        time_us: 10_000_000 + i * period_us,
        accel_mps2: Vector3::new(w, -w, -9.80665 + w),
        gyro_radps: Vector3::new(w * 0.1, 0.0, -w * 0.1),
        temperature_c: Some(35.0),
    })
}

#[test]
fn a_record_where_the_vehicle_is_picked_up_is_refused_with_the_time() {
    let samples = (0..100u64 * 120).map(|i| {
        let mut s = static_imu(i, 10_000);
        if let Sample::Imu(imu) = &mut s
            && i >= 100 * 75
        {
            imu.gyro_radps.z += 0.5; // turned at ~30 °/s from t = 75 s
        }
        s
    });
    let err = allan::run_allan(samples, &AllanOptions::default()).unwrap_err();
    let AllanError::Moved {
        at_s,
        boot_s,
        ref reason,
    } = err
    else {
        panic!("{err}")
    };
    assert!((at_s - 75.0).abs() < 1.01, "{at_s}");
    assert!((boot_s - 85.0).abs() < 1.01, "{boot_s}");
    assert!(reason.contains("gyro"), "{reason}");
    let msg = err.to_string();
    assert!(msg.contains("moved") && msg.contains("75"), "{msg}");
}

#[test]
fn an_explicit_tau_range_longer_than_the_record_is_refused() {
    let samples = (0..100u64 * 600).map(|i| static_imu(i, 10_000));
    let opts = AllanOptions {
        max_tau_s: Some(1000.0),
        ..AllanOptions::default()
    };
    let err = allan::run_allan(samples, &opts).unwrap_err();
    assert!(matches!(err, AllanError::TooShort { .. }), "{err}");
    let msg = err.to_string();
    assert!(msg.contains("5000") && msg.contains("up to 120 s"), "{msg}");
}

#[test]
fn gaps_are_filled_or_split_and_reported() {
    // 120 s at 100 Hz with two dropped packets (filled) and one 2 s outage (split).
    let samples = (0..100u64 * 120)
        .filter(|i| *i != 1234 && *i != 5000 && !(8000..8200).contains(i))
        .map(|i| static_imu(i, 10_000));
    let r = allan::run_allan(samples, &AllanOptions::default()).unwrap();
    let t = &r.timing;
    assert_eq!(
        (t.gaps, t.filled_samples, t.segment_breaks),
        (3, 2, 1),
        "{t:?}"
    );
    assert!(
        (t.largest_gap_s - 2.01).abs() < 1e-9 && (t.largest_gap_at_s - 79.99).abs() < 1e-9,
        "{t:?}"
    );
    assert!(allan::report::summary(&r).contains("3 gaps"));
}

#[test]
fn barometer_and_magnetometer_records_are_analysed_too() {
    use mavnav::sample::{BaroSample, MagSample};
    let mut lcg = synthetic::Rng::new(7);
    let baro = (0..20_000u64).map(|i| {
        Sample::Baro(BaroSample {
            time_us: i * 20_000,
            pressure_pa: 101_325.0 + lcg.normal() * 2.0,
            temperature_c: None,
        })
    });
    let opts = AllanOptions {
        sensor: AllanSensor::Baro,
        ..AllanOptions::default()
    };
    let r = allan::run_allan(baro.collect::<Vec<_>>(), &opts).unwrap();
    let f = r.fit("baro", "pressure").unwrap();
    // White: N = σ/√rate = 2/√50.
    assert!(
        (f.white_noise.value / (2.0 / 50f64.sqrt()) - 1.0).abs() < 0.05,
        "{f:?}"
    );
    assert!(allan::report::to_json(&r).starts_with("{\"baro\": {\"pressure\": {"));
    assert!(allan::report::imu_config_section(&r).is_none());

    let mag = (0..20_000u64).map(|i| {
        let f = Vector3::new(0.2, 0.0, 0.4)
            + Vector3::new(lcg.normal(), lcg.normal(), lcg.normal()) * 1e-3;
        Sample::Mag(MagSample {
            time_us: i * 10_000,
            field_gauss: f,
        })
    });
    let opts = AllanOptions {
        sensor: AllanSensor::Mag,
        ..AllanOptions::default()
    };
    let r = allan::run_allan(mag, &opts).unwrap();
    assert!(r.fit("mag", "z").is_some());
}

#[test]
fn streaming_adev_matches_the_allan_crate() {
    // The `allan` crate (0.4) computes the same overlapping estimator
    // (frequency data, one instance per τ); ours must agree to rounding.
    let mut rng = synthetic::Rng::new(42);
    let mut ours = allan::OverlappingAdev::new(1, 1024);
    let taus = [1usize, 2, 8, 64, 512, 1024];
    let mut theirs: Vec<_> = taus
        .iter()
        .map(|&t| {
            ::allan::Allan::builder()
                .style(::allan::Style::SingleTau(t as u32))
                .max_tau(t)
                .data_type(::allan::DataType::Frequency)
                .build_allan()
        })
        .collect();
    let mut walk = 0.0;
    for _ in 0..50_000 {
        walk += 0.01 * rng.normal();
        let y = rng.normal() + walk;
        ours.push(&[y]);
        for a in &mut theirs {
            a.record(y);
        }
    }
    // The crate stores the phase *before* adding each value, so the last
    // value only enters with the next one: give it one more.
    for a in &mut theirs {
        a.record(0.0);
    }
    let curve = ours.curve(1.0, 1);
    for (t, a) in taus.iter().zip(&theirs) {
        let want = a.get(*t).unwrap().deviation().unwrap();
        let got = curve.iter().find(|p| p.m == *t as u64).unwrap().adev[0];
        assert!(
            (got / want - 1.0).abs() < 1e-9,
            "m = {t}: ours {got}, allan crate {want}"
        );
    }
}

#[test]
fn adev_matches_the_allantools_fixture() {
    fixture::check_against_allantools();
}
