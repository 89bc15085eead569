//! Errors of the DDS link.

/// Errors of the DDS link.
#[derive(Debug, thiserror::Error)]
pub enum LinkError {
    #[error("cannot {what}: {reason}")]
    Dds { what: &'static str, reason: String },
    #[error("invalid ROS name {name}: {reason}")]
    Name { name: String, reason: String },
    #[error("invalid base link configuration: {0}")]
    Config(String),
    #[error("DDS thread: {0}")]
    Thread(String),
    #[error("base not ready: {0}")]
    NotReady(String),
}
