//! `vacm train`: wires workers, actors, replay and the SAC updates together.
//!
//! Acting runs in tokio tasks (one per worker); updates run on their own thread, which owns
//! the replay and the learner's networks and copies fresh weights to the actors every
//! `weight_sync_every` updates. Episodes flow to it over a bounded channel.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::{bounded, Receiver, RecvTimeoutError};
use indicatif::{ProgressBar, ProgressStyle};
use serde_json::{json, Map, Value};
use tracing::{info, warn};

use crate::actors::{self, ActorContext, ActorMessage, Shared};
use crate::augment::random_shift;
use crate::checkpoint::{self, Counters};
use crate::config::Config;
use crate::error::{LearnerError, Result};
use crate::metrics::Metrics;
use crate::nets::{Dims, Networks};
use crate::replay::{Layout, Replay};
use crate::rng::SplitMix64;
use crate::sac::Sac;
use crate::workers::{self, LocalWorker, WorkerCommand};

pub const CODE_VERSION: &str = env!("VACM_CODE_VERSION");
/// Updates between `train` metric records.
const LOG_EVERY_UPDATES: u64 = 100;
/// How long the final evaluation may take before the run stops without it.
const FINAL_EVAL_TIMEOUT: Duration = Duration::from_secs(300);

/// What a finished run reports.
#[derive(Clone, Debug, Default, serde::Serialize)]
pub struct Summary {
    pub env_steps: u64,
    pub updates: u64,
    pub episodes: u64,
    pub wall_s: f64,
    /// Mean success of the last 20 training episodes.
    pub train_success: f64,
    /// Deterministic evaluation at the end (the last weights).
    pub eval_success: Option<f64>,
    /// The best deterministic evaluation of the run, whose weights `best/` holds.
    pub best_eval: Option<checkpoint::BestEvaluation>,
}

pub struct TrainOptions {
    pub out: PathBuf,
    pub resume: bool,
    pub progress: bool,
}

fn dims_of(
    spec: &crate::envclient::WorkerSpec,
    config: &Config,
) -> (Dims, Vec<(String, actors::Feature)>) {
    let privileged = if config.sac.asymmetric_critic {
        actors::privileged_keys(&spec.info_keys)
    } else {
        vec![]
    };
    let dims = Dims {
        image: spec.image_shape.map(|d| d as i64),
        joints: spec.joints as i64,
        action: spec.action_dim as i64,
        privileged: privileged.len() as i64,
    };
    (dims, privileged)
}

fn record_run(out: &Path, config: &Config, resume: bool) -> Result<()> {
    std::fs::create_dir_all(out)?;
    std::fs::write(out.join("config.toml"), config.to_toml())?;
    let run = json!({
        "code_version": CODE_VERSION,
        "seed": config.run.seed,
        "model": config.model.kind.name(),
        "env": config.run.env,
        "resumed": resume,
        "command": std::env::args().collect::<Vec<_>>(),
        "started": std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map(|d| d.as_secs()).unwrap_or(0),
        "torch_threads": tch::get_num_threads(),
    });
    let mut runs = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(out.join("runs.jsonl"))?;
    use std::io::Write;
    writeln!(runs, "{run}")?;
    Ok(())
}

pub async fn train(config: Config, options: TrainOptions) -> Result<Summary> {
    config.validate()?;
    let out = options.out.clone();
    if !options.resume && checkpoint::dir(&out).exists() {
        return Err(LearnerError::Config(format!(
            "{} already holds a run; use --resume to continue it or another --out",
            out.display()
        )));
    }
    record_run(&out, &config, options.resume)?;
    info!(config = %serde_json::to_string(&config).unwrap_or_default(), "config");
    if config.run.torch_threads > 0 {
        tch::set_num_threads(config.run.torch_threads);
    }
    tch::manual_seed(config.run.seed as i64);

    // Workers: local processes, or the given addresses.
    let mut locals: Vec<Arc<LocalWorker>> = vec![];
    let addresses = if config.run.env_addr.is_empty() {
        let command = WorkerCommand {
            env: config.run.env.clone(),
            num_envs: config.run.envs_per_worker,
            options: config.run.env_options.clone(),
            log_dir: out.join("workers"),
        };
        let started = futures::future::join_all(
            (0..config.run.workers).map(|i| LocalWorker::start(command.clone(), i)),
        )
        .await;
        for worker in started {
            locals.push(Arc::new(worker?));
        }
        locals.iter().map(|w| w.address.clone()).collect()
    } else {
        workers::resolve(&config.run.env_addr).await?
    };
    let result = run_with_workers(&config, &options, &addresses, &locals).await;
    for worker in &locals {
        worker.stop().await;
    }
    result
}

async fn run_with_workers(
    config: &Config,
    options: &TrainOptions,
    addresses: &[String],
    locals: &[Arc<LocalWorker>],
) -> Result<Summary> {
    let deadline = Duration::from_secs_f64(config.run.worker_deadline_s);
    // The first worker's spec sets the sizes; the others must match it.
    let spec = crate::envclient::spec_of(&addresses[0], deadline).await?;
    let (dims, privileged) = dims_of(&spec, config);
    info!(env = %spec.env_id, workers = addresses.len(), k = spec.num_envs, ?dims, "env workers ready");
    let device = if config.run.device == "cuda" {
        tch::Device::cuda_if_available()
    } else {
        tch::Device::Cpu
    };
    let mut sac = Sac::new(config, &dims, &spec.action_low, &spec.action_high, device);
    let mut state = checkpoint::State {
        counters: Counters {
            resets: vec![0; addresses.len()],
            ..Default::default()
        },
        rng: SplitMix64::new(config.run.seed),
        code_version: CODE_VERSION.into(),
        best: None,
    };
    if options.resume {
        state = checkpoint::load(&options.out, &mut sac)?;
        // best/ may be newer than the checkpoint (it is written when an evaluation ends).
        if let Some(best) = checkpoint::read_best(&options.out)? {
            state.best = Some(best);
        }
        state.counters.resets.resize(addresses.len(), 0);
        // Torch's generator is not saved: reseed it from where the run stands.
        tch::manual_seed(
            (config.run.seed ^ state.counters.updates.wrapping_mul(0x9E37_79B9)) as i64,
        );
        info!(
            env_steps = state.counters.env_steps,
            updates = state.counters.updates,
            "resumed"
        );
    }
    let mut acting = Networks::new(config, &dims, tch::Device::Cpu);
    acting.copy_from(&sac.nets)?;
    let mut evaluated = Networks::new(config, &dims, tch::Device::Cpu);
    evaluated.copy_from(&sac.nets)?;
    let shared = Arc::new(Shared {
        env_steps: AtomicU64::new(state.counters.env_steps),
        updates: AtomicU64::new(state.counters.updates),
        stop: AtomicBool::new(false),
        env_wait_ns: AtomicU64::new(0),
        actor_ns: AtomicU64::new(0),
        eval_round: AtomicU64::new(0),
        learner_ready: AtomicBool::new(false),
        policy: Mutex::new(acting),
        eval_policy: Mutex::new(evaluated),
    });
    let (sender, receiver) = bounded::<ActorMessage>(64);
    let resets: Vec<Arc<AtomicU64>> = state
        .counters
        .resets
        .iter()
        .map(|&r| Arc::new(AtomicU64::new(r)))
        .collect();
    let mut tasks = vec![];
    for (worker, address) in addresses.iter().enumerate() {
        let ctx = ActorContext {
            worker,
            workers: addresses.len(),
            address: address.clone(),
            local: locals.get(worker).cloned(),
            shared: shared.clone(),
            messages: sender.clone(),
            config: config.clone(),
            dims: dims.clone(),
            privileged: privileged.clone(),
            action_low: spec.action_low.clone(),
            action_high: spec.action_high.clone(),
            resets: resets[worker].clone(),
        };
        tasks.push(tokio::spawn(actors::run(ctx)));
    }
    drop(sender);

    // Ctrl-C: stop, checkpoint, stop the workers.
    let interrupted = Arc::new(AtomicBool::new(false));
    {
        let (shared, interrupted) = (shared.clone(), interrupted.clone());
        tokio::spawn(async move {
            if tokio::signal::ctrl_c().await.is_ok() {
                warn!("interrupted: checkpointing and stopping");
                interrupted.store(true, Ordering::SeqCst);
                shared.stop.store(true, Ordering::SeqCst);
            }
        });
    }
    let layout = sac.nets.replay_layout();
    let learner = {
        let (config, shared, out) = (config.clone(), shared.clone(), options.out.clone());
        let progress = options.progress;
        let workers = addresses.len();
        let resets = resets.clone();
        tokio::task::spawn_blocking(move || {
            learn(
                config, shared, receiver, sac, state, layout, out, progress, workers, resets,
            )
        })
    };
    let summary = learner
        .await
        .map_err(|e| LearnerError::Protocol(format!("learner thread: {e}")))?;
    shared.stop.store(true, Ordering::SeqCst);
    for task in tasks {
        let _ = tokio::time::timeout(Duration::from_secs(10), task).await;
    }
    summary
}

struct Evaluation {
    round: u64,
    results: Vec<f64>,
    reported: std::collections::HashSet<usize>,
    env_steps: u64,
    updates: u64,
}

impl Evaluation {
    /// Freezes the learner's current weights for the round, then asks every actor for one
    /// more round of deterministic episodes on them.
    fn request(shared: &Shared, nets: &Networks, env_steps: u64) -> Result<Self> {
        shared
            .eval_policy
            .lock()
            .expect("eval policy lock")
            .copy_from(nets)?;
        let round = shared.eval_round.fetch_add(1, Ordering::SeqCst) + 1;
        Ok(Self {
            round,
            results: vec![],
            reported: Default::default(),
            env_steps,
            updates: shared.updates.load(Ordering::SeqCst),
        })
    }
}

#[allow(clippy::too_many_arguments)]
fn learn(
    config: Config,
    shared: Arc<Shared>,
    receiver: Receiver<ActorMessage>,
    mut sac: Sac,
    mut state: checkpoint::State,
    layout: Layout,
    out: PathBuf,
    progress: bool,
    workers: usize,
    resets: Vec<Arc<AtomicU64>>,
) -> Result<Summary> {
    let sac_config = config.sac.clone();
    let run = config.run.clone();
    let mut metrics = Metrics::open(&out)?;
    let mut replay = Replay::new(layout, sac_config.replay_capacity);
    let (sequences, steps) = config.sequence_shape();
    let prefix = config.prefix() as usize;
    let image_shape = sac.nets.dims.image.map(|d| d as usize);
    let started = Instant::now();
    let start_steps = state.counters.env_steps;
    let start_updates = state.counters.updates;
    let bar = if progress {
        ProgressBar::new(run.steps)
    } else {
        ProgressBar::hidden()
    };
    bar.set_style(
        ProgressStyle::with_template(
            "{elapsed_precise} [{bar:30}] {pos}/{len} env steps ({per_sec}, ETA {eta}) {msg}",
        )
        .expect("template")
        .progress_chars("=> "),
    );
    bar.set_position(state.counters.env_steps);
    let mut next_checkpoint = state.counters.env_steps + run.checkpoint_every;
    let mut next_eval = if run.eval_every > 0 {
        state.counters.env_steps + run.eval_every
    } else {
        u64::MAX
    };
    let mut next_status = Instant::now() + Duration::from_secs(30);
    let mut book = Book {
        recent: Default::default(),
        connected: vec![false; workers],
        evaluation: None,
        final_eval: None,
        out: out.clone(),
    };
    let mut learner_wait = Duration::ZERO;
    let mut last_stats = Default::default();
    let mut finishing = false;
    let mut finish_started: Option<Instant> = None;

    loop {
        while let Ok(message) = receiver.try_recv() {
            book.handle(message, &mut replay, &mut state, &mut metrics, &shared)?;
        }
        let env_steps = shared.env_steps.load(Ordering::SeqCst);
        bar.set_position(env_steps.min(run.steps));
        let interrupted = shared.stop.load(Ordering::SeqCst);
        let out_of_time =
            run.wall_time_limit_s > 0.0 && started.elapsed().as_secs_f64() >= run.wall_time_limit_s;
        if (env_steps >= run.steps || interrupted || out_of_time) && !finishing {
            if out_of_time {
                info!(env_steps, "wall-time limit reached: finishing");
            }
            finishing = true;
            if !interrupted && run.eval_episodes > 0 {
                // A final deterministic evaluation before stopping.
                book.evaluation = Some(Evaluation::request(&shared, &sac.nets, env_steps)?);
            }
        }
        if finishing {
            let waited_too_long =
                finish_started.get_or_insert_with(Instant::now).elapsed() > FINAL_EVAL_TIMEOUT;
            if book.evaluation.is_none() || shared.stop.load(Ordering::SeqCst) || waited_too_long {
                if waited_too_long {
                    warn!("the final evaluation did not finish in time; stopping without it");
                }
                break;
            }
        }
        if env_steps >= next_eval && book.evaluation.is_none() && !finishing {
            book.evaluation = Some(Evaluation::request(&shared, &sac.nets, env_steps)?);
            next_eval += run.eval_every;
        }
        let owed =
            env_steps.saturating_sub(sac_config.warmup_steps) as f64 * sac_config.updates_per_step;
        let ready = replay.can_sample(steps as usize);
        shared.learner_ready.store(ready, Ordering::SeqCst);
        if !finishing && (sac.updates as f64) < owed && ready {
            let mut batch =
                replay.sample(&mut state.rng, sequences as usize, steps as usize, prefix);
            random_shift(
                &mut batch.images,
                batch.sequences,
                batch.length,
                image_shape,
                sac_config.random_shift,
                &mut state.rng,
            );
            last_stats = sac.update(&batch);
            shared.updates.store(sac.updates, Ordering::SeqCst);
            if sac.updates.is_multiple_of(run.weight_sync_every) {
                let mut policy = shared.policy.lock().expect("policy lock");
                policy.copy_from(&sac.nets)?;
            }
            if sac.updates.is_multiple_of(LOG_EVERY_UPDATES) {
                let wall = started.elapsed().as_secs_f64();
                let actor_ns = shared.actor_ns.load(Ordering::SeqCst).max(1) as f64;
                let mut fields = as_map(serde_json::to_value(&last_stats).unwrap_or_default());
                fields.insert("env_steps".into(), env_steps.into());
                fields.insert("updates".into(), sac.updates.into());
                fields.insert(
                    "env_steps_per_s".into(),
                    ((env_steps - start_steps) as f64 / wall).into(),
                );
                fields.insert(
                    "updates_per_s".into(),
                    ((sac.updates - start_updates) as f64 / wall).into(),
                );
                fields.insert(
                    "learner_wait_share".into(),
                    (learner_wait.as_secs_f64() / wall).into(),
                );
                fields.insert(
                    "env_wait_share".into(),
                    (shared.env_wait_ns.load(Ordering::SeqCst) as f64 / actor_ns).into(),
                );
                fields.insert("replay".into(), replay.transitions().into());
                metrics.write("train", env_steps, fields)?;
            }
        } else {
            let waited = Instant::now();
            match receiver.recv_timeout(Duration::from_millis(20)) {
                Ok(message) => {
                    book.handle(message, &mut replay, &mut state, &mut metrics, &shared)?
                }
                Err(RecvTimeoutError::Timeout) => {}
                Err(RecvTimeoutError::Disconnected) => break,
            }
            learner_wait += waited.elapsed();
        }
        let success = actors::mean(book.recent.make_contiguous());
        bar.set_message(format!(
            "success {success:.3} | updates {} | alpha {:.3}",
            sac.updates, last_stats.alpha
        ));
        if Instant::now() >= next_status {
            let wall = started.elapsed().as_secs_f64();
            let rate = (env_steps - start_steps) as f64 / wall;
            let eta = (run.steps.saturating_sub(env_steps)) as f64 / rate.max(1e-9);
            info!(
                env_steps,
                updates = sac.updates,
                success = format!("{success:.3}"),
                rate = format!("{rate:.1}/s"),
                eta_s = eta as u64,
                "status"
            );
            next_status = Instant::now() + Duration::from_secs(30);
        }
        if env_steps >= next_checkpoint {
            save(&out, &sac, &mut state, &shared, &resets)?;
            metrics.flush()?;
            next_checkpoint += run.checkpoint_every;
        }
    }
    shared.stop.store(true, Ordering::SeqCst);
    save(&out, &sac, &mut state, &shared, &resets)?;
    metrics.flush()?;
    bar.finish_and_clear();
    let summary = Summary {
        env_steps: shared.env_steps.load(Ordering::SeqCst),
        updates: sac.updates,
        episodes: state.counters.episodes,
        wall_s: started.elapsed().as_secs_f64(),
        train_success: actors::mean(book.recent.make_contiguous()),
        eval_success: book.final_eval,
        best_eval: state.best.clone(),
    };
    std::fs::write(
        out.join("summary.json"),
        serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )?;
    Ok(summary)
}

/// What the learner keeps track of besides the networks and the replay.
struct Book {
    recent: std::collections::VecDeque<f64>,
    connected: Vec<bool>,
    evaluation: Option<Evaluation>,
    final_eval: Option<f64>,
    /// The run folder (for `best/`).
    out: PathBuf,
}

impl Book {
    fn handle(
        &mut self,
        message: ActorMessage,
        replay: &mut Replay,
        state: &mut checkpoint::State,
        metrics: &mut Metrics,
        shared: &Shared,
    ) -> Result<()> {
        match message {
            ActorMessage::Episode {
                worker,
                episode,
                success,
                ret,
            } => {
                replay.push(&episode);
                state.counters.episodes += 1;
                self.recent.push_back(success);
                if self.recent.len() > 20 {
                    self.recent.pop_front();
                }
                let env_steps = shared.env_steps.load(Ordering::SeqCst);
                let fields = json!({"env_steps": env_steps, "return": ret, "success": success, "worker": worker});
                metrics.write("episode", env_steps, as_map(fields))?;
            }
            ActorMessage::Eval {
                worker,
                round,
                successes,
            } => {
                let expected = self.connected.iter().filter(|&&c| c).count().max(1);
                if let Some(eval) = self.evaluation.as_mut().filter(|e| e.round == round) {
                    eval.results.extend(successes);
                    eval.reported.insert(worker);
                    if eval.reported.len() >= expected {
                        let n = eval.results.len() as f64;
                        let mean = eval.results.iter().sum::<f64>() / n;
                        let std = (eval.results.iter().map(|s| (s - mean).powi(2)).sum::<f64>()
                            / n)
                            .sqrt();
                        let fields = json!({"env_steps": eval.env_steps, "success_mean": mean, "success_std": std, "episodes": n});
                        metrics.write("eval", eval.env_steps, as_map(fields))?;
                        info!(
                            env_steps = eval.env_steps,
                            success = mean,
                            std,
                            episodes = n,
                            "evaluation"
                        );
                        self.final_eval = Some(mean);
                        let improved = state.best.as_ref().is_none_or(|b| mean > b.success);
                        if improved {
                            let best = checkpoint::BestEvaluation {
                                success: mean,
                                episodes: eval.results.len(),
                                env_steps: eval.env_steps,
                                updates: eval.updates,
                                code_version: CODE_VERSION.into(),
                            };
                            let nets = shared.eval_policy.lock().expect("eval policy lock");
                            checkpoint::save_best(&self.out, &nets, &best)?;
                            info!(
                                env_steps = eval.env_steps,
                                success = mean,
                                "new best evaluation: kept in best/"
                            );
                            state.best = Some(best);
                        }
                        self.evaluation = None;
                    }
                }
            }
            ActorMessage::Connected { worker } => self.connected[worker] = true,
            ActorMessage::Dropped { worker, error } => {
                let env_steps = shared.env_steps.load(Ordering::SeqCst);
                metrics.write(
                    "worker",
                    env_steps,
                    as_map(json!({"worker": worker, "dropped": error})),
                )?;
            }
        }
        Ok(())
    }
}

fn save(
    out: &Path,
    sac: &Sac,
    state: &mut checkpoint::State,
    shared: &Shared,
    resets: &[Arc<AtomicU64>],
) -> Result<()> {
    state.counters.env_steps = shared.env_steps.load(Ordering::SeqCst);
    state.counters.updates = sac.updates;
    state.counters.resets = resets.iter().map(|r| r.load(Ordering::SeqCst)).collect();
    checkpoint::save(out, sac, state)
}

fn as_map(value: Value) -> Map<String, Value> {
    match value {
        Value::Object(map) => map,
        _ => Map::new(),
    }
}
