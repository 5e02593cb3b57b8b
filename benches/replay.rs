//! End-to-end replay throughput: tlog bytes → frames → samples → reorder
//! buffer → estimator (→ estimates CSV), in IMU samples per second, on a
//! flight recorded by the mock autopilot (PX4 flavour, 200 Hz HIGHRES_IMU).
//! Run: `cargo bench --bench replay`.

use divan::{Bencher, black_box};
use mavnav::config::Config;
use mavnav::replay::run_replay;
use mavnav_sitl::{Flavour, Scenario, record};

fn main() {
    divan::main();
}

struct Flight {
    _dir: tempfile::TempDir,
    tlog: std::path::PathBuf,
    imu_samples: usize,
}

fn flight() -> Flight {
    let dir = tempfile::tempdir().unwrap();
    let tlog = dir.path().join("survey.tlog");
    let truth = dir.path().join("truth.csv");
    let s = record(
        &Scenario::load("survey").unwrap(),
        Flavour::Px4,
        &tlog,
        &truth,
    )
    .unwrap();
    Flight {
        _dir: dir,
        tlog,
        imu_samples: s.truth_rows as usize,
    }
}

/// Replay with the summary only (what `--compare`-less analysis runs cost).
#[divan::bench(sample_count = 10)]
fn replay_survey_no_csv(b: Bencher) {
    let f = flight();
    let cfg = Config::embedded_default();
    b.counter(divan::counter::ItemsCount::new(f.imu_samples))
        .bench(|| {
            black_box(
                run_replay(&f.tlog, &cfg, false, None, false)
                    .unwrap()
                    .estimates,
            )
        });
}

/// Replay writing the estimates CSV (one row per IMU sample) to a new file,
/// as `mavnav replay FLIGHT.tlog --out estimates.csv` does on a first run.
/// The previous iteration's file is removed outside the timed part (one
/// iteration per sample: divan makes a sample's inputs before timing it).
#[divan::bench(sample_count = 10, sample_size = 1)]
fn replay_survey_with_csv(b: Bencher) {
    let f = flight();
    let cfg = Config::embedded_default();
    let out = f._dir.path().join("est.csv");
    b.counter(divan::counter::ItemsCount::new(f.imu_samples))
        .with_inputs(|| {
            let _ = std::fs::remove_file(&out);
        })
        .bench_local_values(|()| {
            black_box(
                run_replay(&f.tlog, &cfg, false, Some(&out), false)
                    .unwrap()
                    .estimates,
            )
        });
}

/// The same, over the previous iteration's CSV, as a second replay to the
/// same path does. (Truncating a file that has data, or renaming over it,
/// makes ext4 write the new one back at close, `auto_da_alloc`; the CSV is
/// written beside the old file, which is removed before the move: see
/// `output::output_file`. This bench shows whether that holds.)
#[divan::bench(sample_count = 10)]
fn replay_survey_with_csv_overwrite(b: Bencher) {
    let f = flight();
    let cfg = Config::embedded_default();
    let out = f._dir.path().join("est.csv");
    b.counter(divan::counter::ItemsCount::new(f.imu_samples))
        .bench(|| {
            black_box(
                run_replay(&f.tlog, &cfg, false, Some(&out), false)
                    .unwrap()
                    .estimates,
            )
        });
}
