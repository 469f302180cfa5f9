//! VACM's learner: SAC with the paper's vision and cognition models, trained from pixels
//! over gRPC env workers.

pub mod actors;
pub mod augment;
pub mod bench;
pub mod checkpoint;
pub mod config;
pub mod envclient;
pub mod error;
pub mod metrics;
pub mod model;
pub mod nets;
pub mod replay;
pub mod rng;
pub mod sac;
pub mod train;
pub mod workers;

pub mod proto {
    tonic::include_proto!("vacm.env.v1");
}
