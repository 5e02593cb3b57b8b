//! `mavnav-sitl`: the mock autopilot on its own (the `mavnav` binary offers
//! the same through `mavnav sitl` / `mavnav score`). Thin: parses arguments
//! and calls the library.

use std::path::PathBuf;

use anyhow::Context;
use clap::{Parser, Subcommand};
use mavnav_sitl::{Flavour, LinkEndpoint, RunOptions, Scenario, list_scenarios};

#[derive(Parser)]
#[command(version, about = "Mock PX4 / ArduPilot autopilot with known truth")]
struct Cli {
    #[command(subcommand)]
    cmd: Cmd,
}

#[derive(Subcommand)]
enum Cmd {
    /// List the shipped scenarios.
    List,
    /// Write a flight as a tlog and its truth as CSV, as fast as possible.
    Record {
        /// Scenario name or TOML file.
        #[arg(long, default_value = "survey")]
        scenario: String,
        /// px4 or ardupilot.
        #[arg(long, default_value = "px4")]
        flavour: Flavour,
        /// Output tlog.
        #[arg(long)]
        tlog: PathBuf,
        /// Output truth CSV.
        #[arg(long)]
        truth: PathBuf,
    },
    /// Run on a UDP link, in real time or faster.
    Run {
        /// Scenario name or TOML file.
        #[arg(long, default_value = "survey")]
        scenario: String,
        /// px4 or ardupilot.
        #[arg(long, default_value = "px4")]
        flavour: Flavour,
        /// udpout:HOST:PORT (send to the companion) or udpin:HOST:PORT (wait for it).
        #[arg(long, default_value = "udpout:127.0.0.1:14540")]
        connect: String,
        /// Simulated seconds per second.
        #[arg(long, default_value_t = 1.0)]
        speed: f64,
        /// Stop after this many simulated seconds.
        #[arg(long)]
        duration: Option<f64>,
    },
    /// Score an estimates CSV against a truth CSV.
    Score { estimates: PathBuf, truth: PathBuf },
}

fn main() -> anyhow::Result<()> {
    match Cli::parse().cmd {
        Cmd::List => {
            for n in list_scenarios() {
                let sc = Scenario::load(n)?;
                println!("{n:<10} {:>6.0} s  {}", sc.duration_s(), sc.description);
            }
        }
        Cmd::Record {
            scenario,
            flavour,
            tlog,
            truth,
        } => {
            let sc = Scenario::load(&scenario)?;
            let s = mavnav_sitl::record(&sc, flavour, &tlog, &truth)?;
            println!(
                "{}: {:.1} s, {} frames ({} bytes) → {}, {} truth rows → {}",
                sc.name,
                s.duration_s,
                s.frames,
                s.tlog_bytes,
                tlog.display(),
                s.truth_rows,
                truth.display()
            );
        }
        Cmd::Run {
            scenario,
            flavour,
            connect,
            speed,
            duration,
        } => {
            let sc = Scenario::load(&scenario)?;
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()
                .context("starting the async runtime")?;
            let score = rt.block_on(async {
                let ep = LinkEndpoint::open(&connect).await?;
                eprintln!("mock {flavour} on {} ({connect})", ep.local_addr()?);
                let (tx, mut rx) = tokio::sync::watch::channel(mavnav_sitl::LiveScore::default());
                let printer = tokio::spawn(async move {
                    while rx.changed().await.is_ok() {
                        let s = rx.borrow().clone();
                        eprint!("\r{}", s.status_line());
                    }
                });
                let opts = RunOptions {
                    speed,
                    duration_s: duration,
                    status: Some(tx),
                    ..RunOptions::default()
                };
                let r = mavnav_sitl::run_on_endpoint(&sc, flavour, ep, opts).await;
                printer.abort();
                r
            })?;
            eprintln!();
            println!("{score}");
        }
        Cmd::Score { estimates, truth } => {
            print!("{}", mavnav_sitl::score_csv(&estimates, &truth)?);
        }
    }
    Ok(())
}
