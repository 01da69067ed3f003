//! `mars-lab`: the lab's commands.

use clap::Parser;
use mars_lab::cli::{Cli, Command};
use std::process::ExitCode;

fn main() -> ExitCode {
    let cli = Cli::parse();
    let mut out = std::io::stdout();
    let done = match &cli.command {
        Command::Compare(a) => mars_lab::compare::run(a, &mut out),
        Command::EvalPerception(a) => mars_lab::eval::run(a, &mut out),
        Command::EvalPaper(a) => mars_lab::paper::run(a, &mut out),
        Command::Cartoon(a) => mars_lab::cartoon::run(a, &mut out),
    };
    match done {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("mars-lab: error: {e:#}");
            ExitCode::from(2)
        }
    }
}
