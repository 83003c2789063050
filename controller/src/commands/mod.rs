//! One module per `tbm` subcommand; each parses nothing itself and calls into the libraries.

pub mod analyze;
pub mod bench;
mod bench_loop;
mod bench_machine;
pub mod bus;
pub mod commission;
mod cyclictest;
pub mod doctor;
pub mod operator;
pub mod protocol;
pub mod run;
mod signals;
pub mod status;
