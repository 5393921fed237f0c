use core::fmt;
use std::time::Duration;

use shared_types::ValidationError;

#[derive(Debug, Clone, PartialEq)]
pub enum BusError {
    /// A node, service or port could not be created or opened.
    Setup { what: String, detail: String },
    /// Nothing arrived on `topic` within the deadline.
    Timeout { topic: String, waited: Duration },
    /// A message arrived but failed validation; it was dropped.
    Rejected { topic: String, error: ValidationError },
    /// SIGINT or SIGTERM was received while waiting.
    Terminated,
    /// Loaning, sending or receiving failed inside iceoryx2.
    Transfer { topic: String, detail: String },
}

impl BusError {
    pub(crate) fn setup(what: impl Into<String>, detail: impl fmt::Debug) -> Self {
        BusError::Setup { what: what.into(), detail: format!("{detail:?}") }
    }

    pub(crate) fn transfer(topic: &str, detail: impl fmt::Debug) -> Self {
        BusError::Transfer { topic: topic.to_owned(), detail: format!("{detail:?}") }
    }
}

impl fmt::Display for BusError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BusError::Setup { what, detail } => write!(f, "cannot set up {what}: {detail}"),
            BusError::Timeout { topic, waited } => {
                write!(f, "nothing arrived on {topic} within {} ms", waited.as_millis())
            }
            BusError::Rejected { topic, error } => write!(f, "rejected a message on {topic}: {error}"),
            BusError::Terminated => write!(f, "termination requested"),
            BusError::Transfer { topic, detail } => write!(f, "transfer on {topic} failed: {detail}"),
        }
    }
}

impl std::error::Error for BusError {}
