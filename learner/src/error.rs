//! The learner library's error type; `main` wraps it in anyhow.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum LearnerError {
    #[error("bad config: {0}")]
    Config(String),
    #[error("env worker {address}: {message}")]
    Worker { address: String, message: String },
    #[error("env worker {address}: {status}")]
    Rpc {
        address: String,
        status: Box<tonic::Status>,
    },
    #[error("env worker {0}: no answer within the deadline")]
    Deadline(String),
    #[error("protocol: {0}")]
    Protocol(String),
    #[error("checkpoint {path}: {message}")]
    Checkpoint { path: String, message: String },
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Torch(#[from] tch::TchError),
}

pub type Result<T, E = LearnerError> = std::result::Result<T, E>;
