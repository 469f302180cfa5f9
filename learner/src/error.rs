//! The learner library's error type; `main` wraps it in anyhow.

use thiserror::Error;

#[derive(Debug, Error)]
pub enum LearnerError {
    #[error("bad config: {0}")]
    Config(String),
    #[error("reproduction: {0}")]
    Reproduce(String),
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
    #[error("stored replay {path}: {message}")]
    ReplayStore { path: String, message: String },
    #[error("saved tensor {name} is missing")]
    MissingTensor { name: String },
    #[error("saved tensor {name} has shape {saved:?}, the model has {model:?}")]
    TensorShape {
        name: String,
        saved: Vec<i64>,
        model: Vec<i64>,
    },
    /// A task of the learner (the update thread, an actor) panicked or was cancelled.
    #[error("{task} failed: {source}")]
    Task {
        task: &'static str,
        source: tokio::task::JoinError,
    },
    #[error(transparent)]
    Io(#[from] std::io::Error),
    #[error(transparent)]
    Torch(#[from] tch::TchError),
    #[error("picture: {0}")]
    Image(#[from] image::ImageError),
}

pub type Result<T, E = LearnerError> = std::result::Result<T, E>;
