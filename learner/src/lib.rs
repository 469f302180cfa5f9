//! VACM's learner: SAC with the paper's vision and cognition models, trained from pixels
//! over gRPC env workers.
//!
//! The crate is cut in layers; each imports only from those listed before it (a check in
//! `scripts/check_layers.py` keeps it so, test modules included):
//!
//! 1. the base: [`error`], [`rng`], [`config`], [`platform`] (what the CPU can do);
//! 2. [`algo`]: the algorithm on tensors: the paper's networks, SAC, the optimiser, the
//!    replay, augmentation and FLOP counts; nothing in it knows of workers or files;
//! 3. [`envclient`]: the gRPC client of the env workers;
//! 4. [`runtime`]: a training run: actors and the update thread, workers, schedule,
//!    checkpoints, metrics, progress and the run folder;
//! 5. [`cmd`]: one module per `vacm` subcommand, each with its own arguments.

pub mod config;
pub mod error;
pub mod platform;
pub mod rng;

pub mod algo;
pub mod cmd;
pub mod envclient;
pub mod runtime;

/// The code version every run records: the crate version and `git describe`.
pub const CODE_VERSION: &str = env!("VACM_CODE_VERSION");

pub mod proto {
    tonic::include_proto!("vacm.env.v1");
}
