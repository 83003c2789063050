//! `tbm protocol list|show NAME|new NAME`: the protocol files that ship
//! ([`protocols::examples`]), to read and to start one's own from.

use std::io::Write as _;
use std::path::PathBuf;

use anyhow::{Context, bail};
use clap::Subcommand;
use protocols::examples::{EXAMPLES, example, summary};

/// The protocol files.
#[derive(Debug, Subcommand)]
pub enum ProtocolCommand {
    /// The protocols, each with what it is.
    List,
    /// Print a protocol's file (the paper's values, with comments citing it).
    Show {
        /// The protocol (`tbm protocol list`).
        name: String,
    },
    /// Write a protocol's file to edit and run (`tbm run FILE`); never overwrites.
    New {
        /// The protocol (`tbm protocol list`).
        name: String,
        /// Where to write it (default: NAME.toml here).
        #[arg(long, value_name = "FILE")]
        out: Option<PathBuf>,
    },
}

fn known(name: &str) -> anyhow::Result<&'static str> {
    match example(name) {
        Some(text) => Ok(text),
        None => {
            let names: Vec<_> = EXAMPLES.iter().map(|(n, _)| *n).collect();
            bail!("no protocol {name:?}; there are: {}", names.join(", "))
        }
    }
}

/// Run a protocol subcommand.
pub fn run(cmd: ProtocolCommand) -> anyhow::Result<()> {
    let mut out = std::io::stdout().lock();
    match cmd {
        ProtocolCommand::List => {
            for (name, text) in EXAMPLES {
                writeln!(out, "{name:<15} {}", summary(text))?;
            }
        }
        ProtocolCommand::Show { name } => write!(out, "{}", known(&name)?)?,
        ProtocolCommand::New { name, out: path } => {
            let text = known(&name)?;
            let path = path.unwrap_or_else(|| PathBuf::from(format!("{name}.toml")));
            let mut file = std::fs::OpenOptions::new()
                .write(true)
                .create_new(true)
                .open(&path)
                .with_context(|| {
                    format!("cannot create {} (it is not overwritten)", path.display())
                })?;
            file.write_all(text.as_bytes())
                .with_context(|| format!("cannot write {}", path.display()))?;
            writeln!(
                out,
                "wrote {}: edit it, then `tbm run {}`",
                path.display(),
                path.display()
            )?;
        }
    }
    Ok(())
}
