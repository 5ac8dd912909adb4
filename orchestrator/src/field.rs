//! The one validation error of the orchestrator's configuration: which field, and why.

/// A value that is not allowed: the dotted path of its field (relative to the table that
/// checked it, until [`FieldError::within`] puts it in its enclosing table) and what is allowed.
#[derive(Clone, Debug, PartialEq, Eq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct FieldError {
    /// Dotted path, e.g. `max_ticks` or `faults[1].max_ticks`.
    pub field: String,
    /// What is wrong and what is allowed.
    pub reason: String,
}

impl FieldError {
    /// An error on `field`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self { field: field.into(), reason: reason.into() }
    }

    /// The same error as seen from the table that holds this one as `table`.
    pub fn within(self, table: &str) -> Self {
        Self { field: format!("{table}.{}", self.field), reason: self.reason }
    }
}

/// `Err(FieldError)` on `field`.
pub fn fail<T>(field: impl Into<String>, reason: impl Into<String>) -> Result<T, FieldError> {
    Err(FieldError::new(field, reason))
}
