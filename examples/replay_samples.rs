//! Dev tool: run the estimator on a samples CSV (the `mavnav decode` format)
//! and write the estimates CSV. Useful to isolate the estimator from the
//! decoder: `cargo run --release --example replay_samples -- samples.csv out.csv [config.toml]`.

use std::io::{BufRead, BufReader, BufWriter};

use mavnav::config::Config;
use mavnav::estimator::Estimator;
use mavnav::output::estimates_csv::EstimatesCsv;
use mavnav::sample::{BaroSample, GpsSample, ImuSample, MagSample, Sample};
use nalgebra::Vector3;

fn main() -> anyhow::Result<()> {
    let args: Vec<String> = std::env::args().collect();
    let cfg = Config::load(args.get(3).map(std::path::Path::new))?;
    let mut est = Estimator::new(&cfg.estimator_options());
    let input = BufReader::new(std::fs::File::open(&args[1])?);
    let mut out = EstimatesCsv::new(BufWriter::new(std::fs::File::create(&args[2])?))?;
    for line in input.lines().skip(1) {
        let line = line?;
        let c: Vec<&str> = line.split(',').collect();
        let f = |i: usize| c[i].parse::<f64>().unwrap_or(f64::NAN);
        let opt = |i: usize| c[i].parse::<f64>().ok();
        let t: u64 = c[0].parse()?;
        let s = match c[1] {
            "imu" => Sample::Imu(ImuSample {
                time_us: t,
                accel_mps2: Vector3::new(f(2), f(3), f(4)),
                gyro_radps: Vector3::new(f(5), f(6), f(7)),
                temperature_c: None,
            }),
            "mag" => Sample::Mag(MagSample {
                time_us: t,
                field_gauss: Vector3::new(f(8), f(9), f(10)),
            }),
            "baro" => Sample::Baro(BaroSample {
                time_us: t,
                pressure_pa: f(11),
                temperature_c: None,
            }),
            _ => Sample::Gps(GpsSample {
                time_us: t,
                lat_deg: f(13),
                lon_deg: f(14),
                alt_msl_m: f(15),
                vel_n_mps: f(16),
                vel_e_mps: f(17),
                vel_valid: true,
                h_acc_m: opt(18),
                v_acc_m: opt(19),
                vel_acc_mps: opt(20),
                fix_type: c[21].parse().unwrap_or(0),
                satellites: c[22].parse().ok(),
            }),
        };
        if let Some(e) = est.process(&s) {
            out.write(&e)?;
        }
    }
    eprintln!("{:?}", est.counters);
    for st in est.aid_status() {
        eprintln!(
            "{:>14}: fused {:>6} rejected {:>5}",
            st.name, st.fused, st.rejected
        );
    }
    out.finish()?;
    Ok(())
}
