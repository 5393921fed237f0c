//! Checks a receiver runs on what it reads before trusting it.

use core::fmt;

/// Why a message was rejected: which field, and what was wrong with it.
#[derive(Debug, Clone, PartialEq)]
pub struct ValidationError {
    pub field: String,
    pub reason: String,
}

impl ValidationError {
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }
}

impl fmt::Display for ValidationError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: {}", self.field, self.reason)
    }
}

impl std::error::Error for ValidationError {}

pub trait Validate {
    fn validate(&self) -> Result<(), ValidationError>;
}

/// Fails on the first non-finite value, naming it.
pub fn finite(field: &str, values: &[f32]) -> Result<(), ValidationError> {
    match values.iter().position(|v| !v.is_finite()) {
        None => Ok(()),
        Some(i) if values.len() == 1 => Err(ValidationError::new(field, format!("is {}", values[i]))),
        Some(i) => Err(ValidationError::new(format!("{field}[{i}]"), format!("is {}", values[i]))),
    }
}

/// Fails when a slice payload is longer than its service allows.
pub fn max_len(field: &str, len: usize, max: usize) -> Result<(), ValidationError> {
    if len > max {
        Err(ValidationError::new(field, format!("has {len} elements, more than the limit of {max}")))
    } else {
        Ok(())
    }
}
