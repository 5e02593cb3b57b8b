//! Throughput of the Allan computation: IMU samples (6 channels) per second
//! through the streaming overlapping estimator, alone and with the whole
//! intake (timing, static check) — `cargo bench --bench allan`.

use divan::counter::ItemsCount;
use mavnav::allan::{AllanAnalyzer, AllanOptions, OverlappingAdev};
use mavnav::sample::{ImuSample, Sample};
use nalgebra::Vector3;

fn main() {
    divan::main();
}

const SAMPLES: usize = 200_000;

fn imu_samples() -> Vec<Sample> {
    let mut state = 1u64;
    let mut u = move || {
        state = state
            .wrapping_mul(6364136223846793005)
            .wrapping_add(1442695040888963407);
        (state >> 11) as f64 / (1u64 << 53) as f64 - 0.5
    };
    (0..SAMPLES as u64)
        .map(|i| {
            Sample::Imu(ImuSample {
                time_us: 1_000_000 + i * 1_000,
                accel_mps2: Vector3::new(0.01 * u(), 0.01 * u(), -9.80665 + 0.01 * u()),
                gyro_radps: Vector3::new(1e-3 * u(), 1e-3 * u(), 1e-3 * u()),
                temperature_c: None,
            })
        })
        .collect()
}

/// The estimator alone, 6 channels, octaves up to m = 2^20 (τ ≈ 17 min at 1 kHz).
#[divan::bench]
fn oadev_6ch_m_max_2e20(bencher: divan::Bencher) {
    let rows: Vec<[f64; 6]> = imu_samples()
        .iter()
        .map(|s| match s {
            Sample::Imu(i) => [
                i.gyro_radps.x,
                i.gyro_radps.y,
                i.gyro_radps.z,
                i.accel_mps2.x,
                i.accel_mps2.y,
                i.accel_mps2.z,
            ],
            _ => unreachable!(),
        })
        .collect();
    bencher.counter(ItemsCount::new(SAMPLES)).bench_local(|| {
        let mut est = OverlappingAdev::new(6, 1 << 20);
        for r in &rows {
            est.push(divan::black_box(r));
        }
        est.samples()
    });
}

/// The analyzer at 1 kHz: timing checks, static check, estimator.
#[divan::bench]
fn analyzer_imu_1khz(bencher: divan::Bencher) {
    let samples = imu_samples();
    let opts = AllanOptions {
        max_tau_s: Some(1000.0),
        ..AllanOptions::default()
    };
    bencher.counter(ItemsCount::new(SAMPLES)).bench_local(|| {
        let mut a = AllanAnalyzer::new(1000.0, &opts);
        for s in &samples {
            a.push(divan::black_box(s)).unwrap();
        }
    });
}
