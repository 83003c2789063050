//! A `tbm` built without the `embedded-plant` feature has no simulated plant inside: it says so
//! where it would have started one, and the operator starts `tbm-sim` instead.

/// Why the embedded plant did not start.
#[derive(Debug, thiserror::Error)]
pub enum PlantError {
    /// This binary was built without it.
    #[error(
        "this tbm was built without the simulated plant (cargo feature `embedded-plant`): \
         start `tbm-sim run --bus virtual:NAME` and pass `--bus virtual:NAME`"
    )]
    NotBuiltIn,
}

/// The embedded plant of a build that has none.
pub struct EmbeddedPlant {
    /// The bus it would be attached to.
    pub url: String,
}

impl EmbeddedPlant {
    /// Always refused: the plant is not in this build.
    pub fn start(_url: &str, _lockstep: bool, _subject: &str) -> Result<Self, PlantError> {
        Err(PlantError::NotBuiltIn)
    }

    /// Nothing runs, so nothing reports.
    pub fn stop(self) -> Option<()> {
        None
    }
}
