//! The command line (clap derive): argument shapes and the data-path
//! commands (`decode`, `ports`, `config`). `main.rs` parses [`Cli`], calls
//! [`init_logging`] and [`load_config`], then [`run_datapath_command`]; the
//! `replay` and `run` variants are left to the estimator side (marked below).

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};

use crate::config::Config;
use crate::decode_command::run_decode;
use crate::link::LinkUrl;

#[derive(Debug, Parser)]
#[command(
    name = "mavnav",
    version,
    about = "Hybrid inertial navigation over MAVLink, for a drone's companion computer"
)]
pub struct Cli {
    /// Config file (TOML, merged over the embedded default), or `px4` /
    /// `ardupilot` for a built-in preset.
    #[arg(long, global = true, value_name = "FILE")]
    pub config: Option<PathBuf>,
    /// Log filter in tracing syntax (e.g. `info`, `mavnav=debug`); overrides RUST_LOG.
    #[arg(long, global = true, value_name = "FILTER")]
    pub log: Option<String>,
    #[command(subcommand)]
    pub command: Command,
}

#[derive(Debug, Subcommand)]
pub enum Command {
    /// Decode a tlog into one CSV row per sensor sample (SI units, boot time).
    Decode {
        /// The tlog (`[u64 BE UNIX µs][frame]` records), or a raw MAVLink stream with --raw.
        file: PathBuf,
        /// Where to write the samples CSV.
        #[arg(long, value_name = "CSV")]
        out: PathBuf,
        /// The file is a bare MAVLink byte stream (no timestamps).
        #[arg(long)]
        raw: bool,
    },
    /// List the serial ports of this machine.
    Ports,
    /// Print the effective configuration (embedded default merged with --config).
    Config,
    // ── INTEGRATOR: the estimator side fills these two in (main.rs / estimator). ──
    /// Replay a tlog through the estimator, as fast as possible.
    Replay {
        file: PathBuf,
        /// Estimates CSV to write.
        #[arg(long, value_name = "CSV")]
        out: Option<PathBuf>,
        /// The file is a bare MAVLink byte stream (no timestamps).
        #[arg(long)]
        raw: bool,
        /// Print RMS differences against the autopilot's own estimate
        /// (ATTITUDE / LOCAL_POSITION_NED) recorded in the tlog.
        #[arg(long)]
        compare: bool,
        /// Also write the summary as JSON (preset, autopilot, GPS latency,
        /// IMU rate, rest seconds, resets, per-source counts).
        #[arg(long, value_name = "PATH")]
        summary_json: Option<PathBuf>,
    },
    /// The main job: the mock autopilot and mavnav on UDP loopback, a live
    /// status line, and a score table against the simulator's truth.
    Demo {
        /// Scenario name (see `mavnav sitl --list`) or a scenario TOML file.
        #[arg(long, default_value = "survey")]
        scenario: String,
        /// px4 or ardupilot.
        #[arg(long, default_value = "px4")]
        flavour: String,
        /// Simulated seconds to run (default: the whole scenario).
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
        /// Simulated seconds per wall-clock second.
        #[arg(long, default_value_t = 5.0)]
        speed: f64,
    },
    /// The mock autopilot: on a link, or recorded to a tlog with its truth.
    Sitl {
        /// Scenario name or file.
        #[arg(long, default_value = "survey")]
        scenario: String,
        /// px4 or ardupilot.
        #[arg(long, default_value = "px4")]
        flavour: String,
        /// Link (udpin:HOST:PORT or udpout:HOST:PORT) when running live.
        #[arg(long, default_value = "udpout:127.0.0.1:14540")]
        connect: String,
        /// Simulated seconds per wall-clock second (live).
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Simulated seconds to run.
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
        /// Write the flight as a tlog (as fast as possible, no network) …
        #[arg(long, value_name = "TLOG", requires = "truth")]
        record: Option<PathBuf>,
        /// … and its truth as CSV.
        #[arg(long, value_name = "CSV")]
        truth: Option<PathBuf>,
        /// List the shipped scenarios.
        #[arg(long)]
        list: bool,
    },
    /// Compare an estimates CSV with a truth CSV: accuracy and consistency.
    Score {
        estimates: PathBuf,
        truth: PathBuf,
        /// Score only from this boot time, s …
        #[arg(long, value_name = "S")]
        from: Option<f64>,
        /// … to this boot time, s.
        #[arg(long, value_name = "S")]
        to: Option<f64>,
    },
    /// Allan deviation of a static recording: noise densities, bias
    /// instability, random walks, a plot, and the `[imu]` config section.
    Allan {
        file: PathBuf,
        /// imu, baro or mag.
        #[arg(long, default_value = "imu")]
        sensor: String,
        /// Folder for the curves (CSV) and the log-log plot (SVG).
        #[arg(long, value_name = "DIR")]
        out: Option<PathBuf>,
        /// Print the fitted terms as JSON (SI units) instead of the summary.
        #[arg(long)]
        json: bool,
        /// Sample rate, Hz (default: measured from the data).
        #[arg(long)]
        rate: Option<f64>,
        /// Largest τ wanted, s (refused if the record is too short for it).
        #[arg(long, value_name = "S")]
        max_tau: Option<f64>,
        /// The file is a bare MAVLink byte stream.
        #[arg(long)]
        raw: bool,
    },
    /// Turn "largest error" figures into the `[imu]` noise terms (the notes' 3σ rules).
    Noise {
        /// IMU rate the high-frequency errors were seen at, Hz.
        #[arg(long)]
        rate: f64,
        /// Largest high-frequency gyro error, rad/s.
        #[arg(long)]
        gyro_hf: f64,
        /// Largest gyro bias drift over the horizon, rad/s.
        #[arg(long)]
        gyro_drift: f64,
        /// Largest high-frequency accelerometer error, m/s².
        #[arg(long)]
        accel_hf: f64,
        /// Largest accelerometer bias drift over the horizon, m/s².
        #[arg(long)]
        accel_drift: f64,
        /// Horizon T of the drift figures, s (1/T is the transition frequency).
        #[arg(long, default_value_t = 3600.0)]
        horizon: f64,
    },
    /// Print the observability analysis of the configured filter (at rest, in motion, over a flight).
    Check,
    /// Run live against an autopilot.
    Run {
        /// udpin:HOST:PORT | udpout:HOST:PORT | tcpout:HOST:PORT | serial:DEVICE:BAUD
        #[arg(long, default_value = "udpin:0.0.0.0:14540", value_parser = parse_url)]
        connect: LinkUrl,
        /// Autopilot system id (overrides decode.sysid; default: auto-detect).
        #[arg(long)]
        sysid: Option<u8>,
        /// Stop after this many seconds (default: run until interrupted).
        #[arg(long, value_name = "S")]
        duration: Option<f64>,
        /// Write every received frame to this tlog (replay it with `mavnav replay`).
        #[arg(long, value_name = "FILE")]
        record: Option<std::path::PathBuf>,
        /// Write the end-of-run summary as JSON here (on SIGINT/SIGTERM too).
        #[arg(long, value_name = "PATH")]
        summary_json: Option<PathBuf>,
    },
}

fn parse_url(s: &str) -> Result<LinkUrl, String> {
    s.parse::<LinkUrl>().map_err(|e| e.to_string())
}

/// Logs to stderr (stdout stays for results), filter from `--log`, else
/// RUST_LOG, else `info`; colour only when stderr is a terminal (a file or
/// journald gets plain text).
pub fn init_logging(cli: &Cli) {
    use std::io::IsTerminal;
    let filter = cli
        .log
        .clone()
        .or_else(|| std::env::var("RUST_LOG").ok())
        .unwrap_or_else(|| "info".to_string());
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_new(&filter).unwrap_or_else(|_| "info".into()),
        )
        .with_writer(std::io::stderr)
        .with_ansi(std::io::stderr().is_terminal())
        .with_target(false)
        .try_init();
}

/// The effective config: `--config` over the embedded default.
pub fn load_config(cli: &Cli) -> anyhow::Result<Config> {
    Ok(Config::load(cli.config.as_deref())?)
}

/// Run `decode`, `ports` or `config`. Returns `Ok(false)` for the commands
/// this module does not own (`replay`, `run`).
pub fn run_datapath_command(cli: &Cli, cfg: &Config) -> anyhow::Result<bool> {
    match &cli.command {
        Command::Decode { file, out, raw } => {
            let summary = run_decode(file, out, cfg, *raw)?;
            println!("{summary}");
            println!("  samples written to {}", out.display());
        }
        Command::Ports => {
            let ports = crate::link::list_ports().context("cannot list serial ports")?;
            if ports.is_empty() {
                println!("no serial ports found");
            }
            for p in ports {
                println!("{}\t{}", p.name, p.description);
            }
        }
        Command::Config => print!("{}", cfg.to_toml()),
        _ => return Ok(false),
    }
    Ok(true)
}

#[cfg(test)]
mod tests {
    use super::*;
    use clap::CommandFactory;

    #[test]
    fn cli_is_well_formed() {
        Cli::command().debug_assert();
    }

    #[test]
    fn bad_connect_url_names_the_forms() {
        let e = Cli::try_parse_from(["mavnav", "run", "--connect", "udp:1.2.3.4:5"])
            .unwrap_err()
            .to_string();
        assert!(e.contains("udpin:0.0.0.0:14540"), "{e}");
    }

    #[test]
    fn decode_command_writes_the_csv() {
        let dir = tempfile::tempdir().unwrap();
        let tlog = dir.path().join("s.tlog");
        std::fs::write(&tlog, crate::fixture::synthetic_stream(1, false)).unwrap();
        let out = dir.path().join("s.csv");
        let cli = Cli::try_parse_from([
            "mavnav",
            "decode",
            tlog.to_str().unwrap(),
            "--out",
            out.to_str().unwrap(),
        ])
        .unwrap();
        let cfg = load_config(&cli).unwrap();
        assert!(run_datapath_command(&cli, &cfg).unwrap());
        let text = std::fs::read_to_string(out).unwrap();
        assert_eq!(text.lines().count(), 1 + 200 + 50 + 25 + 5);
    }
}
