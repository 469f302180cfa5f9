//! The `vacm` subcommands, one module each with its own clap arguments.

pub mod bench;
pub mod config;
pub mod diagnose;
pub mod eval;
pub mod report;
pub mod reproduce;
pub mod saliency;
pub mod select;
pub mod train;

use std::time::Duration;

use crate::algo::networks::{Dims, Networks};
use crate::config::Config;
use crate::envclient::EnvClient;
use crate::error::Result;
use crate::runtime::checkpoint::{self, Weights};
use crate::runtime::env_shape::dims_of;
use crate::runtime::run_dir::RunDir;

/// Which weights a command loads: one of the sets a run keeps, a kept checkpoint copy, or
/// the running average of the policy.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Policy {
    Kept(Weights),
    /// `RUN/snapshots/STEPS/` (`run.keep_checkpoints`): the weights a run with a budget of
    /// STEPS env steps would have ended with.
    Snapshot(u64),
    /// The running average of the policy (`sac.policy_average`) in the last checkpoint, or
    /// in the snapshot at the given env steps.
    Averaged(Option<u64>),
}

impl Policy {
    /// The name results are filed under: `best`, `last`, `snapshot-STEPS`, `averaged` or
    /// `snapshot-STEPS-averaged`.
    pub fn label(self) -> String {
        match self {
            Policy::Kept(weights) => weights.name().to_string(),
            Policy::Snapshot(steps) => format!("snapshot-{steps}"),
            Policy::Averaged(None) => "averaged".to_string(),
            Policy::Averaged(Some(steps)) => format!("snapshot-{steps}-averaged"),
        }
    }
}

/// What `eval`, `saliency` and `diagnose` start from: a Session with the worker at
/// `address` (which must offer `scenarios`), the networks' sizes from its spec, and the
/// run's `weights` loaded at those sizes.
pub async fn connect_with_weights<'a>(
    address: &str,
    run: &RunDir,
    config: &Config,
    policy: Policy,
    scenarios: impl IntoIterator<Item = &'a String>,
) -> Result<(EnvClient, Dims, Networks)> {
    let deadline = Duration::from_secs_f64(config.run.worker_deadline_s);
    let client = EnvClient::connect(address, deadline).await?;
    client.spec.check_scenarios(scenarios)?;
    let (dims, _) = dims_of(&client.spec, config)?;
    let spec = &client.spec;
    let nets = match policy {
        Policy::Kept(weights) => checkpoint::load_weights(
            run,
            weights,
            config,
            &spec.action_low,
            &spec.action_high,
            &dims,
        )?,
        Policy::Averaged(snapshot) => checkpoint::load_average(
            run,
            snapshot,
            config,
            &spec.action_low,
            &spec.action_high,
            &dims,
        )?,
        Policy::Snapshot(steps) => checkpoint::load_snapshot(
            run,
            steps,
            config,
            &spec.action_low,
            &spec.action_high,
            &dims,
        )?,
    };
    Ok((client, dims, nets))
}
