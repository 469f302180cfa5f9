//! VACM's learner: SAC with the paper's vision and cognition models, trained from pixels
//! over gRPC env workers.

pub mod config;
pub mod envclient;
pub mod error;
pub mod model;
pub mod nets;
pub mod replay;
pub mod sac;
pub mod workers;

pub mod proto {
    tonic::include_proto!("vacm.env.v1");
}
