//! The `mars` binary: the command-line interface to MARS.

use anyhow::Context;
use clap::Parser;
use mars_server::cli;
use mars_server::cmd::{analyze, backup, serve};
use std::process::ExitCode;

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("warn")),
        )
        .with_writer(std::io::stderr)
        .init();
    let args = cli::Cli::parse();
    match run(args) {
        Ok(code) => code,
        Err(e) => {
            eprintln!("mars: error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn run(args: cli::Cli) -> anyhow::Result<ExitCode> {
    match args.command {
        cli::Command::Analyze(a) => analyze::run(&a),
        cli::Command::Serve(a) => serve::serve(&a),
        cli::Command::AddRobot(a) => serve::add_robot(&a),
        cli::Command::CreateAdmin(a) => serve::create_admin(&a),
        cli::Command::Unlock(a) => serve::unlock(&a),
        cli::Command::Worker(a) => serve::worker(&a),
        cli::Command::Backup(a) => backup::backup(&a),
        cli::Command::Restore(a) => backup::restore(&a),
        cli::Command::Export(a) => backup::export(&a),
        cli::Command::AttachSite(a) => {
            let exe = std::env::current_exe().context("finding this binary")?;
            let n = mars_server::bundle::attach(&exe, &a.site, &a.out)?;
            println!(
                "mars: {} carries the {n} files of {}",
                a.out.display(),
                a.site.display()
            );
            Ok(ExitCode::SUCCESS)
        }
        cli::Command::Doctor(a) => {
            let rt = tokio::runtime::Builder::new_current_thread()
                .enable_all()
                .build()?;
            Ok(mars_server::cmd::doctor::print(
                &rt.block_on(mars_server::cmd::doctor::examine(&a)),
            ))
        }
    }
}
