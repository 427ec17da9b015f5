//! Errors of the mapping core, as values: bad input is refused, never a panic.

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    #[error("malformed camera frame {seq}: {reason}")]
    Shape { seq: u64, reason: String },
    #[error("camera frame {seq}: {reason}")]
    Camera { seq: u64, reason: String },
    #[error("path goal: no mapped object {0}")]
    UnknownObject(u32),
    #[error("path request: {0}")]
    BadRequest(String),
}
