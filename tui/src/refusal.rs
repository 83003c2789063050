//! [`Refusal`]: why a form does not take a typed value, in the operator's words.

use protocols::protocol::ProtocolError;
use safety::BeyondLimits;

use crate::form::one_line;

/// Why a form refuses a value (shown under the field and in the footer as its `Display`).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum Refusal {
    /// Enter with no field selected.
    #[error("no field selected")]
    NoField,
    /// The text is not a TOML value.
    #[error("`{0}` is not a value (a number, \"text\" or {{ .. }})")]
    NotAValue(String),
    /// A field that takes a whole number got something else.
    #[error("{label}: {text:?} is not a whole number")]
    NotAWholeNumber {
        /// The field as the screen names it.
        label: String,
        /// What was typed.
        text: String,
    },
    /// A field that takes a number got something else.
    #[error("{label}: {text:?} is not a number")]
    NotANumber {
        /// The field as the screen names it.
        label: String,
        /// What was typed.
        text: String,
    },
    /// A field the controller has not told yet.
    #[error("{label} is not known: reload from the controller (D)")]
    NotKnown {
        /// The field as the screen names it.
        label: String,
    },
    /// A value out of its bounds.
    #[error("{label} = {value}: {reason}")]
    OutOfBounds {
        /// The field as the screen names it.
        label: String,
        /// The value.
        value: String,
        /// The bound it breaks.
        reason: String,
    },
    /// A field's value refused by the check of the file it goes to.
    #[error("{label}: {message}")]
    Field {
        /// The field as the screen names it.
        label: String,
        /// What is wrong with the value.
        message: String,
    },
    /// The protocol's own check refused the parameters.
    #[error("{}", one_line(&.0.to_string()))]
    Protocol(ProtocolError),
    /// The protocol asks more than the limits in force allow.
    #[error(transparent)]
    Demands(BeyondLimits),
    /// The limits' own check refused them (not a single field's bound).
    #[error(transparent)]
    Limits(safety::LimitsError),
    /// The subjects file's check refused the row.
    #[error(transparent)]
    Subject(analysis::subjects::SubjectsError),
    /// The form's own TOML did not read back (a defect, reported rather than hidden).
    #[error("the form's TOML: {0}")]
    FormToml(String),
}
