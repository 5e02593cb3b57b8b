//! Whole-estimator flows on synthetic sensor streams generated here (a
//! static start on tilted ground; a dropout; NaN input), independent of the
//! decoder and of the mock autopilot.

use mavnav::config::Config;
use mavnav::estimator::{Estimate, Estimator, NavMode, ResetReason};
use mavnav::sample::{BaroSample, GpsSample, ImuSample, MagSample, Sample};
use nalgebra::{UnitQuaternion, Vector3};

/// Deterministic normal deviates (xorshift64* + Box–Muller).
struct Rng(u64);
impl Rng {
    fn uniform(&mut self) -> f64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        (self.0.wrapping_mul(0x2545_F491_4F6C_DD1D) >> 11) as f64 / (1u64 << 53) as f64
    }
    fn normal(&mut self) -> f64 {
        let u1 = self.uniform().max(1e-300);
        let u2 = self.uniform();
        (-2.0 * u1.ln()).sqrt() * (std::f64::consts::TAU * u2).cos()
    }
    fn vec(&mut self, sigma: f64) -> Vector3<f64> {
        Vector3::new(self.normal(), self.normal(), self.normal()) * sigma
    }
}

struct Static {
    q_nb: UnitQuaternion<f64>,
    gyro_bias: Vector3<f64>,
    accel_bias: Vector3<f64>,
    mag_n: Vector3<f64>,
}

/// A vehicle at rest for `secs` at 200 Hz with mag at 50 Hz, baro at 20 Hz,
/// GPS at 5 Hz (Zurich). Gravity 9.8066 m/s², consumer-MEMS noise.
fn static_stream(st: &Static, secs: f64, seed: u64) -> Vec<Sample> {
    let mut rng = Rng(seed);
    let g_n = Vector3::new(0.0, 0.0, 9.8066);
    let f_b = -st.q_nb.inverse_transform_vector(&g_n);
    let m_b = st.q_nb.inverse_transform_vector(&st.mag_n);
    let dt_us = 5000u64;
    let n = (secs * 200.0) as u64;
    let mut out = Vec::new();
    for k in 1..=n {
        let t = k * dt_us;
        let gyro_noise = 8.7e-5 * (200.0f64).sqrt();
        let accel_noise = 1.2e-3 * (200.0f64).sqrt();
        out.push(Sample::Imu(ImuSample {
            time_us: t,
            accel_mps2: f_b + st.accel_bias + rng.vec(accel_noise),
            gyro_radps: st.gyro_bias + rng.vec(gyro_noise),
            temperature_c: None,
        }));
        if k % 4 == 0 {
            out.push(Sample::Mag(MagSample {
                time_us: t,
                field_gauss: m_b + rng.vec(0.002),
            }));
        }
        if k % 10 == 0 {
            out.push(Sample::Baro(BaroSample {
                time_us: t,
                pressure_pa: 95_000.0 + rng.normal() * 3.0,
                temperature_c: Some(20.0),
            }));
        }
        if k % 40 == 0 {
            out.push(Sample::Gps(GpsSample {
                time_us: t,
                lat_deg: 47.397742 + rng.normal() * 0.3 / 111_000.0,
                lon_deg: 8.545594 + rng.normal() * 0.3 / 75_000.0,
                alt_msl_m: 488.0 + rng.normal() * 0.5,
                vel_n_mps: rng.normal() * 0.05,
                vel_e_mps: rng.normal() * 0.05,
                vel_valid: true,
                h_acc_m: Some(0.8),
                v_acc_m: Some(1.2),
                vel_acc_mps: Some(0.2),
                fix_type: 3,
                satellites: Some(12),
            }));
        }
    }
    out
}

fn zurich_static() -> Static {
    // WMM at Zurich: declination ≈ 3.5°, inclination ≈ 63.5°, 0.48 G.
    let d = 3.5f64.to_radians();
    let i = 63.5f64.to_radians();
    let h = 0.48 * i.cos();
    Static {
        q_nb: UnitQuaternion::from_euler_angles(
            2f64.to_radians(),
            -1.5f64.to_radians(),
            40f64.to_radians(),
        ),
        gyro_bias: Vector3::new(0.01, -0.008, 0.012),
        accel_bias: Vector3::new(0.0, 0.0, 0.05),
        mag_n: Vector3::new(h * d.cos(), h * d.sin(), 0.48 * i.sin()),
    }
}

fn run(samples: &[Sample]) -> (Estimator, Vec<Estimate>) {
    let cfg = Config::embedded_default();
    let mut est = Estimator::new(&cfg.estimator_options());
    let mut out = Vec::new();
    for s in samples {
        if let Some(e) = est.process(s) {
            out.push(e);
        }
    }
    (est, out)
}

#[test]
fn static_start_captures_gyro_bias_and_tilt() {
    let st = zurich_static();
    let (est, out) = run(&static_stream(&st, 25.0, 7));
    let last = out.last().expect("estimates after alignment");
    assert_eq!(last.mode, NavMode::Navigating, "GPS fused at rest");
    let (roll, pitch, yaw) = last.euler_rad();
    let (tr, tp, ty) = st.q_nb.euler_angles();
    assert!(
        (roll - tr).abs().to_degrees() < 0.1,
        "roll {}",
        roll.to_degrees()
    );
    assert!(
        (pitch - tp).abs().to_degrees() < 0.1,
        "pitch {}",
        pitch.to_degrees()
    );
    assert!(
        (yaw - ty).abs().to_degrees() < 1.0,
        "yaw {}",
        yaw.to_degrees()
    );
    // Gyro bias to better than 0.01 °/s (earth rate is modelled).
    let bg_err = (last.gyro_bias_radps - st.gyro_bias).norm().to_degrees();
    assert!(bg_err < 0.01, "gyro bias error {bg_err} °/s");
    assert!(last.vel_ned_mps.norm() < 0.02);
    // The modes went waiting → aligning → navigating.
    assert!(out.iter().any(|e| e.mode == NavMode::Aligning));
    assert_eq!(est.counters.resets, 0);
    assert!(
        out.iter()
            .all(|e| e.q_nb.coords.iter().all(|v| v.is_finite()))
    );
}

#[test]
fn position_cells_are_unknown_until_the_first_gps_fix() {
    let st = zurich_static();
    let samples: Vec<Sample> = static_stream(&st, 12.0, 3)
        .into_iter()
        .filter(|s| !matches!(s, Sample::Gps(_)))
        .collect();
    let (_, out) = run(&samples);
    assert!(!out.is_empty());
    assert!(
        out.iter()
            .all(|e| e.pos_ned_m.is_none() && e.lat_lon_alt().is_none())
    );
    assert_eq!(out.last().unwrap().mode, NavMode::DeadReckoning);
}

#[test]
fn same_input_gives_identical_estimates() {
    let samples = static_stream(&zurich_static(), 10.0, 11);
    let (_, a) = run(&samples);
    let (_, b) = run(&samples);
    assert_eq!(a, b);
}

#[test]
fn nan_inputs_are_counted_and_the_estimate_stays_finite() {
    let mut samples = static_stream(&zurich_static(), 12.0, 5);
    for s in samples.iter_mut().step_by(97) {
        match s {
            Sample::Imu(i) => i.accel_mps2.x = f64::NAN,
            Sample::Mag(m) => m.field_gauss.y = f64::INFINITY,
            Sample::Baro(b) => b.pressure_pa = f64::NAN,
            Sample::Gps(g) => g.lat_deg = f64::NAN,
            Sample::Vehicle(_) => {}
        }
    }
    let (est, out) = run(&samples);
    assert!(est.counters.nonfinite_inputs > 0);
    assert!(!out.is_empty());
    for e in &out {
        assert!(e.q_nb.coords.iter().all(|v| v.is_finite()));
        assert!(e.vel_ned_mps.iter().all(|v| v.is_finite()));
        assert!(e.pos_std_ned_m.iter().all(|v| v.is_finite()));
    }
}

#[test]
fn a_state_driven_to_infinity_resets_with_its_reason_and_nothing_non_finite_leaves() {
    // Finite but absurd IMU readings (1e306 m/s², 1e300 rad/s: past every
    // input check, which only rejects NaN and ±∞) overflow the state and
    // the covariance within a few steps; the guard must reset, say why,
    // and no estimate may carry a non-finite number.
    let mut samples = static_stream(&zurich_static(), 12.0, 11);
    let mut hit = 0;
    for s in samples.iter_mut() {
        if let Sample::Imu(i) = s
            && (9_000_000..9_050_000).contains(&i.time_us)
        {
            i.accel_mps2 = Vector3::new(1e306, -1e306, 1e306);
            i.gyro_radps = Vector3::new(1e300, 0.0, -1e300);
            hit += 1;
        }
    }
    assert!(hit >= 5);
    let (est, out) = run(&samples);
    assert!(est.counters.resets >= 1, "resets {}", est.counters.resets);
    assert_eq!(est.last_reset(), Some(ResetReason::NonFinite));
    assert!(!out.is_empty());
    for e in &out {
        let cells = e
            .q_nb
            .coords
            .iter()
            .chain(e.vel_ned_mps.iter())
            .chain(e.gyro_bias_radps.iter())
            .chain(e.accel_bias_mps2.iter())
            .chain(e.pos_std_ned_m.iter())
            .chain(e.vel_std_ned_mps.iter())
            .chain(e.att_std_rpy_rad.iter())
            .chain(e.gyro_bias_std_radps.iter())
            .chain(e.cov_att_vel_pos.iter());
        for v in cells {
            assert!(v.is_finite(), "non-finite in the estimate at {}", e.time_us);
        }
    }
}

#[test]
fn imu_gap_longer_than_a_second_resets_and_counts() {
    let st = zurich_static();
    let mut samples = static_stream(&st, 12.0, 9);
    // Drop 2 s of everything in the middle.
    samples.retain(|s| !(8_000_000..10_000_000).contains(&s.time_us()));
    let (est, out) = run(&samples);
    assert_eq!(est.counters.resets, 1);
    assert!(out.iter().any(|e| e.reset_counter > out[0].reset_counter));
}

#[test]
fn imu_lag_predicts_the_output_forward_by_rate_times_lag() {
    // After a static start, the gyro reports a 0.5 rad/s yaw rate for the
    // last 0.2 s. With `imu.lag_ms = 20` the estimate's heading leads the
    // lag-free one by ω τ = 0.01 rad (the aiding delays shrink by τ too,
    // which at rest changes almost nothing).
    let st = zurich_static();
    let mut samples = static_stream(&st, 30.0, 11);
    let rate = 0.5;
    let t_turn = 29_800_000;
    for s in samples.iter_mut() {
        if let Sample::Imu(i) = s
            && i.time_us > t_turn
        {
            i.gyro_radps += st
                .q_nb
                .inverse_transform_vector(&Vector3::new(0.0, 0.0, rate));
        }
    }
    let last_yaw = |lag_ms: f64| {
        let mut cfg = Config::embedded_default();
        cfg.estimator.imu.lag_ms = lag_ms;
        let mut est = Estimator::new(&cfg.estimator_options());
        let mut last = None;
        for s in &samples {
            if let Some(e) = est.process(s) {
                last = Some(e);
            }
        }
        last.unwrap().q_nb.euler_angles().2
    };
    let lead = last_yaw(20.0) - last_yaw(0.0);
    assert!((lead - rate * 0.02).abs() < 1e-3, "lead {lead} rad");
}

#[test]
fn a_heading_corrected_for_declination_keeps_tilt_and_accel_bias_apart() {
    // Aligned at rest before any GPS fix (declination unknown: 0), then the
    // first fix brings the WMM declination (3.5° at Zurich) and the heading
    // is turned by it. At rest a horizontal accelerometer bias and a tilt
    // are indistinguishable, so the tilt σ must stay near σ_ba / g (here
    // 0.065 m/s² / g = 0.38°), and the tilt error the bias causes (0.1 m/s²
    // → 0.58° in pitch) must stay inside it. Turning the state without its
    // covariance made the zero-velocity updates "separate" the two: on the
    // ArduCopter SITL flight (12° declination) the tilt σ fell to 0.15°.
    let st = Static {
        accel_bias: Vector3::new(0.1, -0.08, 0.05),
        ..zurich_static()
    };
    let samples: Vec<Sample> = static_stream(&st, 60.0, 11)
        .into_iter()
        .filter(|s| !matches!(s, Sample::Gps(g) if g.time_us < 25_000_000))
        .collect();
    let (_, out) = run(&samples);
    let last = out.last().unwrap();
    assert_eq!(last.mode, NavMode::Navigating);
    let (_, pitch, _) = last.euler_rad();
    let (_, tp, _) = st.q_nb.euler_angles();
    let sigma = last.att_std_rpy_rad;
    println!(
        "pitch error {:.3}°, σ roll/pitch {:.3}°/{:.3}°",
        (pitch - tp).to_degrees(),
        sigma.x.to_degrees(),
        sigma.y.to_degrees()
    );
    assert!(
        sigma.x.to_degrees() > 0.3 && sigma.y.to_degrees() > 0.3,
        "{sigma}"
    );
    assert!((pitch - tp).abs() < 3.0 * sigma.y);
}

/// The autopilot's GPS_GLOBAL_ORIGIN becomes the local frame's origin
/// (`filter.follow_autopilot_origin`): said before the first fix (a
/// restarted mavnav) or after it, the local position is then relative to
/// it — one counted jump — while latitude, longitude and altitude stay.
#[test]
fn the_local_frame_follows_the_autopilots_origin() {
    use mavnav::sample::{NavOrigin, VehicleStateSample};
    let st = zurich_static();
    // 10 m north and 5 m east of where the vehicle stands, 2 m lower.
    let origin = NavOrigin {
        lat_deg: 47.397742 - 10.0 / 111_200.0,
        lon_deg: 8.545594 - 5.0 / 75_300.0,
        alt_msl_m: 486.0,
    };
    let said = |t_us| {
        Sample::Vehicle(VehicleStateSample {
            time_us: t_us,
            armed: None,
            landed: None,
            nav_origin: Some(origin),
        })
    };
    let stream = static_stream(&st, 25.0, 11);
    let (_, plain) = run(&stream);
    for at_s in [2.0, 20.0] {
        let mut samples = stream.clone();
        let index_at = |s: &[Sample], t_s: f64| {
            s.iter()
                .position(|x| x.time_us() >= (t_s * 1e6) as u64)
                .unwrap()
        };
        // Said again 2 s later (as ArduPilot answers a request): no second jump.
        let k2 = index_at(&samples, at_s + 2.0);
        samples.insert(k2, said(((at_s + 2.0) * 1e6) as u64));
        let k = index_at(&samples, at_s);
        samples.insert(k, said((at_s * 1e6) as u64));
        let (est, out) = run(&samples);
        let (a, b) = (plain.last().unwrap(), out.last().unwrap());
        let p = b.pos_ned_m.unwrap();
        assert!(
            (p - Vector3::new(10.0, 5.0, -2.0)).norm() < 0.5,
            "origin said at {at_s} s: position {p:?} relative to it"
        );
        let (la, lb) = (a.lat_lon_alt().unwrap(), b.lat_lon_alt().unwrap());
        assert!((la.0 - lb.0).abs() * 111_200.0 < 0.5 && (la.1 - lb.1).abs() * 75_300.0 < 0.5);
        assert!((la.2 - lb.2).abs() < 0.5);
        assert_eq!(
            est.counters.autopilot_origin_moves, 1,
            "one move, at {at_s} s"
        );
        assert_eq!(b.reset_counter, a.reset_counter + 1);
    }
}
