//! The `vacm` subcommands, one module each with its own clap arguments.

pub mod bench;
pub mod config;
pub mod diagnose;
pub mod eval;
pub mod report;
pub mod reproduce;
pub mod saliency;
pub mod train;

use std::time::Duration;

use crate::algo::networks::{Dims, Networks};
use crate::config::Config;
use crate::envclient::EnvClient;
use crate::error::Result;
use crate::runtime::checkpoint::{self, Weights};
use crate::runtime::env_shape::dims_of;
use crate::runtime::run_dir::RunDir;

/// What `eval`, `saliency` and `diagnose` start from: a Session with the worker at
/// `address` (which must offer `scenarios`), the networks' sizes from its spec, and the
/// run's `weights` loaded at those sizes.
pub async fn connect_with_weights<'a>(
    address: &str,
    run: &RunDir,
    config: &Config,
    weights: Weights,
    scenarios: impl IntoIterator<Item = &'a String>,
) -> Result<(EnvClient, Dims, Networks)> {
    let deadline = Duration::from_secs_f64(config.run.worker_deadline_s);
    let client = EnvClient::connect(address, deadline).await?;
    client.spec.check_scenarios(scenarios)?;
    let (dims, _) = dims_of(&client.spec, config)?;
    let spec = &client.spec;
    let nets = checkpoint::load_weights(
        run,
        weights,
        config,
        &spec.action_low,
        &spec.action_high,
        &dims,
    )?;
    Ok((client, dims, nets))
}
