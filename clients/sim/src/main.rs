//! `mars-sim`: the simulated robot on a running `mars serve`.

use clap::Parser;
use std::process::ExitCode;

/// A simulated robot that pulls, executes and acks the commands of a MARS
/// server.
#[derive(Debug, Parser)]
#[command(name = "mars-sim", version)]
struct Cli {
    #[command(flatten)]
    robot: mars_sim::robot::RobotArgs,
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match mars_sim::robot::run(&cli.robot, &mut std::io::stdout()) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mars-sim: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
