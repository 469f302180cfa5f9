//! VACM's learner: SAC with the paper's vision and cognition models, trained from pixels
//! over gRPC env workers.

pub mod acting;
pub mod actors;
pub mod augment;
pub mod bench;
pub mod checkpoint;
pub mod collector;
pub mod config;
pub mod envclient;
pub mod error;
pub mod evaluation;
pub mod fleet;
pub mod flops;
pub mod heldout;
pub mod learner;
pub mod metrics;
pub mod model;
pub mod nets;
pub mod platform;
pub mod replay;
pub mod report;
pub mod reproduce;
pub mod rng;
pub mod sac;
pub mod saliency;
pub mod schedule;
pub mod train;
pub mod workers;

/// The code version every run records: the crate version and `git describe`.
pub const CODE_VERSION: &str = env!("VACM_CODE_VERSION");

pub mod proto {
    tonic::include_proto!("vacm.env.v1");
}
