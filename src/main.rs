//! The `mavnav` command line: a thin layer that parses arguments and calls the library.

use std::process::ExitCode;

use clap::Parser;
use mavnav::cli::{Cli, Command, init_logging, load_config, run_datapath_command};
use mavnav::estimator::observability::{Condition, analyze_configured};

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(&cli);
    match run(&cli) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::FAILURE
        }
    }
}

fn run(cli: &Cli) -> anyhow::Result<()> {
    let cfg = load_config(cli)?;
    if run_datapath_command(cli, &cfg)? {
        return Ok(());
    }
    match &cli.command {
        Command::Replay {
            file,
            out,
            raw,
            compare,
            summary_json,
        } => {
            let report = mavnav::replay::run_replay(file, &cfg, *raw, out.as_deref(), *compare)?;
            print!("{report}");
            if let Some(p) = summary_json {
                mavnav::output::summary_json::SummaryJson::new(
                    "replay",
                    file.display().to_string(),
                    cli.config.as_ref().map(|c| c.display().to_string()),
                    report.summary.decode.autopilot_family.clone(),
                    &cfg.estimator_options(),
                    &report.counters,
                    &report.aid,
                    (report.gps_resets, report.baro_resets, report.reboots),
                )
                .write(p)?;
                println!("summary written to {}", p.display());
            }
            if let Some(o) = out {
                println!("estimates written to {}", o.display());
            }
            Ok(())
        }
        Command::Demo {
            scenario,
            flavour,
            duration,
            speed,
        } => {
            let sc = mavnav_sitl::Scenario::load(scenario)?;
            let fl: mavnav_sitl::Flavour = flavour.parse().map_err(|e| anyhow::anyhow!("{e}"))?;
            let rt = tokio::runtime::Runtime::new()?;
            eprintln!(
                "demo: mock {fl} autopilot, scenario {} ({:.0} s at {speed}× real time), mavnav on UDP loopback",
                sc.name,
                duration.unwrap_or(sc.duration_s())
            );
            let r = rt.block_on(mavnav::demo::run_demo(
                &cfg, &sc, fl, *speed, *duration, true,
            ))?;
            println!("{}", r.score);
            print!("{}", r.report);
            let e = &r.score.estimates;
            anyhow::ensure!(
                e.odometry + e.vision_position + e.vision_speed > 0,
                "the mock autopilot received no estimate from mavnav over UDP loopback \
                 (see the live run summary above: frames in, samples, estimates, sent)"
            );
            Ok(())
        }
        Command::Sitl {
            scenario,
            flavour,
            connect,
            speed,
            duration,
            record,
            truth,
            list,
        } => {
            if *list {
                for n in mavnav_sitl::list_scenarios() {
                    let sc = mavnav_sitl::Scenario::load(n)?;
                    println!("{n:<14} {:>6.0} s  {}", sc.duration_s(), sc.description);
                }
                return Ok(());
            }
            let mut sc = mavnav_sitl::Scenario::load(scenario)?;
            if let Some(d) = duration {
                sc.duration_s = Some(*d);
            }
            let fl: mavnav_sitl::Flavour = flavour.parse().map_err(|e| anyhow::anyhow!("{e}"))?;
            if let (Some(tlog), Some(truth)) = (record, truth) {
                let s = mavnav_sitl::record(&sc, fl, tlog, truth)?;
                println!(
                    "{}: {:.1} s, {} frames → {}, {} truth rows → {}",
                    sc.name,
                    s.duration_s,
                    s.frames,
                    tlog.display(),
                    s.truth_rows,
                    truth.display()
                );
                return Ok(());
            }
            let rt = tokio::runtime::Runtime::new()?;
            let score = rt.block_on(mavnav_sitl::run_on_link(
                &sc, fl, connect, *speed, *duration,
            ))?;
            println!("{score}");
            Ok(())
        }
        Command::Score {
            estimates,
            truth,
            from,
            to,
        } => {
            let opts = mavnav_sitl::ScoreOptions {
                from_time_usec: from.map(|s| (s * 1e6) as u64),
                to_time_usec: to.map(|s| (s * 1e6) as u64),
            };
            print!("{}", mavnav_sitl::score_csv_with(estimates, truth, &opts)?);
            Ok(())
        }
        Command::Allan {
            file,
            sensor,
            out,
            json,
            rate,
            max_tau,
            raw,
        } => {
            use mavnav::allan::{AllanOptions, AllanSensor, report};
            let sensor = match sensor.as_str() {
                "imu" => AllanSensor::Imu,
                "baro" => AllanSensor::Baro,
                "mag" => AllanSensor::Mag,
                other => anyhow::bail!("--sensor {other}: expected imu, baro or mag"),
            };
            let opts = AllanOptions {
                sensor,
                rate_hz: *rate,
                max_tau_s: *max_tau,
                ..AllanOptions::default()
            };
            let (r, _summary) = mavnav::allan::from_tlog::allan_from_tlog(file, &cfg, *raw, &opts)?;
            if *json {
                println!("{}", report::to_json(&r));
            } else {
                print!("{}", report::summary(&r));
                if let Some(section) = report::imu_config_section(&r) {
                    println!("\n# paste into your mavnav config:\n{section}");
                }
            }
            if let Some(dir) = out {
                for p in report::write_outputs(&r, dir).map_err(anyhow::Error::msg)? {
                    eprintln!("wrote {}", p.display());
                }
            }
            Ok(())
        }
        Command::Noise {
            rate,
            gyro_hf,
            gyro_drift,
            accel_hf,
            accel_drift,
            horizon,
        } => {
            let r = mavnav::noise::run_noise(mavnav::noise::NoiseInputs {
                rate_hz: *rate,
                gyro_max_hf_error_radps: *gyro_hf,
                gyro_max_drift_radps: *gyro_drift,
                accel_max_hf_error_mps2: *accel_hf,
                accel_max_drift_mps2: *accel_drift,
                drift_horizon_s: *horizon,
            })?;
            print!("{}", r.to_toml_section());
            Ok(())
        }
        Command::Check => {
            let o = cfg.estimator_options();
            println!("observability of the linearized error model with the configured sensors");
            print!("{}", analyze_configured(&o, Condition::AtRest));
            print!("{}", analyze_configured(&o, Condition::InMotion));
            print!("{}", analyze_configured(&o, Condition::Flight));
            Ok(())
        }
        Command::Run {
            connect,
            sysid,
            duration,
            record,
            summary_json,
        } => {
            let mut cfg = cfg.clone();
            if let Some(id) = sysid {
                cfg.decode.sysid = *id;
            }
            let rt = tokio::runtime::Runtime::new()?;
            let report = rt.block_on(mavnav::live::run_live(
                &cfg,
                connect,
                mavnav::live::RunLimits {
                    duration: duration.map(std::time::Duration::from_secs_f64),
                    status_to_stderr: true,
                    record: record.clone(),
                    stop_on_signals: true,
                    gps_delay_given: mavnav::config::Config::file_sets(
                        cli.config.as_deref(),
                        "gps",
                        "delay_ms",
                    ),
                    summary_json: summary_json
                        .clone()
                        .map(|p| (p, cli.config.as_ref().map(|c| c.display().to_string()))),
                    ..Default::default()
                },
            ))?;
            print!("{report}");
            Ok(())
        }
        _ => Ok(()),
    }
}
