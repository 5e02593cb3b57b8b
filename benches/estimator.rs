//! Estimator speed: one prediction step (strapdown + covariance on the
//! accumulated deltas, and the covariance step alone), each measurement
//! update through the shared routine, and the estimator's throughput on a
//! synthetic 200 Hz stream (IMU + mag 50 Hz + baro 20 Hz + GPS 5 Hz).
//! Run: `cargo bench --bench estimator`.
//! (End-to-end replay throughput, tlog bytes to estimates, is in `benches/replay.rs`.)

use divan::{Bencher, black_box};
use mavnav::config::Config;
use mavnav::estimator::aid::baro::baro_measurement;
use mavnav::estimator::aid::gps::{gps_position_measurement, gps_velocity_measurement};
use mavnav::estimator::aid::gps_speed::gps_speed_3d_measurement;
use mavnav::estimator::aid::mag::{mag_3d_measurement, mag_heading_measurement};
use mavnav::estimator::aid::tilt::tilt_measurement;
use mavnav::estimator::aid::zero_rate::zero_rate_measurement;
use mavnav::estimator::aid::zero_velocity::zero_velocity_measurement;
use mavnav::estimator::filter::Filter;
use mavnav::estimator::predict::{CovAccumulator, Discretization, propagate_covariance};
use mavnav::estimator::state::{Cov, N, StateMask};
use mavnav::estimator::update::{AidStatus, Gate, Measurement, Outcome, fuse};
use mavnav::estimator::{Estimator, process_noise};
use mavnav::sample::{BaroSample, GpsSample, ImuSample, MagSample, Sample};
use nalgebra::{Matrix3, UnitQuaternion, Vector2, Vector3};

fn main() {
    divan::main();
}

fn stream(n_imu: u64) -> Vec<Sample> {
    let mut out = Vec::with_capacity(n_imu as usize * 13 / 10);
    let mut s: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut noise = move || {
        s ^= s << 13;
        s ^= s >> 7;
        s ^= s << 17;
        (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    for k in 1..=n_imu {
        let t = k * 5000;
        out.push(Sample::Imu(ImuSample {
            time_us: t,
            accel_mps2: Vector3::new(0.01 * noise(), 0.01 * noise(), -9.806 + 0.01 * noise()),
            gyro_radps: Vector3::new(0.01 + 1e-3 * noise(), 1e-3 * noise(), 1e-3 * noise()),
            temperature_c: None,
        }));
        if k % 4 == 0 {
            out.push(Sample::Mag(MagSample {
                time_us: t,
                field_gauss: Vector3::new(0.21, 0.01, 0.43),
            }));
        }
        if k % 10 == 0 {
            out.push(Sample::Baro(BaroSample {
                time_us: t,
                pressure_pa: 95_000.0 + noise(),
                temperature_c: None,
            }));
        }
        if k % 40 == 0 {
            out.push(Sample::Gps(GpsSample {
                time_us: t,
                lat_deg: 47.4 + 1e-6 * noise(),
                lon_deg: 8.5 + 1e-6 * noise(),
                alt_msl_m: 488.0 + noise(),
                vel_n_mps: 0.05 * noise(),
                vel_e_mps: 0.05 * noise(),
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

/// Estimator throughput; divan's counter reports IMU samples per second.
#[divan::bench(sample_count = 10)]
fn estimator_throughput_200hz(b: Bencher) {
    let samples = stream(60 * 200);
    let opts = Config::embedded_default().estimator_options();
    b.counter(divan::counter::ItemsCount::new(60 * 200usize))
        .bench(|| {
            let mut est = Estimator::new(&opts);
            let mut n = 0u64;
            for s in &samples {
                if est.process(s).is_some() {
                    n += 1;
                }
            }
            black_box(n)
        });
}

fn covariance() -> Cov {
    let mut p = Cov::identity() * 0.01;
    p[(0, 9)] = 1e-4;
    p[(9, 0)] = 1e-4;
    p
}

fn accumulator() -> CovAccumulator {
    let mut acc = CovAccumulator::default();
    let r = Matrix3::identity();
    for _ in 0..2 {
        acc.add(&r, &Vector3::new(0.1, 0.0, -9.8), 0.005);
    }
    acc
}

#[divan::bench]
fn covariance_step_first_order(b: Bencher) {
    let noise = process_noise(&Config::embedded_default().estimator_options());
    b.with_inputs(|| (covariance(), accumulator()))
        .bench_local_refs(|(p, acc)| {
            propagate_covariance(p, acc, &noise, Discretization::FirstOrder)
        });
}

#[divan::bench]
fn covariance_step_exact_van_loan(b: Bencher) {
    let noise = process_noise(&Config::embedded_default().estimator_options());
    b.with_inputs(|| (covariance(), accumulator()))
        .bench_local_refs(|(p, acc)| propagate_covariance(p, acc, &noise, Discretization::Exact));
}

/// One fusion through the shared update routine, from the same `P` each
/// time (its construction is not timed).
fn bench_fuse<const M: usize>(b: Bencher, m: &Measurement<M>) {
    let gate = Gate::from_sigma(5.0);
    // Timed only as a fusion (a gate rejection returns early and would time
    // nothing but the innovation test).
    let (outcome, _) = fuse(
        &mut covariance(),
        m,
        &gate,
        &StateMask::all(),
        &[0.0; N],
        &mut AidStatus::new("check"),
        0,
    );
    assert_eq!(outcome, Outcome::Fused, "the benchmarked update must fuse");
    b.with_inputs(|| (covariance(), AidStatus::new("bench")))
        .bench_local_refs(|(p, st)| fuse(p, m, &gate, &StateMask::all(), &[0.0; N], st, 0));
}

#[divan::bench]
fn update_gps_position_3d(b: Bencher) {
    bench_fuse(
        b,
        &gps_position_measurement(&Vector3::new(0.3, -0.2, 0.1), &Vector3::zeros(), 0.5, 0.8),
    );
}

#[divan::bench]
fn update_baro_1d(b: Bencher) {
    bench_fuse(b, &baro_measurement(500.0, &Default::default(), 499.5, 0.5));
}

#[divan::bench]
fn update_mag_3d(b: Bencher) {
    let x = mavnav::estimator::state::Nominal {
        mag_earth_ned_gauss: Vector3::new(0.21, 0.01, 0.43),
        ..Default::default()
    };
    bench_fuse(
        b,
        &mag_3d_measurement(&Vector3::new(0.2, 0.02, 0.44), &x, 0.01),
    );
}

/// A tilted, yawed state with a field, for the attitude-dependent Jacobians.
fn nominal() -> mavnav::estimator::state::Nominal {
    mavnav::estimator::state::Nominal {
        q_nb: UnitQuaternion::from_euler_angles(0.05, -0.03, 1.2),
        vel_ned_mps: Vector3::new(3.0, -1.0, 0.2),
        mag_earth_ned_gauss: Vector3::new(0.21, 0.01, 0.43),
        ..Default::default()
    }
}

#[divan::bench]
fn update_gps_velocity_2d(b: Bencher) {
    bench_fuse(
        b,
        &gps_velocity_measurement(&Vector2::new(3.05, -0.98), &nominal().vel_ned_mps, 0.2),
    );
}

#[divan::bench]
fn update_gps_speed_3d(b: Bencher) {
    let x = nominal();
    let course = x.vel_ned_mps.xy().normalize();
    bench_fuse(
        b,
        &gps_speed_3d_measurement(3.2, &course, &x.vel_ned_mps, 0.2),
    );
}

#[divan::bench]
fn update_mag_heading(b: Bencher) {
    let x = nominal();
    let m_b = x.q_nb.inverse() * x.mag_earth_ned_gauss;
    bench_fuse(b, &mag_heading_measurement(&m_b, &x, 0.05, 0.17));
}

#[divan::bench]
fn update_zero_velocity(b: Bencher) {
    let x = mavnav::estimator::state::Nominal {
        vel_ned_mps: Vector3::new(0.01, -0.005, 0.002),
        ..nominal()
    };
    bench_fuse(b, &zero_velocity_measurement(&x, 0.02));
}

#[divan::bench]
fn update_zero_rate(b: Bencher) {
    let earth_rate = Vector3::new(5.0e-5, 0.0, -5.3e-5);
    bench_fuse(
        b,
        &zero_rate_measurement(
            &Vector3::new(1e-3, -2e-3, 5e-4),
            &nominal(),
            &earth_rate,
            0.002,
        ),
    );
}

#[divan::bench]
fn update_tilt(b: Bencher) {
    let x = nominal();
    let g = Vector3::new(0.0, 0.0, 9.806);
    let f_b = -(x.q_nb.inverse() * g);
    bench_fuse(b, &tilt_measurement(&f_b, &x, &g, 0.05));
}

/// The whole per-IMU-sample prediction: strapdown (one exponential map,
/// rotated specific force, gravity), the covariance on the deltas
/// accumulated over `filter.covariance_period_ms` (every second step at
/// 200 Hz), and the state history entry. 200 steps (1 s) per iteration;
/// the counter gives steps per second.
#[divan::bench]
fn prediction_step_200hz(b: Bencher) {
    let o = Config::embedded_default().estimator_options();
    let noise = process_noise(&o);
    let make = || {
        let mut c = Filter::new(
            noise,
            Discretization::FirstOrder,
            o.filter.covariance_period_ms * 1e-3,
            [0.0; N],
            StateMask::all(),
            0.83,
            488.0,
        );
        let x = *c.x();
        c.initialize(x, covariance(), 0);
        c
    };
    let gyro = Vector3::new(0.01, -0.02, 0.3);
    let accel = Vector3::new(0.4, -0.1, -9.7);
    b.counter(divan::counter::ItemsCount::new(200usize))
        .with_inputs(make)
        .bench_local_refs(|c| {
            for k in 1..=200u64 {
                c.predict(k * 5000, &gyro, &accel, 0.005);
            }
        });
}
