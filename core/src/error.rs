//! Errors a user can act on.

/// A scene that cannot be run, with the key at fault and the allowed values.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// The file is not valid TOML, or does not match the scene's shape
    /// (unknown key, wrong type, unknown name).
    #[error("{0}")]
    Parse(String),
    /// A value outside its allowed range.
    #[error("{key} = {value}: {allowed}")]
    Invalid {
        /// Dotted key, e.g. `law.e`.
        key: String,
        /// The value given.
        value: String,
        /// What is allowed, and why.
        allowed: String,
    },
    /// A combination of values that cannot be run.
    #[error("{0}")]
    Unrunnable(String),
}

impl ConfigError {
    /// An out-of-range value.
    pub fn invalid(key: &str, value: impl std::fmt::Display, allowed: impl Into<String>) -> Self {
        Self::Invalid {
            key: key.to_string(),
            value: value.to_string(),
            allowed: allowed.into(),
        }
    }
}

/// Check that `value` is finite and strictly positive.
pub fn positive(key: &str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value > 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::invalid(
            key,
            value,
            "must be a finite number > 0",
        ))
    }
}

/// Check that a coefficient of restitution is in (0, 1].
pub fn restitution(key: &str, value: f64) -> Result<f64, ConfigError> {
    if value > 0.0 && value <= 1.0 {
        Ok(value)
    } else {
        Err(ConfigError::invalid(key, value, "must be in (0, 1]"))
    }
}

/// Check that `value` is finite and not negative.
pub fn non_negative(key: &str, value: f64) -> Result<f64, ConfigError> {
    if value.is_finite() && value >= 0.0 {
        Ok(value)
    } else {
        Err(ConfigError::invalid(
            key,
            value,
            "must be a finite number >= 0",
        ))
    }
}
