//! `tbm` without a subcommand.

/// What `tbm` does with no arguments until the controller loop exists: say so, plainly.
pub fn overview() -> anyhow::Result<()> {
    println!(
        "tbm {}: the controller loop and the embedded simulated plant are not built yet.\n\
         Available now: `tbm bus gateway|dump|replay`, `tbm bench bus`. See README.md.",
        env!("CARGO_PKG_VERSION")
    );
    Ok(())
}
