//! One module per `tbm` subcommand; each parses nothing itself and calls into the libraries.

pub mod bench;
mod bench_loop;
pub mod bus;
pub mod operator;
pub mod run;
mod signals;
pub mod status;
