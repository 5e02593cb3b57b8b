//! Estimates CSV speed: one row per IMU sample is what `replay --out`
//! writes, so its cost adds to every sample. Rows go to `io::sink()` (the
//! formatting and the geodetic conversion, not the disk).
//! Run: `cargo bench --bench csv`.

use divan::{Bencher, black_box};
use mavnav::estimator::earth::{Geodetic, LocalFrame};
use mavnav::estimator::{Estimate, NavMode};
use mavnav::output::estimates_csv::EstimatesCsv;
use nalgebra::{SMatrix, UnitQuaternion, Vector3};

fn main() {
    divan::main();
}

fn estimate(k: u64) -> Estimate {
    let f = k as f64 * 1e-3;
    Estimate {
        time_us: 1_000_000 + 5000 * k,
        mode: NavMode::Navigating,
        q_nb: UnitQuaternion::from_euler_angles(0.05 + 0.01 * f, -0.03, 1.2 + f),
        vel_ned_mps: Vector3::new(3.2 + f, -1.1, 0.05),
        pos_ned_m: Some(Vector3::new(120.5 + f, -33.25, -40.0)),
        pos_rel_start_ned_m: Vector3::zeros(),
        frame: Some(LocalFrame::new(Geodetic::from_deg(
            -35.363_261,
            149.165_23,
            584.0,
        ))),
        gyro_bias_radps: Vector3::new(1e-3, -2e-3, 3e-4),
        accel_bias_mps2: Vector3::new(0.01, 0.02, -0.03),
        angular_rate_body_radps: Vector3::zeros(),
        gyro_bias_std_radps: Vector3::repeat(1e-4),
        pos_std_ned_m: Vector3::new(0.6, 0.6, 0.9),
        vel_std_ned_mps: Vector3::new(0.08, 0.08, 0.1),
        att_std_rpy_rad: Vector3::new(0.004, 0.004, 0.02),
        cov_att_vel_pos: SMatrix::zeros(),
        reset_counter: 0,
        at_rest: false,
    }
}

/// Rows per second (with position, so the geodetic conversion is included).
#[divan::bench(sample_count = 20)]
fn estimates_csv_rows(b: Bencher) {
    // 500 distinct rows written 20 times: they stay in cache, as the one
    // estimate of each IMU sample does in a replay.
    let rows: Vec<Estimate> = (0..500).map(estimate).collect();
    b.counter(divan::counter::ItemsCount::new(rows.len() * 20))
        .bench(|| {
            let mut w = EstimatesCsv::new(std::io::sink()).unwrap();
            for _ in 0..20 {
                for e in &rows {
                    w.write(e).unwrap();
                }
            }
            black_box(w.finish().unwrap())
        });
}

/// The geodetic conversion alone (lat/lon/alt columns).
#[divan::bench(sample_count = 20)]
fn lat_lon_alt(b: Bencher) {
    let rows: Vec<Estimate> = (0..10_000).map(estimate).collect();
    b.counter(divan::counter::ItemsCount::new(rows.len()))
        .bench(|| {
            let mut s = 0.0;
            for e in &rows {
                s += e.lat_lon_alt().unwrap().0;
            }
            black_box(s)
        });
}

/// ZYX Euler angles (roll/pitch/yaw columns).
#[divan::bench(sample_count = 20)]
fn euler_angles(b: Bencher) {
    let rows: Vec<Estimate> = (0..10_000).map(estimate).collect();
    b.counter(divan::counter::ItemsCount::new(rows.len()))
        .bench(|| {
            let mut s = 0.0;
            for e in &rows {
                s += e.euler_rad().2;
            }
            black_box(s)
        });
}
