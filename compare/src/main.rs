//! `mavnav-compare`: mavnav's estimator side by side with `fusion-nav` 0.1 on
//! the same decoded samples, in one run. Writes `DIR/mavnav.csv` and
//! `DIR/fusion_nav.csv` (both in the estimates CSV format) and prints each
//! estimator's processing time and IMU samples/s. A report, not a test: the
//! timing covers each estimator's own calls only (not reading or writing).
//!
//! Dev-only workspace member (not a default member), so the normal build never
//! compiles fusion-nav: `cargo run --release -p mavnav-compare -- SAMPLES.csv --out-dir DIR`.

mod fusion;
mod samples_csv;

use std::fs::File;
use std::io::{BufReader, BufWriter};
use std::path::{Path, PathBuf};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use mavnav::config::Config;
use mavnav::estimator::{Estimate, Estimator};
use mavnav::output::estimates_csv::EstimatesCsv;
use mavnav::sample::Sample;

use crate::fusion::{FusionNav, FusionSetup, ImuFigures};

#[derive(Parser)]
#[command(about = "Run mavnav and fusion-nav on the same samples CSV and compare")]
struct Args {
    /// Decoded samples CSV (`mavnav decode` / tlog2samples.py format).
    samples: PathBuf,
    /// Where mavnav.csv and fusion_nav.csv are written (created if missing).
    #[arg(long)]
    out_dir: PathBuf,
    /// mavnav configuration (TOML); the embedded default when absent.
    #[arg(long)]
    config: Option<PathBuf>,
    /// GNSS receiver delay for both estimators, ms (default: the config's `gps.delay_ms`).
    #[arg(long)]
    gps_delay_ms: Option<f64>,
    /// Time each estimator this many times (fresh instances; only the first run's
    /// estimates are written) and report the median: the machine is shared.
    #[arg(long, default_value_t = 1)]
    repeat: usize,
    /// IMU noise figures for fusion-nav: mavnav's `[imu]` section, or its own defaults.
    #[arg(long, value_enum, default_value_t = FusionImu::Mavnav)]
    fusion_imu: FusionImu,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum FusionImu {
    Mavnav,
    Own,
}

/// How many skipped-row messages are printed before only counting.
const SKIPPED_SHOWN: usize = 5;

fn main() -> anyhow::Result<()> {
    let args = Args::parse();
    let cfg = Config::load(args.config.as_deref())?;
    let mut opts = cfg.estimator_options();
    if let Some(d) = args.gps_delay_ms {
        anyhow::ensure!(d.is_finite() && d >= 0.0, "--gps-delay-ms {d}: must be ≥ 0");
        opts.gps.delay_ms = d;
    }

    let read = samples_csv::read(BufReader::new(
        File::open(&args.samples).with_context(|| format!("open {}", args.samples.display()))?,
    ))
    .with_context(|| format!("read {}", args.samples.display()))?;
    for e in read.skipped.iter().take(SKIPPED_SHOWN) {
        eprintln!("{}: skipped {e}", args.samples.display());
    }
    if !read.skipped.is_empty() {
        eprintln!(
            "{}: {} malformed rows skipped",
            args.samples.display(),
            read.skipped.len()
        );
    }
    let samples = read.samples;
    let imu_rate_hz = imu_rate_hz(&samples);
    std::fs::create_dir_all(&args.out_dir)
        .with_context(|| format!("create {}", args.out_dir.display()))?;

    anyhow::ensure!(args.repeat >= 1, "--repeat must be at least 1");
    let first_fix = samples.iter().find_map(|s| match s {
        Sample::Gps(g) if g.fix_type >= opts.gps.min_fix_type => Some(*g),
        _ => None,
    });
    let figures = match args.fusion_imu {
        FusionImu::Mavnav => ImuFigures::Mavnav,
        FusionImu::Own => ImuFigures::Own,
    };
    let setup = FusionSetup::from_mavnav(&opts, first_fix.as_ref(), figures);

    // The first run of each writes its CSV; repeats (fresh instances) alternate
    // between the two so a load change on the shared machine hits both alike.
    let mut est = Estimator::new(&opts);
    let (t, mav_rows) = run(&samples, Some(&args.out_dir.join("mavnav.csv")), |s| {
        est.process(s)
    })?;
    let mut mav_times = vec![t];
    let mut fnav = FusionNav::new(setup.clone(), imu_rate_hz)?;
    let (t, fn_rows) = run(&samples, Some(&args.out_dir.join("fusion_nav.csv")), |s| {
        fnav.process(s)
    })?;
    let mut fn_times = vec![t];
    for _ in 1..args.repeat {
        let mut again = Estimator::new(&opts);
        mav_times.push(run(&samples, None, |s| again.process(s))?.0);
        let mut again = FusionNav::new(setup.clone(), imu_rate_hz)?;
        fn_times.push(run(&samples, None, |s| again.process(s))?.0);
    }
    let (mav_time, fn_time) = (median(mav_times), median(fn_times));

    println!("mavnav: {:?}", est.counters);
    for st in est.aid_status() {
        println!(
            "  {:>14}: fused {:>6} rejected {:>5}",
            st.name, st.fused, st.rejected
        );
    }
    print_fusion_summary(&fnav);

    let imu = samples
        .iter()
        .filter(|s| matches!(s, Sample::Imu(_)))
        .count() as f64;
    println!(
        "\nIMU samples: {imu} (≈{imu_rate_hz:.0} Hz); time = median of {} run(s)",
        args.repeat
    );
    println!(
        "{:<11} {:>9} {:>10} {:>14}",
        "estimator", "rows", "time_s", "imu_samples/s"
    );
    for (name, t, rows) in [
        ("mavnav", mav_time, mav_rows),
        ("fusion-nav", fn_time, fn_rows),
    ] {
        println!(
            "{name:<11} {rows:>9} {:>10.3} {:>14.0}",
            t.as_secs_f64(),
            imu / t.as_secs_f64()
        );
    }
    println!(
        "speed ratio mavnav/fusion-nav (samples/s): {:.3}",
        fn_time.as_secs_f64() / mav_time.as_secs_f64()
    );
    Ok(())
}

/// Feeds every sample to `step`, timing only `step`; writes its estimates to
/// `out` when given. Returns the time spent in `step` and the estimates made.
fn run(
    samples: &[Sample],
    out: Option<&Path>,
    mut step: impl FnMut(&Sample) -> Option<Estimate>,
) -> anyhow::Result<(Duration, u64)> {
    let mut csv = match out {
        Some(p) => {
            let file = File::create(p).with_context(|| format!("create {}", p.display()))?;
            Some((EstimatesCsv::new(BufWriter::new(file))?, p))
        }
        None => None,
    };
    let mut busy = Duration::ZERO;
    let mut rows = 0;
    for s in samples {
        let t0 = Instant::now();
        let e = step(s);
        busy += t0.elapsed();
        if let Some(e) = e {
            rows += 1;
            if let Some((w, p)) = csv.as_mut() {
                w.write(&e)
                    .with_context(|| format!("write {}", p.display()))?;
            } else {
                std::hint::black_box(e);
            }
        }
    }
    if let Some((w, _)) = csv {
        w.finish()?;
    }
    Ok((busy, rows))
}

fn median(mut v: Vec<Duration>) -> Duration {
    v.sort_unstable();
    v[v.len() / 2]
}

/// Median IMU interval → rate (sizes fusion-nav's initialization window).
fn imu_rate_hz(samples: &[Sample]) -> f64 {
    let mut dts: Vec<u64> = samples
        .iter()
        .filter_map(|s| match s {
            Sample::Imu(i) => Some(i.time_us),
            _ => None,
        })
        .collect::<Vec<_>>()
        .windows(2)
        .filter_map(|w| w[1].checked_sub(w[0]).filter(|d| *d > 0))
        .take(2000)
        .collect();
    dts.sort_unstable();
    dts.get(dts.len() / 2).map_or(200.0, |d| 1e6 / *d as f64)
}

fn print_fusion_summary(f: &FusionNav) {
    let su = f.setup();
    let st = &f.stats;
    println!(
        "fusion-nav: imu {} not_propagated {} initialized_at {:?} s ({})",
        st.imu_samples,
        st.not_propagated,
        st.initialized_at_us.map(|t| t as f64 * 1e-6),
        if st.static_start { "static" } else { "coarse" }
    );
    println!(
        "  setup: gps delay {:.0} ms, σ floors pos {} m vel {} m/s, baro σ {} m, mag σ_B {} G, \
         mag every {} ms, gravity {:.4}, imu {:?}, init bias σ gyro {} accel {}",
        su.gps_delay_s * 1e3,
        su.gps_min_pos_std_m,
        su.gps_min_vel_std_mps,
        su.baro_noise_m,
        su.mag_noise_gauss,
        su.mag_period_us / 1000,
        su.config.gravity,
        su.config.imu,
        su.config.init.sigma_gyro_bias.as_rad_per_s(),
        su.config.init.sigma_accel_bias.as_m_per_s2()
    );
    for (name, c) in [
        ("gnss_position", st.gnss_horizontal),
        ("gnss_height", st.gnss_height),
        ("gnss_velocity", st.gnss_velocity),
        ("baro", st.baro),
        ("mag_heading", st.mag),
    ] {
        println!(
            "  {name:>14}: accepted {:>6} rejected {:>5} reset {:>3} refused {:>5}",
            c.accepted, c.rejected, c.reset, c.refused
        );
    }
}
