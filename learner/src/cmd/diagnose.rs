//! `vacm diagnose`: what a policy does on one deterministic episode, and the state of the
//! networks behind it, for learning questions (why a run stalls where another learns).
//!
//! For each set of weights (a run's `best/` or last checkpoint, or every checkpoint kept
//! aside under `--snapshots DIR/STEPS/`), one deterministic episode of `--scenario` (the
//! run's in-run evaluation seed: on the base scene a reset is deterministic, so it is the
//! episode the in-run evaluations play), and per step:
//! - every info scalar the env reports (the valve env: the valve's and the target's angle
//!   and the step's success, eq. 6), and the reward;
//! - the action per dimension, its pre-squash mean and log std (how close tanh is to its
//!   bounds: |tanh(mean)| > 0.99 counts as saturated);
//! - Q1 and Q2 of the action taken (reward-scaled units), beside the discounted return
//!   observed from that step: `return_mc` sums the rest of the episode's scaled rewards;
//!   `return_boot` adds gamma^(T - t) times min(Q1, Q2) of the last step (a time limit is
//!   not terminal, so the critics estimate a value past it);
//! - the auxiliary head's prediction error of the privileged state (does the encoder see
//!   the valve?), as mean squared error and as 1 - MSE / variance over the episode.
//!
//! And per layer, over the episode's observations: the share of dormant units (Sokar et
//! al. 2023: unit i is tau-dormant when E|h_i| / mean_k E|h_k| <= tau), for tau = 0 and
//! 0.025; the encoder's two convolutions count channels, the MLPs units.
//!
//! With `--explore NOISE` the episodes are played as training plays them instead: the
//! policy's Gaussian with exploration noise of that kind (`white`, `ar1=RHO`, `color=BETA`
//! or `run`, the run's own `sac.noise_*`), one noise stream per episode. Whether a policy's
//! exploration ever carries the valve past where its deterministic episode stops is what
//! an exploration lever has to change (`python -m vacm_analysis exploration`).
//!
//! Output: one JSON (`--out`, default `RUN/diagnose.json`) with a summary and the per-step
//! records of each set of weights; `python -m vacm_analysis diagnosis` draws them.

use std::path::PathBuf;
use std::time::Duration;

use clap::Args;
use serde::Serialize;
use tch::{Kind, Tensor};
use tracing::info;

use crate::algo::networks::Networks;
use crate::config::Config;
use crate::envclient::EnvClient;
use crate::error::{LearnerError, Result};
use crate::platform::Precision;
use crate::rng::{stream, EnvSeeds, Purpose, Rng};
use crate::runtime::action::{memory_window, ActionBounds, Choice};
use crate::runtime::checkpoint::{self, Weights};
use crate::runtime::env_shape::{dims_of, privileged_of};
use crate::runtime::local_worker::{LocalWorkers, WorkerCommand};
use crate::runtime::noise::{Noise, NoiseKind};
use crate::runtime::run_dir::{RunDir, WorkerLogs};

#[derive(Args, Debug)]
pub struct DiagnoseArgs {
    /// The run folder (its config.toml; best/ or checkpoint/ unless --snapshots).
    #[arg(long)]
    pub run: PathBuf,
    /// Which weights, without --snapshots.
    #[arg(long, value_enum, default_value_t = Weights::Last)]
    pub policy: Weights,
    /// A folder of checkpoint copies named by their env steps (DIR/25004/state.json, ...):
    /// each is diagnosed, in order of env steps.
    #[arg(long)]
    pub snapshots: Option<PathBuf>,
    #[arg(long, default_value = "base")]
    pub scenario: String,
    /// Where the JSON goes (default RUN/diagnose.json); the worker's log then goes to
    /// OUT.workers/ beside it (default RUN/eval/workers/), as `vacm eval --out` does.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Episodes per set of weights, reset with the first seeds of the run's in-run
    /// evaluation stream (the first is the one its evaluations play). More than one only
    /// differ where the env's reset draws something (`--env-option valve_start=random`).
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// gymnasium.make option for the worker, KEY=VALUE (repeatable), after the run's own
    /// (they win).
    #[arg(long = "env-option")]
    pub env_option: Vec<String>,
    /// Play the policy's Gaussian with this exploration noise, as training does, instead of
    /// its mean: `white`, `ar1=RHO`, `color=BETA` (1: pink) or `run` (the run's own
    /// `sac.noise_correlation` / `sac.noise_color`). Each episode draws its own noise.
    #[arg(long, value_parser = parse_explore)]
    pub explore: Option<Explore>,
    /// With --explore: the noise's draws times this (1: training's own width; 2: twice the
    /// policy's standard deviation), to ask how much wider exploration would have to be.
    #[arg(long, default_value_t = 1.0, requires = "explore")]
    pub explore_scale: f32,
}

/// `--explore`: a noise kind, or the run's own.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Explore {
    Run,
    Kind(NoiseKind),
}

impl Explore {
    fn kind(self, config: &Config) -> NoiseKind {
        match self {
            Explore::Run => NoiseKind::of(&config.sac),
            Explore::Kind(NoiseKind::Colored { beta, .. }) => NoiseKind::Colored {
                beta,
                horizon: config.sac.noise_horizon,
            },
            Explore::Kind(kind) => kind,
        }
    }
}

fn parse_explore(text: &str) -> std::result::Result<Explore, String> {
    let number = |value: &str, what: &str, range: std::ops::RangeInclusive<f64>| {
        value
            .parse::<f64>()
            .ok()
            .filter(|v| range.contains(v))
            .ok_or(format!(
                "{what} must be a number in {range:?}, got {value:?}"
            ))
    };
    match text.split_once('=') {
        None if text == "run" => Ok(Explore::Run),
        None if text == "white" => Ok(Explore::Kind(NoiseKind::Ar1 { rho: 0.0 })),
        Some(("ar1", rho)) => Ok(Explore::Kind(NoiseKind::Ar1 {
            rho: number(rho, "ar1's RHO", 0.0..=0.999)? as f32,
        })),
        Some(("color", beta)) => Ok(Explore::Kind(NoiseKind::Colored {
            beta: number(beta, "color's BETA", 0.01..=4.0)?,
            horizon: 0, // the run's sac.noise_horizon (Explore::kind)
        })),
        _ => Err(format!(
            "{text:?}: expected white, ar1=RHO, color=BETA or run"
        )),
    }
}

/// Each explored episode's noise stream: the acting purpose, past any worker slot a run
/// uses, so that no training env's stream is repeated.
const EXPLORE_STREAMS_FROM: u64 = 1 << 20;

/// The dormant-unit thresholds reported.
const TAUS: [f64; 2] = [0.0, 0.025];
/// |tanh(mean)| above this counts as saturated.
const SATURATED: f64 = 0.99;

#[derive(Debug, Serialize)]
pub struct StepRecord {
    pub t: usize,
    /// Every info scalar the env reported for the step, under its own key (the valve env:
    /// `success`, `valve_angle`, `target_angle`, ...; NaN as null where absent).
    #[serde(flatten)]
    pub info: std::collections::BTreeMap<String, f64>,
    pub reward: f64,
    pub action: Vec<f32>,
    pub mean: Vec<f32>,
    pub log_std: Vec<f32>,
    pub q1: f64,
    pub q2: f64,
    pub return_mc: f64,
    pub return_boot: f64,
    /// Squared error of the auxiliary head, summed over the privileged entries (NaN without
    /// the head).
    pub auxiliary_sq_error: f64,
}

#[derive(Debug, Serialize)]
pub struct LayerDormancy {
    pub layer: String,
    pub units: usize,
    /// Share of units dormant at each of `TAUS`.
    pub dormant: Vec<f64>,
}

#[derive(Debug, Serialize)]
pub struct Diagnosis {
    pub label: String,
    pub env_steps: Option<u64>,
    /// The episode's reset seed.
    pub reset_seed: i64,
    pub success: f64,
    /// Share of (step, dimension) pairs with |tanh(mean)| > 0.99.
    pub saturated_share: f64,
    /// The same, per action dimension.
    pub saturated_by_dim: Vec<f64>,
    /// Mean over steps of min(Q1, Q2) - return_boot (over-estimation when positive).
    pub q_minus_return: f64,
    pub q_mean: f64,
    pub return_boot_mean: f64,
    /// Mean of |Q1 - Q2| over the steps.
    pub q_gap: f64,
    pub auxiliary_mse: Option<f64>,
    /// 1 - MSE / variance of the privileged state over the episode (1: perfect, 0: no
    /// better than the episode's mean).
    pub auxiliary_r2: Option<f64>,
    /// Mean over steps of the pre-squash log std summed over dimensions (the Gaussian's
    /// entropy up to a constant).
    pub log_std_sum: f64,
    pub dormant: Vec<LayerDormancy>,
    pub steps: Vec<StepRecord>,
}

/// Runs `vacm diagnose`.
pub async fn run(args: DiagnoseArgs) -> Result<Vec<Diagnosis>> {
    let run = RunDir::new(&args.run);
    let mut config = run.read_config()?;
    // The numbers of the diagnosis, not the speed: float32 whatever the run used.
    config.run.precision = Precision::Float32;
    let sources = sources(&args)?;
    if args.episodes == 0 {
        return Err(LearnerError::Config("--episodes must be at least 1".into()));
    }
    if !(args.explore_scale.is_finite() && args.explore_scale > 0.0) {
        return Err(LearnerError::Config(format!(
            "--explore-scale must be a positive number, got {}",
            args.explore_scale
        )));
    }
    // Refused before a worker starts: a coloured sequence needs two steps or more.
    if let Some(NoiseKind::Colored { horizon, .. }) = args.explore.map(|e| e.kind(&config)) {
        if horizon < 2 {
            return Err(LearnerError::Config(format!(
                "--explore color=BETA needs the run's sac.noise_horizon of 2 or more, not {horizon}"
            )));
        }
    }
    let command = WorkerCommand::for_run(
        &run,
        &config.run,
        Some(1),
        &args.env_option,
        WorkerLogs::Eval,
    )
    .logging_beside(args.out.as_deref());
    let workers = LocalWorkers::start(&command, 1).await?;
    let address = workers.addresses().remove(0);
    let diagnoses = workers
        .run(diagnose_all(&run, &config, &address, &args, &sources))
        .await?;
    let out = args
        .out
        .clone()
        .unwrap_or_else(|| run.root().join("diagnose.json"));
    let document = serde_json::json!({
        "run": args.run,
        "model": config.model.kind.name(),
        "seed": config.run.seed,
        "scenario": args.scenario,
        "env_options": config.run.env_options.iter().chain(&args.env_option).collect::<Vec<_>>(),
        "gamma": config.sac.gamma,
        "reward_scale": config.sac.reward_scale,
        "explore": args.explore.map(|e| format!("{:?}", e.kind(&config))),
        "explore_scale": args.explore.map(|_| args.explore_scale),
        "taus": TAUS,
        "saturated_above": SATURATED,
        "code_version": crate::CODE_VERSION,
        "diagnoses": diagnoses,
    });
    if let Some(parent) = out.parent() {
        std::fs::create_dir_all(parent)?;
    }
    std::fs::write(
        &out,
        serde_json::to_string_pretty(&document).unwrap_or_default(),
    )?;
    println!("written to {}", out.display());
    Ok(diagnoses)
}

/// What to load: a label, its env steps, and a checkpoint folder (None: `--policy`).
type Source = (String, Option<u64>, Option<PathBuf>);

fn sources(args: &DiagnoseArgs) -> Result<Vec<Source>> {
    let Some(dir) = &args.snapshots else {
        return Ok(vec![(args.policy.name().into(), None, None)]);
    };
    let found = checkpoint::kept_copies(dir)
        .map_err(|e| LearnerError::Config(format!("--snapshots {}: {e}", dir.display())))?;
    if found.is_empty() {
        return Err(LearnerError::Config(format!(
            "--snapshots {}: no STEPS/state.json folders",
            dir.display()
        )));
    }
    Ok(found
        .into_iter()
        .map(|(steps, path)| (format!("{steps}"), Some(steps), Some(path)))
        .collect())
}

async fn diagnose_all(
    run: &RunDir,
    config: &Config,
    address: &str,
    args: &DiagnoseArgs,
    sources: &[Source],
) -> Result<Vec<Diagnosis>> {
    let deadline = Duration::from_secs_f64(config.run.worker_deadline_s);
    let mut client = EnvClient::connect(address, deadline).await?;
    let spec = client.spec.clone();
    spec.check_scenarios([&args.scenario])?;
    // The critics read the privileged state whatever `asymmetric_critic` says here, as
    // they were trained: the run's own config decides.
    let (dims, privileged) = dims_of(&spec, config)?;
    let seeds = EnvSeeds::new(config.run.seed, Purpose::EvaluationResets, 0).take(args.episodes);
    let explore_streams = args.explore.map(|e| {
        (
            e.kind(config),
            stream(config.run.seed, Purpose::Acting, EXPLORE_STREAMS_FROM),
        )
    });
    let mut out = vec![];
    for (label, env_steps, path) in sources {
        let nets = match path {
            Some(path) => {
                checkpoint::checkpoint_networks(
                    path,
                    config,
                    &spec.action_low,
                    &spec.action_high,
                    &dims,
                )?
                .0
            }
            None => checkpoint::load_weights(
                run,
                args.policy,
                config,
                &spec.action_low,
                &spec.action_high,
                &dims,
            )?,
        };
        for (index, &seed) in seeds.iter().enumerate() {
            let label = if seeds.len() > 1 {
                format!("{label}#{index}")
            } else {
                label.clone()
            };
            let explore = explore_streams.as_ref().map(|(kind, first)| {
                // stream(seed, Acting, EXPLORE_STREAMS_FROM + index), without its 2^20
                // jumps again for every episode.
                let mut rng = first.clone();
                (0..index).for_each(|_| rng.jump());
                (*kind, args.explore_scale, rng)
            });
            let episode = play(
                &nets,
                &mut client,
                (seed, &args.scenario),
                explore,
                &privileged,
                &spec,
            )
            .await?;
            let diagnosis = diagnose(label.clone(), *env_steps, seed, &nets, config, &episode);
            info!(
                label,
                success = diagnosis.success,
                saturated = diagnosis.saturated_share,
                q_minus_return = diagnosis.q_minus_return,
                "diagnosed"
            );
            println!(
                "{label:>8}: success {:.3}, saturated {:.2}, Q - return {:+.2}, aux R2 {}",
                diagnosis.success,
                diagnosis.saturated_share,
                diagnosis.q_minus_return,
                diagnosis
                    .auxiliary_r2
                    .map_or("-".into(), |r| format!("{r:.2}"))
            );
            out.push(diagnosis);
        }
    }
    Ok(out)
}

/// One episode's observations and what happened.
struct Episode {
    /// T + 1 observations (the last is the one after the final step), K = 1.
    images: Vec<Vec<u8>>,
    vector: Vec<Vec<f32>>,
    privileged: Vec<Vec<f32>>,
    /// T actions, squashed, and their rewards and info scalars.
    squashed: Vec<Vec<f32>>,
    rewards: Vec<f64>,
    info: Vec<std::collections::BTreeMap<String, f64>>,
}

/// Plays one episode on env 0 of the worker (its other envs, if any, are ignored):
/// deterministic, or with `explore`'s noise (its kind, the scale of its draws and its
/// generator).
async fn play(
    nets: &Networks,
    client: &mut EnvClient,
    (seed, scenario): (i64, &str),
    explore: Option<(NoiseKind, f32, Rng)>,
    privileged: &[String],
    spec: &crate::envclient::WorkerSpec,
) -> Result<Episode> {
    let k = spec.num_envs;
    let seeds: Vec<i64> = std::iter::repeat_n(seed, k).collect();
    let mut batch = client.reset(&seeds, scenario).await?;
    let mut window = memory_window(&nets.model, k);
    let bounds = ActionBounds::new(&spec.action_low, &spec.action_high);
    let frame = nets.dims.image_bytes();
    let j = nets.dims.vector as usize;
    let du = nets.dims.action as usize;
    let mut explore = explore
        .map(|(kind, scale, mut rng)| (Noise::new(k, du, kind, &mut rng), scale, rng, vec![]));
    let mut episode = Episode {
        images: vec![],
        vector: vec![],
        privileged: vec![],
        squashed: vec![],
        rewards: vec![],
        info: vec![],
    };
    loop {
        episode.images.push(batch.images[..frame].to_vec());
        episode.vector.push(batch.vector[..j].to_vec());
        episode
            .privileged
            .push(privileged_of(&batch, privileged, 0));
        let choice = match &mut explore {
            Some((noise, scale, rng, scaled)) => {
                noise.advance(rng);
                *scaled = noise.values.iter().map(|v| v * *scale).collect();
                Choice::Explore(scaled)
            }
            None => Choice::Deterministic,
        };
        let acted = crate::runtime::action::act(nets, &batch, window.as_mut(), choice, &bounds);
        episode.squashed.push(acted.squashed[..du].to_vec());
        let next = client.step(&acted.actions).await?;
        episode.rewards.push(next.rewards[0] as f64);
        episode.info.push(
            next.info
                .iter()
                .map(|(key, values)| (key.clone(), values[0]))
                .collect(),
        );
        let ended = next.terminated[0] || next.truncated[0];
        if ended {
            // The observation after the last step (the batch holds the next episode's).
            match next.final_of(0) {
                Some(last) => {
                    episode.images.push(last.image.clone());
                    episode.vector.push(last.vector.clone());
                }
                None => {
                    episode
                        .images
                        .push(episode.images.last().cloned().unwrap_or_default());
                    episode
                        .vector
                        .push(episode.vector.last().cloned().unwrap_or_default());
                }
            }
            episode.privileged.push(privileged_of(&next, privileged, 0));
            return Ok(episode);
        }
        batch = next;
    }
}

fn floats(t: &Tensor) -> Vec<f32> {
    t.to_kind(Kind::Float)
        .flatten(0, -1)
        .try_into()
        .unwrap_or_default()
}

/// The shares of units of `activations` (N, units, ...) dormant at each tau.
fn dormancy(layer: &str, activations: &Tensor) -> LayerDormancy {
    let units = activations.size()[1];
    let dims: Vec<i64> = (0..activations.dim() as i64).filter(|&d| d != 1).collect();
    let mean_abs = activations
        .abs()
        .mean_dim(dims.as_slice(), false, Kind::Float);
    let average = mean_abs.mean(Kind::Float).double_value(&[]).max(1e-12);
    let scores = floats(&(mean_abs / average));
    LayerDormancy {
        layer: layer.into(),
        units: units as usize,
        dormant: TAUS
            .iter()
            .map(|&tau| scores.iter().filter(|&&s| s as f64 <= tau).count() as f64 / units as f64)
            .collect(),
    }
}

fn diagnose(
    label: String,
    env_steps: Option<u64>,
    reset_seed: i64,
    nets: &Networks,
    config: &Config,
    episode: &Episode,
) -> Diagnosis {
    tch::no_grad(|| {
        let dims = &nets.dims;
        let frames = episode.vector.len() as i64; // T + 1
        let steps = episode.squashed.len();
        let images = nets.images_of(&episode.images.concat(), frames);
        let vector = Tensor::from_slice(&episode.vector.concat()).view([frames, dims.vector]);
        // z of every observation, in order (the memory models advance their window).
        let z = match &nets.memory {
            Some(_) => {
                let mut window = memory_window(&nets.model, 1);
                let zs: Vec<Tensor> = (0..frames)
                    .map(|i| {
                        nets.step_features(
                            images.as_ref().map(|x| x.narrow(0, i, 1)).as_ref(),
                            &vector.narrow(0, i, 1),
                            window.as_mut(),
                        )
                        .z
                    })
                    .collect();
                Tensor::cat(&zs, 0)
            }
            None => nets.step_features(images.as_ref(), &vector, None).z,
        };
        let privileged =
            Tensor::from_slice(&episode.privileged.concat()).view([frames, dims.privileged.max(0)]);
        let critic_input = if dims.privileged > 0 {
            Tensor::cat(&[z.shallow_clone(), privileged.shallow_clone()], -1)
        } else {
            z.shallow_clone()
        };
        let taken =
            Tensor::from_slice(&episode.squashed.concat()).view([steps as i64, dims.action]);
        let (mean, log_std) = nets.actor.distribution(&z);
        let policy_next = mean.tanh();
        let (q1, q2) = nets
            .critic
            .forward(&critic_input.narrow(0, 0, steps as i64), &taken);
        let (q1_last, q2_last) = nets.critic.forward(
            &critic_input.narrow(0, steps as i64, 1),
            &policy_next.narrow(0, steps as i64, 1),
        );
        let v_after = q1_last.minimum(&q2_last).double_value(&[0]);
        let (q1, q2) = (floats(&q1), floats(&q2));
        let (gamma, scale) = (config.sac.gamma, config.sac.reward_scale);
        let mut return_mc = vec![0.0; steps];
        let mut return_boot = vec![0.0; steps];
        let (mut mc, mut boot) = (0.0, v_after);
        for t in (0..steps).rev() {
            mc = scale * episode.rewards[t] + gamma * mc;
            boot = scale * episode.rewards[t] + gamma * boot;
            return_mc[t] = mc;
            return_boot[t] = boot;
        }
        let auxiliary = nets.auxiliary.as_ref().map(|head| {
            let predicted = z.apply(head);
            (&predicted - &privileged).square()
        });
        let aux_errors = auxiliary
            .as_ref()
            .map(|e| floats(&e.sum_dim_intlist([1].as_slice(), false, Kind::Float)));
        let auxiliary_mse = auxiliary
            .as_ref()
            .map(|e| e.mean(Kind::Float).double_value(&[]));
        let auxiliary_r2 = auxiliary_mse.map(|mse| {
            let variance = privileged
                .var_dim([0].as_slice(), false, false)
                .mean(Kind::Float)
                .double_value(&[]);
            1.0 - mse / variance.max(1e-12)
        });
        let means = floats(&mean);
        let log_stds = floats(&log_std);
        let du = dims.action as usize;
        let mut saturated_by_dim = vec![0.0; du];
        for t in 0..steps {
            for d in 0..du {
                if (means[t * du + d] as f64).tanh().abs() > SATURATED {
                    saturated_by_dim[d] += 1.0 / steps as f64;
                }
            }
        }
        let records: Vec<StepRecord> = (0..steps)
            .map(|t| StepRecord {
                t,
                info: episode.info[t].clone(),
                reward: episode.rewards[t],
                action: episode.squashed[t].clone(),
                mean: means[t * du..(t + 1) * du].to_vec(),
                log_std: log_stds[t * du..(t + 1) * du].to_vec(),
                q1: q1[t] as f64,
                q2: q2[t] as f64,
                return_mc: return_mc[t],
                return_boot: return_boot[t],
                auxiliary_sq_error: aux_errors.as_ref().map_or(f64::NAN, |e| e[t] as f64),
            })
            .collect();
        let n = steps as f64;
        let q_min: Vec<f64> = (0..steps).map(|t| q1[t].min(q2[t]) as f64).collect();
        // Dormant units over the episode's observations.
        let mut dormant = vec![];
        if let (Some(encoder), Some(images)) = (&nets.encoder, &images) {
            let (conv1, conv2) = encoder.conv_maps(images);
            dormant.push(dormancy("encoder.conv1", &conv1));
            dormant.push(dormancy("encoder.conv2", &conv2));
        }
        for (i, hidden) in nets.actor.hidden(&z).iter().enumerate() {
            dormant.push(dormancy(&format!("actor.hidden{i}"), hidden));
        }
        let (c1, c2) = nets
            .critic
            .hidden(&critic_input.narrow(0, 0, steps as i64), &taken);
        for (name, layers) in [("critic.q1", c1), ("critic.q2", c2)] {
            for (i, hidden) in layers.iter().enumerate() {
                dormant.push(dormancy(&format!("{name}.hidden{i}"), hidden));
            }
        }
        Diagnosis {
            label,
            env_steps,
            reset_seed,
            success: episode
                .info
                .iter()
                .map(|info| info.get("success").copied().unwrap_or(f64::NAN))
                .sum::<f64>()
                / n,
            saturated_share: saturated_by_dim.iter().sum::<f64>() / du as f64,
            saturated_by_dim,
            q_minus_return: (0..steps).map(|t| q_min[t] - return_boot[t]).sum::<f64>() / n,
            q_mean: q_min.iter().sum::<f64>() / n,
            return_boot_mean: return_boot.iter().sum::<f64>() / n,
            q_gap: (0..steps)
                .map(|t| (q1[t] - q2[t]).abs() as f64)
                .sum::<f64>()
                / n,
            auxiliary_mse,
            auxiliary_r2,
            log_std_sum: log_stds.iter().map(|&l| l as f64).sum::<f64>() / n,
            dormant,
            steps: records,
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn explore_names_each_noise_and_refuses_the_rest() {
        let mut config = Config::default();
        config.sac.noise_horizon = 80;
        config.sac.noise_correlation = 0.8;
        let kind = |text: &str| parse_explore(text).map(|e| e.kind(&config));
        assert_eq!(kind("white"), Ok(NoiseKind::Ar1 { rho: 0.0 }));
        assert_eq!(kind("ar1=0.5"), Ok(NoiseKind::Ar1 { rho: 0.5 }));
        assert_eq!(kind("run"), Ok(NoiseKind::Ar1 { rho: 0.8 }));
        assert_eq!(
            kind("color=1"),
            Ok(NoiseKind::Colored {
                beta: 1.0,
                horizon: 80
            })
        );
        for bad in ["pink", "ar1=1.5", "color=x", "ar1", ""] {
            let error = parse_explore(bad).unwrap_err();
            assert!(
                error.contains("expected") || error.contains("must be"),
                "{bad}: {error}"
            );
        }
    }

    #[test]
    fn dormancy_counts_dead_and_nearly_dead_units() {
        // Units: 0 dead, 1 at 2% of the average, 2 and 3 busy.
        let a = Tensor::from_slice(&[0.0f32, 0.02, 2.0, 1.98, 0.0, 0.02, 2.0, 1.98]).view([2, 4]);
        let d = dormancy("test", &a);
        assert_eq!(d.units, 4);
        assert_eq!(d.dormant, [0.25, 0.5]);
    }
}
