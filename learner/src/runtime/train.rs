//! `vacm train`: wires workers, actors and the learner together.
//!
//! Acting runs in tokio tasks (one per worker, `actors`); updates run on their own thread
//! (`learner`), which owns the replay and the learner's networks and copies fresh weights to
//! the actors every `weight_sync_every` updates. Episodes flow to it over a bounded channel.
//! The caller decides when to stop early: `train` takes a shutdown future (`main` passes
//! Ctrl-C), after which the run checkpoints and ends.

use std::future::Future;
use std::sync::Arc;
use std::time::Duration;

use crossbeam_channel::bounded;
use serde_json::json;
use tracing::{info, warn};

use crate::algo::networks::Networks;
use crate::algo::replay::{Layout, Replay};
use crate::algo::sac::Sac;
use crate::config::{join_reset_options, reset_options_json, Config};
use crate::envclient::{EnvClient, WorkerSpec};
use crate::error::{LearnerError, Result};
use crate::rng::{stream, Purpose};
use crate::runtime::action::ActionBounds;
use crate::runtime::actor::{ActorMessage, ActorTemplate};
use crate::runtime::checkpoint;
use crate::runtime::coordination::Coordination;
use crate::runtime::env_shape::dims_of;
use crate::runtime::fleet::{self, Fleet};
use crate::runtime::learner::{Learner, LearnerParts};
use crate::runtime::local_worker::{LocalWorkers, WorkerCommand};
use crate::runtime::replay_store::{ReplayStore, Restored};
use crate::runtime::run_dir::{RunDir, WorkerLogs};
use crate::CODE_VERSION;

pub use crate::runtime::learner::Summary;

/// Messages in flight between the actors and the learner.
const CHANNEL_CAPACITY: usize = 64;

pub struct TrainOptions {
    /// The run's folder.
    pub run: RunDir,
    /// Continue the run there from its checkpoint.
    pub resume: bool,
    /// Draw a progress bar (status lines are logged either way).
    pub progress: bool,
}

/// The learner's device (`run.device`; CUDA when asked for and there).
fn device_of(config: &Config) -> tch::Device {
    if config.run.device == "cuda" {
        tch::Device::cuda_if_available()
    } else {
        tch::Device::Cpu
    }
}

/// The number format the networks compute in on this machine (`run.precision` resolved:
/// `auto` is bfloat16 only where the CPU has AMX).
pub fn precision_name(config: &Config) -> &'static str {
    config.run.precision.resolve(device_of(config)).name()
}

/// Writes the run's config and appends its seed, code version and command to `runs.jsonl`.
fn record_run(run: &RunDir, config: &Config, resume: bool) -> Result<()> {
    run.write_config(config)?;
    let record = json!({
        "code_version": CODE_VERSION,
        "seed": config.run.seed,
        "model": config.model.kind.name(),
        "env": config.run.env,
        "resumed": resume,
        "command": std::env::args().collect::<Vec<_>>(),
        "started": std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0),
        "torch_threads": tch::get_num_threads(),
        // `run.precision = "auto"` decided on this machine.
        "precision": precision_name(config),
        "cpu": crate::platform::cpu_name(),
    });
    let mut runs = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(run.runs_log())?;
    use std::io::Write;
    writeln!(runs, "{record}")?;
    Ok(())
}

/// Trains until the config's steps or wall time, or until `shutdown` completes; either way
/// the run ends with a checkpoint (and, unless shut down, a final evaluation).
pub async fn train(
    config: Config,
    options: TrainOptions,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<Summary> {
    config.validate()?;
    let run = &options.run;
    checkpoint::recover(&run.checkpoint())?;
    if !options.resume && run.checkpoint().exists() {
        return Err(LearnerError::Config(format!(
            "{} already holds a run; use --resume to continue it or another --out",
            run.root().display()
        )));
    }
    // Before the record, which notes the threads torch will use.
    if config.run.torch_threads > 0 {
        tch::set_num_threads(config.run.torch_threads);
    }
    record_run(run, &config, options.resume)?;
    info!(config = %serde_json::to_string(&config).unwrap_or_default(), "config");
    tch::manual_seed(config.run.seed as i64);

    let (locals, addresses) = if config.run.env_addr.is_empty() {
        let command = WorkerCommand::for_run(run, &config.run, None, &[], WorkerLogs::Train);
        let locals = LocalWorkers::start(&command, config.run.workers).await?;
        let addresses = locals.addresses();
        (locals, addresses)
    } else {
        let addresses = fleet::first_healthy(
            &config.run.env_addr,
            Duration::from_secs_f64(config.run.worker_wait_s),
            Duration::from_secs_f64(config.run.worker_deadline_s),
        )
        .await?;
        (LocalWorkers::none(), addresses)
    };
    let result = run_with_workers(&config, &options, &addresses, &locals, shutdown).await;
    locals.stop().await;
    result
}

/// The networks to train: fresh, or a resumed run's with its counters and generator.
fn learner_state(
    config: &Config,
    options: &TrainOptions,
    sac: &mut Sac,
    workers: usize,
) -> Result<checkpoint::State> {
    if !options.resume {
        return Ok(checkpoint::State::fresh(
            stream(config.run.seed, Purpose::Learner, 0),
            workers,
        ));
    }
    let mut state = checkpoint::load(&options.run, sac)?;
    // best/ may be newer than the checkpoint (it is written when an evaluation ends).
    if let Some(best) = checkpoint::read_best(&options.run)? {
        state.best = Some(best);
    }
    // Grown, never cut: slots beyond today's workers keep their counts for when they return.
    if state.counters.resets.len() < workers {
        state.counters.resets.resize(workers, 0);
    }
    // Torch's generator restarts where the checkpoint reset it; a format-1 checkpoint
    // saved no seed, so one comes from the run's own (checkpointed) generator.
    let torch_seed = match state.torch_seed {
        Some(seed) => seed,
        None => rand::RngCore::next_u64(&mut state.rng),
    };
    tch::manual_seed(torch_seed as i64);
    info!(
        env_steps = state.counters.env_steps,
        updates = state.counters.updates,
        "resumed"
    );
    Ok(state)
}

/// The replay a run starts with, and the store that keeps it on disk (none with
/// `run.persist_replay = false`): the stored replay a resumed checkpoint covers, else an
/// empty one (a fresh run, or a checkpoint that stored none: then the run warms up again).
fn starting_replay(
    config: &Config,
    run: &RunDir,
    state: &checkpoint::State,
    layout: Layout,
) -> Result<(Replay, Option<ReplayStore>, Option<Restored>)> {
    let capacity = config.sac.replay_capacity;
    if !config.run.persist_replay {
        return Ok((Replay::new(layout, capacity), None, None));
    }
    match &state.replay {
        Some(coverage) => {
            let (store, replay, restored) =
                ReplayStore::restore(&run.replay(), layout, capacity, coverage)?;
            Ok((replay, Some(store), Some(restored)))
        }
        None => {
            if state.counters.env_steps > 0 {
                info!("the checkpoint covers no stored replay: the run warms up again");
            }
            let store = ReplayStore::create(&run.replay(), layout)?;
            Ok((Replay::new(layout, capacity), Some(store), None))
        }
    }
}

/// The first worker that answers (a list may name some that are down): its address and spec.
async fn first_spec(addresses: &[String], deadline: Duration) -> Result<(&str, WorkerSpec)> {
    let mut last = None;
    for address in addresses {
        match crate::envclient::spec_of(address, deadline).await {
            Ok(spec) => return Ok((address, spec)),
            Err(e) => last = Some(e),
        }
    }
    Err(last.unwrap_or_else(|| LearnerError::Config("no env worker address".into())))
}

/// `config` with the training reset options the env declares joined under its own
/// (`run.env_train_reset_options`), recorded in the run's `config.toml` where they add any.
fn with_env_training_resets(config: &Config, spec: &WorkerSpec, run: &RunDir) -> Result<Config> {
    if !config.run.env_train_reset_options {
        return Ok(config.clone());
    }
    let joined = join_reset_options(
        &config.run.train_reset_options,
        &spec.training_reset_options,
    );
    if joined == config.run.train_reset_options {
        return Ok(config.clone());
    }
    let mut config = config.clone();
    config.run.train_reset_options = joined;
    info!(
        env = %spec.env_id,
        options = ?config.run.train_reset_options,
        "training resets carry the env's declared options (run.env_train_reset_options=false: none)"
    );
    run.write_config(&config)?;
    Ok(config)
}

/// Asks the worker at `address` (the first that answered) to reset its envs once with
/// `run.eval_reset_options`, and once with `run.train_reset_options`, so that options the
/// env refuses end the run at its start, with the env's reason, instead of dropping the
/// worker at every reset.
async fn check_reset_options(config: &Config, address: &str, deadline: Duration) -> Result<()> {
    let lists = [
        ("run.eval_reset_options", &config.run.eval_reset_options),
        ("run.train_reset_options", &config.run.train_reset_options),
    ];
    if lists.iter().all(|(_, list)| list.is_empty()) {
        return Ok(());
    }
    // One session for both: a worker serves one at a time.
    let mut client = EnvClient::connect(address, deadline).await?;
    let seeds = vec![0; client.spec.num_envs];
    for (name, list) in lists {
        let options = reset_options_json(list)?;
        if options.is_empty() {
            continue;
        }
        match client.reset_with_options(&seeds, "", &options).await {
            Ok(_) => {}
            Err(LearnerError::Rpc { status, .. })
                if status.code() == tonic::Code::InvalidArgument =>
            {
                return Err(LearnerError::Config(format!(
                    "{name} {options}: the env refuses them: {}",
                    status.message()
                )));
            }
            Err(e) => return Err(e),
        }
    }
    Ok(())
}

async fn run_with_workers(
    config: &Config,
    options: &TrainOptions,
    addresses: &[String],
    locals: &LocalWorkers,
    shutdown: impl Future<Output = ()> + Send + 'static,
) -> Result<Summary> {
    let deadline = Duration::from_secs_f64(config.run.worker_deadline_s);
    // The first worker's spec sets the sizes; the others must match it.
    let (answered, spec) = first_spec(addresses, deadline).await?;
    let config = &with_env_training_resets(config, &spec, &options.run)?;
    let (dims, privileged) = dims_of(&spec, config)?;
    check_reset_options(config, answered, deadline).await?;
    info!(env = %spec.env_id, workers = addresses.len(), k = spec.num_envs, ?dims, "env workers ready");
    if spec.critic_info_keys.is_empty() && config.sac.asymmetric_critic {
        info!(
            env = %spec.env_id,
            "the env declares no privileged state: the critics read the policy's features only, and there is no auxiliary head"
        );
    }
    if !spec.reports_success() {
        info!(
            env = %spec.env_id,
            "the env reports no success: evaluations score episode returns (eval records' success_mean)"
        );
    }
    let device = device_of(config);
    info!(
        precision = precision_name(config),
        "networks compute in this format"
    );
    let mut sac = Sac::new(config, &dims, &spec.action_low, &spec.action_high, device);
    let state = learner_state(config, options, &mut sac, addresses.len())?;
    let (replay, store, restored) =
        starting_replay(config, &options.run, &state, sac.nets.replay_layout())?;
    let copy = || -> Result<Networks> {
        let mut nets = Networks::new(config, &dims, tch::Device::Cpu);
        nets.copy_from(&sac.nets)?;
        Ok(nets)
    };
    let coordination = Arc::new(Coordination::new(
        config,
        (
            state.counters.env_steps,
            state.counters.updates,
            replay.transitions(),
        ),
        &state.counters.resets,
        copy()?,
        copy()?,
    ));
    let (sender, receiver) = bounded::<ActorMessage>(CHANNEL_CAPACITY);
    // Before any actor starts, so that a failure here (the run folder) leaves none behind.
    let learner = Learner::new(LearnerParts {
        config: config.clone(),
        coordination: coordination.clone(),
        messages: receiver,
        sac,
        state,
        replay,
        store,
        restored,
        run: options.run.clone(),
        progress: options.progress,
        reports_success: spec.reports_success(),
    })?;
    let mut fleet = Fleet::new(ActorTemplate {
        coordination: coordination.clone(),
        messages: sender,
        config: config.clone(),
        dims: dims.clone(),
        privileged: privileged.clone(),
        bounds: ActionBounds::new(&spec.action_low, &spec.action_high),
    });
    for (worker, address) in addresses.iter().enumerate() {
        fleet.start(address, locals.get(worker));
    }
    // One DNS name (a compose or swarm service): its replicas may come and go.
    let watched = fleet::watched_name(&config.run.env_addr).map(str::to_string);
    let every = config.run.rediscover_every_s;
    let fleet_task = tokio::spawn(async move {
        if let (Some(name), true) = (watched, every > 0.0) {
            fleet
                .watch(&name, Duration::from_secs_f64(every), deadline)
                .await;
        } else {
            fleet.until_stopped().await;
        }
        fleet.join().await;
    });

    let stopper = {
        let coordination = coordination.clone();
        tokio::spawn(async move {
            shutdown.await;
            warn!("shutting down: checkpointing and stopping");
            coordination.request_stop();
        })
    };
    let summary = tokio::task::spawn_blocking(move || learner.run())
        .await
        .map_err(|source| LearnerError::Task {
            task: "the update thread",
            source,
        })?;
    coordination.request_stop();
    stopper.abort();
    let _ = tokio::time::timeout(Duration::from_secs(30), fleet_task).await;
    summary
}
