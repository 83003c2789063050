//! `tbm`: the operator's program for the trunk-bending machine.
//!
//! Without arguments and with a terminal attached it opens the operator UI with the controller
//! beside it (`commands::operator`); without a terminal (CI, pipes) it runs the default protocol
//! (the paper's torque ramp) on the machine, or on the embedded simulated plant when no machine
//! answers. `tbm run` runs a protocol headless,
//! `tbm run --serve` + `tbm ui` is the operator's set-up, `tbm bus ...` are bus tools,
//! `tbm bench ...` print timing numbers.

use std::io::Write as _;
use std::process::ExitCode;

use anyhow::Context as _;
use clap::{Parser, Subcommand};
use controller::executor::ExitCode as RunExit;

mod commands;
mod logging;

/// The trunk-bending machine controller.
#[derive(Debug, Parser)]
#[command(
    name = "tbm",
    version,
    about,
    after_help = "Without a subcommand: with a terminal, the operator UI with the controller beside it \
(on the machine when one answers on a SocketCAN interface, else on the embedded simulated plant); \
without a terminal (CI, a pipe), the default protocol, the paper's torque ramp, headless, on the \
same plant. The protocol files that ship: tbm protocol list."
)]
struct Cli {
    /// The controller instance plain `tbm` runs (and its UI attaches to); a subcommand takes its
    /// own `--instance`.
    #[arg(long, value_parser = ipc::parse_instance, value_name = "NAME")]
    instance: Option<ipc::Instance>,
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
    #[command(after_help = controller::executor::EXIT_CODES_HELP)]
    Run(commands::run::RunArgs),
    /// One look at a running controller: plant, safety state, values, protocol.
    Status {
        /// The controller instance.
        #[arg(long, default_value = "machine", value_parser = ipc::parse_instance)]
        instance: ipc::Instance,
        /// The trials folder to check for trials whose controller died (no outcome written).
        #[arg(long, default_value = "trials", value_name = "DIR")]
        trials: std::path::PathBuf,
    },
    /// The operator's terminal UI, attached to a running `tbm run --serve`.
    Ui {
        /// The controller instance to attach to.
        #[arg(long, default_value = "machine", value_parser = ipc::parse_instance)]
        instance: ipc::Instance,
        /// The control socket of a simulated plant run as its own process (`tbm-sim run
        /// --control PATH`): the keys act as the investigator's hands on its table (default: the
        /// embedded plant's, when the controller has one).
        #[arg(long, value_name = "PATH")]
        plant_control: Option<std::path::PathBuf>,
    },
    /// Fit the passive torque-angle characteristic (eq. 2) of recorded trials and report it.
    Analyze(commands::analyze::AnalyzeArgs),
    /// Write the machine's limits to each drive (0x6072 max torque, 0x607D position limits,
    /// 0x6065 following error window, 0x605A/0x6007 stop behaviour, 0x1016/0x1017 heartbeats),
    /// have it store them (0x1010), read them back after a reset node, and keep a record beside
    /// the bus map that every `tbm run` checks the drives against. No master may run the bus.
    Commission(commands::commission::CommissionArgs),
    /// Check this host for the machine: PREEMPT_RT, CPU isolation, SCHED_FIFO and memlock, SocketCAN,
    /// the CAN interface (up, bitrate, controller state, txqueuelen), its scheduling gaps. Exit
    /// status 1 when something the machine needs is missing.
    Doctor(commands::doctor::DoctorArgs),
    /// The protocol files that ship: list, show NAME, new NAME (the paper's values, commented).
    Protocol {
        #[command(subcommand)]
        command: commands::protocol::ProtocolCommand,
    },
    /// Benchmarks that print their numbers.
    Bench {
        #[command(subcommand)]
        command: commands::bench::BenchCommand,
    },
}

/// Where the terminal UI's own log goes: `<IPC root>/<instance>.ui.log`, private to the user
/// like the root (a log line written to stderr would draw over the screen).
fn ui_log_path(instance: &ipc::Instance) -> Option<std::path::PathBuf> {
    firmware_bridge::bus::ipc_root::ensure(instance.root()).ok()?;
    Some(instance.root().join(format!("{}.ui.log", instance.name())))
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    let ui_instance = match &cli.command {
        Some(Command::Ui { instance, .. }) => Some(instance.clone()),
        None if commands::operator::terminal_attached() => cli
            .instance
            .clone()
            .or_else(|| ipc::Instance::in_default_root(commands::operator::INSTANCE).ok()),
        _ => None,
    };
    let ui_log = ui_instance.as_ref().and_then(ui_log_path);
    let log_len = |p: &std::path::Path| std::fs::metadata(p).map_or(0, |m| m.len());
    let ui_log_len_before = ui_log.as_deref().map_or(0, log_len);
    let log_guard = match ui_log.as_deref().map(logging::init_file) {
        Some(Ok(guard)) => guard,
        _ => logging::init(),
    };
    if cli.instance.is_some() && cli.command.is_some() {
        let _ = writeln!(
            std::io::stderr(),
            "tbm: --instance before a subcommand is plain tbm's; give it after the subcommand \
             (tbm run --instance NAME)"
        );
        return ExitCode::from(2);
    }
    let done = |r: anyhow::Result<()>| r.map(|()| RunExit::Completed);
    let result = match cli.command {
        Some(Command::Bus { command }) => done(commands::bus::run(command)),
        Some(Command::Bench { command }) => done(commands::bench::run(command)),
        Some(Command::Protocol { command }) => done(commands::protocol::run(command)),
        Some(Command::Run(args)) => commands::run::run(args),
        Some(Command::Analyze(args)) => done(commands::analyze::run(args)),
        Some(Command::Doctor(args)) => done(commands::doctor::run(&args)),
        Some(Command::Commission(args)) => done(commands::commission::run(&args)),
        Some(Command::Ui {
            instance,
            plant_control,
        }) => done(
            tui::run_with(tui::UiOptions {
                plant_control,
                ..tui::UiOptions::new(&instance)
            })
            .context("the operator UI's terminal"),
        ),
        Some(Command::Status { instance, trials }) => {
            done(commands::status::run(&instance, &trials))
        }
        // With a terminal: the operator UI, the controller beside it as its own process.
        None if commands::operator::terminal_attached() => {
            done(commands::operator::run(cli.instance))
        }
        // The main job: the default protocol (the paper's torque ramp) on the machine, or on the
        // embedded simulated plant when no machine answers.
        None => commands::run::run(commands::run::default_args(cli.instance)),
    };
    if let Some(path) = ui_log.as_deref() {
        drop(log_guard); // what it queued is written out
        if log_len(path) > ui_log_len_before {
            let _ = writeln!(
                std::io::stderr(),
                "tbm: the UI logged to {}",
                path.display()
            );
        }
    }
    match result {
        Ok(exit) => ExitCode::from(exit.code()),
        Err(e) => {
            eprintln!("tbm: {e:#}");
            ExitCode::FAILURE
        }
    }
}
