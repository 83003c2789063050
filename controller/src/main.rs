//! `tbm`: the operator's program for the trunk-bending machine.
//!
//! Subcommands today: `bus` (gateway, dump, replay) and `bench bus`. The real-time loop, the
//! protocols and the simulated plant follow (see README).

use std::process::ExitCode;

use clap::{Parser, Subcommand};

mod commands;
mod logging;

/// The trunk-bending machine controller.
#[derive(Debug, Parser)]
#[command(name = "tbm", version, about)]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
}

#[derive(Debug, Subcommand)]
enum Command {
    /// Tools for a CAN bus: socketcand gateway, dump, replay.
    Bus {
        #[command(subcommand)]
        command: commands::bus::BusCommand,
    },
    /// Run a protocol headless (default: the paper's torque ramp on the simulated plant).
    Run(commands::run::RunArgs),
    /// Benchmarks that print their numbers.
    Bench {
        #[command(subcommand)]
        command: commands::bench::BenchCommand,
    },
}

fn main() -> ExitCode {
    logging::init();
    let cli = Cli::parse();
    let result = match cli.command {
        Some(Command::Bus { command }) => commands::bus::run(command),
        Some(Command::Bench { command }) => commands::bench::run(command),
        Some(Command::Run(args)) => commands::run::run(args),
        None => commands::status::overview(),
    };
    match result {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            eprintln!("tbm: {e:#}");
            ExitCode::FAILURE
        }
    }
}
