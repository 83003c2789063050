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
}

impl ProtocolError {
    /// The key an [`ProtocolError::Invalid`] names (`None` for a parse error).
    pub fn key(&self) -> Option<&str> {
        match self {
            ProtocolError::Parse(_) => None,
            ProtocolError::Invalid { key, .. } => Some(key),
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
