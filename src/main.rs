//! The `foftsim` binary: `foftsim [serve]` runs the HTTP service, `foftsim simulate` runs one spec,
//! `foftsim dynamics` prints a URDF model's dynamics at one state.

use std::process::ExitCode;

use anyhow::Context;
use clap::Parser;
use foftsim::config::{Cli, Command, Config};
use foftsim::startup::Application;
use foftsim::telemetry;

fn main() -> anyhow::Result<ExitCode> {
    match Cli::parse().into_command() {
        Command::Simulate(cmd) => {
            let code = foftsim::cli::simulate(&cmd)?;
            Ok(ExitCode::from(u8::try_from(code).unwrap_or(1)))
        }
        Command::Dynamics(cmd) => {
            let code = foftsim::dynamics::dynamics(&cmd)?;
            Ok(ExitCode::from(u8::try_from(code).unwrap_or(1)))
        }
        Command::Study(cmd) => {
            let code = foftsim::cli::study(&cmd)?;
            Ok(ExitCode::from(u8::try_from(code).unwrap_or(1)))
        }
        Command::Worker(args) => {
            telemetry::init_subscriber(telemetry::DEFAULT_FILTER);
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .thread_name("foftsim-worker")
                .build()
                .context("starting the async runtime")?;
            let stats = runtime.block_on(foftsim::startup::run_worker(args))?;
            println!("{}", serde_json::to_string(&stats).context("the worker's counters")?);
            Ok(ExitCode::SUCCESS)
        }
        Command::Serve(args) => {
            telemetry::init_subscriber(telemetry::DEFAULT_FILTER);
            if let Err(why) = args.check() {
                // A usage error, as clap's own: exit status 2.
                eprintln!("error: {why}");
                return Ok(ExitCode::from(2));
            }
            let cfg = Config::from(args);
            let runtime = tokio::runtime::Builder::new_multi_thread()
                .enable_all()
                .thread_name("foftsim-async")
                .build()
                .context("starting the async runtime")?;
            runtime.block_on(async {
                let app = Application::build(cfg).await?;
                app.run_until_stopped().await
            })?;
            Ok(ExitCode::SUCCESS)
        }
    }
}
