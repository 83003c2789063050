//! Why a protocol file or a subject set-up was refused: [`ProtocolError`], and the checks that
//! produce it, each naming the key it refuses.

use thiserror::Error;

/// A protocol that cannot be built: the file does not parse, or a value is out of its bounds.
#[derive(Debug, Clone, PartialEq, Error)]
pub enum ProtocolError {
    /// The TOML text is not a protocol description (syntax, unknown key, wrong type).
    #[error("protocol file: {0}")]
    Parse(String),
    /// A value is out of its bounds.
    #[error("`{key}` = {value}: {reason}")]
    Invalid {
        /// The refused key, with its protocol or table as prefix (e.g. `cyclic_flexion.velocity_deg_s`).
        key: String,
        /// The refused value as written.
        value: String,
        /// Why it is refused.
        reason: String,
    },
    /// A value of the subject's set-up is missing or out of its bounds: said in the operator's
    /// words, with where to set it.
    #[error("{field}{}: {reason}; {}", value_words(*.value), .field.remedy())]
    Subject {
        /// The set-up value refused.
        field: SubjectField,
        /// Its value, deg (`None`: not set).
        value: Option<f64>,
        /// Why it is refused.
        reason: String,
    },
}

fn value_words(value: Option<f64>) -> String {
    match value {
        Some(v) => format!(" {v:.1} deg"),
        None => " not set".into(),
    }
}

/// A value of the subject's set-up ([`super::SubjectSetup`]), as the operator knows it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum SubjectField {
    /// The neutral posture's angle A.
    Neutral,
    /// The flexion extreme of the ROM on angle A.
    RomFlexion,
    /// The extension extreme of the ROM on angle A.
    RomExtension,
    /// The angle B that fits the subject's length.
    LengthB,
}

impl SubjectField {
    /// The set-up's field (as `trial.json` stores it), prefixed `subject.`.
    pub fn key(self) -> &'static str {
        match self {
            Self::Neutral => "subject.neutral_angle_a_deg",
            Self::RomFlexion => "subject.rom_flexion_angle_a_deg",
            Self::RomExtension => "subject.rom_extension_angle_a_deg",
            Self::LengthB => "subject.length_b_deg",
        }
    }

    /// The `tbm run` option that sets it.
    pub fn cli_option(self) -> &'static str {
        match self {
            Self::Neutral => "--neutral-deg",
            Self::RomFlexion => "--rom-flexion-deg",
            Self::RomExtension => "--rom-extension-deg",
            Self::LengthB => "--length-b-deg",
        }
    }

    /// What to do about it, in the UI and on the command line.
    pub fn remedy(self) -> String {
        let ui = match self {
            Self::Neutral => "mark it in idle (Setup: N)",
            Self::RomFlexion | Self::RomExtension => "record the ROM in idle (Setup: B, move, E)",
            Self::LengthB => "type B's target for the subject's length (Setup: G)",
        };
        format!("{ui} or give {}", self.cli_option())
    }
}

impl std::fmt::Display for SubjectField {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            Self::Neutral => "neutral angle A",
            Self::RomFlexion => "ROM flexion extreme",
            Self::RomExtension => "ROM extension extreme",
            Self::LengthB => "angle B for the subject's length",
        })
    }
}

impl ProtocolError {
    /// The key an [`ProtocolError::Invalid`] names (`None` for a parse error).
    pub fn key(&self) -> Option<&str> {
        match self {
            ProtocolError::Parse(_) => None,
            ProtocolError::Invalid { key, .. } => Some(key),
            ProtocolError::Subject { field, .. } => Some(field.key()),
        }
    }

    pub(crate) fn subject(
        field: SubjectField,
        value: Option<f64>,
        reason: impl Into<String>,
    ) -> Self {
        ProtocolError::Subject {
            field,
            value,
            reason: reason.into(),
        }
    }

    pub(crate) fn invalid(
        key: &str,
        value: impl std::fmt::Display,
        reason: impl Into<String>,
    ) -> Self {
        ProtocolError::Invalid {
            key: key.to_owned(),
            value: value.to_string(),
            reason: reason.into(),
        }
    }
}

/// `value` is finite and in `(0, max]`.
pub(crate) fn positive_at_most(key: &str, value: f64, max: f64) -> Result<f64, ProtocolError> {
    if !value.is_finite() {
        return Err(ProtocolError::invalid(
            key,
            value,
            "must be a finite number",
        ));
    }
    if value <= 0.0 {
        return Err(ProtocolError::invalid(key, value, "must be greater than 0"));
    }
    if value > max {
        return Err(ProtocolError::invalid(
            key,
            value,
            format!("must be at most {max}"),
        ));
    }
    Ok(value)
}

/// `value` is finite and in `[min, max]`.
pub(crate) fn within(key: &str, value: f64, min: f64, max: f64) -> Result<f64, ProtocolError> {
    if !value.is_finite() {
        return Err(ProtocolError::invalid(
            key,
            value,
            "must be a finite number",
        ));
    }
    if value < min || value > max {
        return Err(ProtocolError::invalid(
            key,
            value,
            format!("must be within {min}..={max}"),
        ));
    }
    Ok(value)
}

/// `value` is finite and in `[0, max]`.
pub(crate) fn non_negative_at_most(key: &str, value: f64, max: f64) -> Result<f64, ProtocolError> {
    within(key, value, 0.0, max)
}

/// `value` is finite.
pub(crate) fn finite(key: &str, value: f64) -> Result<f64, ProtocolError> {
    if value.is_finite() {
        Ok(value)
    } else {
        Err(ProtocolError::invalid(
            key,
            value,
            "must be a finite number",
        ))
    }
}

/// `value` is in `1..=max`.
pub(crate) fn count(key: &str, value: u32, max: u32) -> Result<u32, ProtocolError> {
    if value == 0 || value > max {
        return Err(ProtocolError::invalid(
            key,
            value,
            format!("must be within 1..={max}"),
        ));
    }
    Ok(value)
}
