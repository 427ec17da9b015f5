//! Errors of the perception core, as values: a bad frame is refused, never a panic.

#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum PerceptionError {
    #[error("malformed camera frame {seq}: {reason}")]
    Shape { seq: u64, reason: String },
    #[error("camera frame {seq}: {reason}")]
    Pose { seq: u64, reason: String },
    #[error("detections of camera frame {seq}: {reason}")]
    Detections { seq: u64, reason: String },
    #[error("camera frame {seq}: bad intrinsics: {reason}")]
    Intrinsics { seq: u64, reason: String },
}
