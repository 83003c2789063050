//! The operator's terminal UI: a separate process from the real-time loop, talking to it over
//! the controller's IPC (the [`ipc`] crate): it shows the [`LiveState`](ipc::LiveState)s and
//! sends operator commands with the session token. The only crate that depends on ratatui.
//!
//! Pure core, thin shell: [`app`] is the state machine (keys, live states and replies in,
//! [`UiAction`]s out), [`view`] renders it into a ratatui frame, [`shell`] owns the terminal,
//! the IPC endpoints and the clock. The stop key (Space or Esc) works on every screen.
//!
//! Words: a *screen* is one tab (live, set-up, protocol, trials, log); a *branch* is the
//! flexion or extension half of the current cycle in the torque-angle chart.

#![deny(missing_docs)]

pub mod app;
pub mod field_edit;
pub mod form;
pub mod history;
pub mod limits;
pub mod plot;
pub mod refusal;
pub mod rehearsal;
pub mod shell;
pub mod subject_form;
pub mod trials;
pub mod view;

#[cfg(test)]
mod tests;

pub use app::{App, Command, Key, Link, Reply, Screen, UiAction};
pub use shell::{UiOptions, run, run_with};
