//! Errors of the commonsense backends, as values.

use std::path::PathBuf;

#[derive(Debug, thiserror::Error)]
pub enum CommonsenseError {
    #[error(
        "MiniLM weights missing: {path} not found; fetch them with `bash scripts/setup.sh` \
         (or point CMAR_CACHE / commonsense.model_dir at a folder holding minilm/)"
    )]
    ModelMissing { path: PathBuf },
    #[error(
        "MiniLM weights corrupt: {path} has sha256 {found}, expected {expected}; delete the \
         folder and re-run `bash scripts/setup.sh`"
    )]
    ModelCorrupt {
        path: PathBuf,
        found: String,
        expected: String,
    },
    #[error("reading {path}: {reason}")]
    Io { path: PathBuf, reason: String },
    #[error("MiniLM: {0}")]
    Model(String),
    #[error("tokenizer: {0}")]
    Tokenizer(String),
    #[error("placement table, line {line}: {reason}")]
    Table { line: usize, reason: String },
    #[error("{backend} answered {answer} to a {task} task")]
    WrongAnswer {
        backend: String,
        task: &'static str,
        answer: &'static str,
    },
    #[error("invalid task: {0}")]
    InvalidTask(String),
    #[error("configuration: {0}")]
    Config(String),
    #[error("replay cache: {0}")]
    Replay(String),
}

pub type Result<T> = std::result::Result<T, CommonsenseError>;
