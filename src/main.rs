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
        } => {
            let report = mavnav::replay::run_replay(file, &cfg, *raw, out.as_deref(), *compare)?;
            print!("{report}");
            if let Some(o) = out {
                println!("estimates written to {}", o.display());
            }
            Ok(())
        }
        Command::Check => {
            let o = cfg.estimator_options();
            println!("observability of the linearized error model with the configured sensors");
            print!("{}", analyze_configured(&o, Condition::AtRest));
            print!("{}", analyze_configured(&o, Condition::InMotion));
            Ok(())
        }
        Command::Run { .. } => anyhow::bail!("`run` is not wired yet"),
        _ => Ok(()),
    }
}
