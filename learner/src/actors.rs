//! Acting: one tokio task per env worker. It keeps the worker's Session, runs batched policy
//! inference for all K envs (recurrent state and 20-step window per env), collects whole
//! episodes and hands them to the learner over a bounded channel. A worker that fails, hangs
//! past the deadline or disconnects costs its open episodes: the task reconnects with
//! backoff (restarting a local worker process) while the others go on.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use crossbeam_channel::Sender;
use tch::{Kind, Tensor};
use tracing::{info, warn};

use crate::config::Config;
use crate::envclient::{Batch, EnvClient};
use crate::error::{LearnerError, Result};
use crate::model::memory::Window;
use crate::nets::{Dims, Networks};
use crate::replay::Episode;
use crate::rng::SplitMix64;
use crate::workers::LocalWorker;

/// Privileged entries derived from the env's info scalars, for the asymmetric critic.
pub fn privileged_keys(info_keys: &[String]) -> Vec<(String, Feature)> {
    let mut out = vec![];
    if info_keys.iter().any(|k| k == "target_error") {
        out.push(("target_error".into(), Feature::Raw));
    }
    for key in ["valve_angle", "target_angle"] {
        if info_keys.iter().any(|k| k == key) {
            out.push((key.into(), Feature::Cos));
            out.push((key.into(), Feature::Sin));
        }
    }
    if info_keys.iter().any(|k| k == "valve_angle") {
        // The 3-spoke valve looks the same every 2 pi / 3: what an image can tell.
        out.push(("valve_angle".into(), Feature::Cos3));
        out.push(("valve_angle".into(), Feature::Sin3));
    }
    out
}

#[derive(Clone, Copy, Debug)]
pub enum Feature {
    Raw,
    Cos,
    Sin,
    /// cos(3 x) and sin(3 x).
    Cos3,
    Sin3,
}

fn privileged_of(batch: &Batch, keys: &[(String, Feature)], env: usize) -> Vec<f32> {
    keys.iter()
        .map(|(key, feature)| {
            let value = batch.info(key).map_or(0.0, |v| v[env]);
            let value = if value.is_nan() { 0.0 } else { value };
            (match feature {
                Feature::Raw => value,
                Feature::Cos => value.cos(),
                Feature::Sin => value.sin(),
                Feature::Cos3 => (3.0 * value).cos(),
                Feature::Sin3 => (3.0 * value).sin(),
            }) as f32
        })
        .collect()
}

/// Counters and flags shared by the actors and the learner.
pub struct Shared {
    pub env_steps: AtomicU64,
    pub updates: AtomicU64,
    pub stop: AtomicBool,
    /// Nanoseconds actors waited for the learner's update budget, and acted in all.
    pub env_wait_ns: AtomicU64,
    pub actor_ns: AtomicU64,
    /// Whether the learner has data to update on (until then the actors never wait for it,
    /// e.g. while a resumed run refills its replay).
    pub learner_ready: AtomicBool,
    /// Evaluation rounds requested; each actor runs one per round it has not run.
    pub eval_round: AtomicU64,
    /// The acting copy of the networks; the learner refreshes it every few updates.
    pub policy: Mutex<Networks>,
    /// The weights of the current evaluation round, copied when the learner asks for it, so
    /// every episode of a round plays one policy while the learner keeps updating.
    pub eval_policy: Mutex<Networks>,
}

pub enum ActorMessage {
    Episode {
        worker: usize,
        episode: Box<Episode>,
        success: f64,
        ret: f64,
    },
    Eval {
        worker: usize,
        round: u64,
        successes: Vec<f64>,
    },
    Connected {
        worker: usize,
    },
    Dropped {
        worker: usize,
        error: String,
    },
}

/// How the policy picks actions.
#[derive(Clone, Copy, PartialEq, Eq, Debug)]
pub enum Mode {
    Random,
    Explore,
    Deterministic,
}

pub struct Acted {
    /// K x du in the env's bounds.
    pub actions: Vec<f32>,
    /// K x du in [-1, 1].
    pub squashed: Vec<f32>,
    /// K x state: LSTM (h, c) before this observation.
    pub states_before: Vec<f32>,
}

/// Batched inference for K envs.
#[allow(clippy::too_many_arguments)]
pub fn act(
    nets: &Networks,
    dims: &Dims,
    images: &[u8],
    joints: &[f32],
    window: Option<&mut Window>,
    noise: &[f32],
    mode: Mode,
    rng: &mut SplitMix64,
    low: &[f32],
    high: &[f32],
) -> Acted {
    tch::no_grad(|| {
        let device = nets.device();
        let k = (joints.len() / dims.joints as usize) as i64;
        let [h, w, c] = dims.image;
        let images = Tensor::from_slice(images)
            .view([k, h, w, c])
            .to_device(device);
        let joints = Tensor::from_slice(joints)
            .view([k, dims.joints])
            .to_device(device);
        let states_before = match &window {
            Some(window) => {
                let both = Tensor::cat(&[&window.state.h, &window.state.c], -1)
                    .to_kind(Kind::Float)
                    .to(tch::Device::Cpu);
                Vec::<f32>::try_from(both.flatten(0, -1)).expect("f32 states")
            }
            None => vec![],
        };
        let z = nets.step_features(&images, &joints, window);
        let du = dims.action as usize;
        let squashed: Vec<f32> = match mode {
            Mode::Random => (0..k as usize * du)
                .map(|_| rng.uniform(-1.0, 1.0))
                .collect(),
            Mode::Deterministic => to_vec(&nets.actor.deterministic(&z)),
            Mode::Explore => {
                let (mean, log_std) = nets.actor.distribution(&z);
                let eps = Tensor::from_slice(noise)
                    .view([k, dims.action])
                    .to_device(device);
                to_vec(&(mean + log_std.exp() * eps).tanh())
            }
        };
        let actions = squashed
            .iter()
            .enumerate()
            .map(|(i, u)| low[i % du] + (u + 1.0) * (high[i % du] - low[i % du]) / 2.0)
            .collect();
        Acted {
            actions,
            squashed,
            states_before,
        }
    })
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to(tch::Device::Cpu).to_kind(Kind::Float).flatten(0, -1))
        .expect("f32 tensor")
}

/// Exploration noise per env: AR(1) Gaussian, `rho` = 0 for white noise.
struct Noise {
    rho: f32,
    values: Vec<f32>,
    du: usize,
}

impl Noise {
    fn new(k: usize, du: usize, rho: f32, rng: &mut SplitMix64) -> Self {
        Self {
            rho,
            values: rng.normals(k * du),
            du,
        }
    }
    fn advance(&mut self, rng: &mut SplitMix64) {
        let fresh = rng.normals(self.values.len());
        let keep = (1.0 - self.rho * self.rho).sqrt();
        for (v, n) in self.values.iter_mut().zip(fresh) {
            *v = self.rho * *v + keep * n;
        }
    }
    fn reset(&mut self, env: usize, rng: &mut SplitMix64) {
        let fresh = rng.normals(self.du);
        self.values[env * self.du..(env + 1) * self.du].copy_from_slice(&fresh);
    }
}

pub struct ActorContext {
    pub worker: usize,
    /// Workers in the run (they share the evaluation episodes).
    pub workers: usize,
    pub address: String,
    pub local: Option<Arc<LocalWorker>>,
    pub shared: Arc<Shared>,
    pub messages: Sender<ActorMessage>,
    pub config: Config,
    pub dims: Dims,
    pub privileged: Vec<(String, Feature)>,
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
    /// Training resets this worker slot has made (its env seeds derive from it).
    pub resets: Arc<AtomicU64>,
}

impl ActorContext {
    /// Batched inference on the acting copy of the networks (or, for `Mode::Deterministic`,
    /// the evaluation round's copy), off the async executor.
    fn act(
        &self,
        batch: &Batch,
        window: Option<&mut Window>,
        noise: &[f32],
        mode: Mode,
        rng: &mut SplitMix64,
    ) -> Acted {
        tokio::task::block_in_place(|| {
            let policy = if mode == Mode::Deterministic {
                &self.shared.eval_policy
            } else {
                &self.shared.policy
            };
            let nets = policy.lock().expect("policy lock");
            act(
                &nets,
                &self.dims,
                &batch.images,
                &batch.joints,
                window,
                noise,
                mode,
                rng,
                &self.action_low,
                &self.action_high,
            )
        })
    }
}

/// An episode being collected for one env.
#[derive(Default)]
struct Open {
    episode: Episode,
    successes: Vec<f64>,
}

impl Open {
    fn start(batch: &Batch, env: usize, ctx: &ActorContext, reset_privileged: &[f32]) -> Self {
        let mut open = Open::default();
        open.push_frame(
            &frame(&batch.images, env, ctx.dims.image_bytes()),
            &batch.joints,
            env,
            ctx,
            reset_privileged,
        );
        open
    }
    fn push_frame(
        &mut self,
        image: &[u8],
        joints: &[f32],
        env: usize,
        ctx: &ActorContext,
        privileged: &[f32],
    ) {
        let j = ctx.dims.joints as usize;
        self.episode.images.extend_from_slice(image);
        self.episode
            .joints
            .extend_from_slice(&joints[env * j..(env + 1) * j]);
        self.episode.privileged.extend_from_slice(privileged);
    }
}

fn frame(images: &[u8], env: usize, size: usize) -> Vec<u8> {
    images[env * size..(env + 1) * size].to_vec()
}

/// Runs until `shared.stop`: connects, acts, reconnects.
pub async fn run(ctx: ActorContext) {
    let deadline = Duration::from_secs_f64(ctx.config.run.worker_deadline_s);
    let mut backoff = Duration::from_millis(500);
    let mut rng = SplitMix64::new(ctx.config.run.seed).fork(1000 + ctx.worker as u64);
    let mut evals_done = ctx.shared.eval_round.load(Ordering::SeqCst);
    while !ctx.shared.stop.load(Ordering::SeqCst) {
        if let Some(local) = &ctx.local {
            if !local.ensure_running().await {
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(10));
                continue;
            }
        }
        let outcome = match EnvClient::connect(&ctx.address, deadline).await {
            Ok(mut client) => {
                let _ = ctx
                    .messages
                    .send(ActorMessage::Connected { worker: ctx.worker });
                backoff = Duration::from_millis(500);
                drive(&ctx, &mut client, &mut rng, &mut evals_done).await
            }
            Err(e) => Err(e),
        };
        match outcome {
            Ok(()) => return,
            Err(error) => {
                if ctx.shared.stop.load(Ordering::SeqCst) {
                    return;
                }
                warn!(worker = ctx.worker, address = %ctx.address, %error, "env worker dropped; its open episodes are discarded");
                let _ = ctx.messages.send(ActorMessage::Dropped {
                    worker: ctx.worker,
                    error: error.to_string(),
                });
                if let (Some(local), LearnerError::Deadline(_)) = (&ctx.local, &error) {
                    local.stop().await; // hung: ensure_running starts a fresh one
                }
                tokio::time::sleep(backoff).await;
                backoff = (backoff * 2).min(Duration::from_secs(10));
            }
        }
    }
}

fn check_spec(ctx: &ActorContext, client: &EnvClient) -> Result<()> {
    let spec = &client.spec;
    let dims = &ctx.dims;
    let fits = spec.image_shape.map(|d| d as i64) == dims.image
        && spec.joints as i64 == dims.joints
        && spec.action_dim as i64 == dims.action;
    if !fits {
        return Err(LearnerError::Worker {
            address: ctx.address.clone(),
            message: format!(
                "serves {} with other spaces than the first worker",
                spec.env_id
            ),
        });
    }
    Ok(())
}

async fn drive(
    ctx: &ActorContext,
    client: &mut EnvClient,
    rng: &mut SplitMix64,
    evals_done: &mut u64,
) -> Result<()> {
    check_spec(ctx, client)?;
    let k = client.spec.num_envs;
    let config = &ctx.config;
    let du = ctx.dims.action as usize;
    let image_bytes = ctx.dims.image_bytes();
    let state_size = { ctx.shared.policy.lock().expect("policy lock").state_size() };
    let memory_sizes = (state_size > 0).then_some((config.model.lstm_hidden, config.model.window));
    'session: loop {
        if ctx.shared.stop.load(Ordering::SeqCst) {
            return Ok(());
        }
        let round = ctx.shared.eval_round.load(Ordering::SeqCst);
        if round > *evals_done {
            let successes = evaluate(ctx, client, rng, round, memory_sizes).await?;
            *evals_done = round;
            let _ = ctx.messages.send(ActorMessage::Eval {
                worker: ctx.worker,
                round,
                successes,
            });
            continue;
        }
        // Training episodes, seeded from (seed, worker slot, reset count).
        let reset_index = ctx.resets.fetch_add(1, Ordering::SeqCst);
        let base = (config.run.seed as i64) * 1_000_003
            + (ctx.worker as i64) * 100_003
            + (reset_index as i64) * k as i64;
        let seeds: Vec<i64> = (0..k as i64).map(|i| base + i).collect();
        let mut batch = client.reset(&seeds, "").await?;
        let reset_privileged: Vec<Vec<f32>> = (0..k)
            .map(|i| privileged_of(&batch, &ctx.privileged, i))
            .collect();
        let mut window =
            memory_sizes.map(|(h, w)| Window::with_sizes(k as i64, h, w, tch::Device::Cpu));
        let mut noise = Noise::new(k, du, config.sac.noise_correlation as f32, rng);
        let mut open: Vec<Open> = (0..k)
            .map(|i| Open::start(&batch, i, ctx, &reset_privileged[i]))
            .collect();
        loop {
            if ctx.shared.stop.load(Ordering::SeqCst) {
                return Ok(());
            }
            if ctx.shared.eval_round.load(Ordering::SeqCst) > *evals_done {
                continue 'session; // open episodes are dropped for the evaluation
            }
            let started = Instant::now();
            wait_for_learner(ctx, *evals_done).await;
            let env_steps = ctx.shared.env_steps.load(Ordering::SeqCst);
            let mode = if env_steps < config.sac.warmup_steps {
                Mode::Random
            } else {
                Mode::Explore
            };
            noise.advance(rng);
            let acted = ctx.act(&batch, window.as_mut(), &noise.values, mode, rng);
            let next = client.step(&acted.actions).await?;
            ctx.shared.env_steps.fetch_add(k as u64, Ordering::SeqCst);
            let success = next.info("success").map(|s| s.to_vec());
            for i in 0..k {
                let o = &mut open[i];
                if !acted.states_before.is_empty() {
                    o.episode.states.extend_from_slice(
                        &acted.states_before[i * state_size..(i + 1) * state_size],
                    );
                }
                o.episode
                    .actions
                    .extend_from_slice(&acted.squashed[i * du..(i + 1) * du]);
                o.episode.rewards.push(next.rewards[i]);
                o.episode.terminal.push(next.terminated[i]);
                if let Some(s) = &success {
                    o.successes.push(s[i]);
                }
            }
            for (i, message) in &next.failures {
                warn!(worker = ctx.worker, env = i, %message, "env failed; its episode is discarded");
            }
            for i in 0..k {
                let failed = next.failures.iter().any(|(f, _)| *f == i);
                let ended = next.terminated[i] || next.truncated[i];
                if failed {
                    open[i] = Open::start(&next, i, ctx, &reset_privileged[i]);
                } else if ended {
                    let Some((_, image, joints)) = next.finals.iter().find(|(e, _, _)| *e == i)
                    else {
                        return Err(LearnerError::Protocol(format!(
                            "env {i} ended without a final observation"
                        )));
                    };
                    let privileged = privileged_of(&next, &ctx.privileged, i);
                    let mut done = std::mem::take(&mut open[i]);
                    done.push_frame(image, joints, 0, ctx, &privileged);
                    done.episode
                        .states
                        .extend(std::iter::repeat_n(0.0, state_size));
                    let ret = done.episode.rewards.iter().map(|&r| r as f64).sum();
                    let success = mean(&done.successes);
                    let message = ActorMessage::Episode {
                        worker: ctx.worker,
                        episode: Box::new(done.episode),
                        success,
                        ret,
                    };
                    if tokio::task::block_in_place(|| ctx.messages.send(message)).is_err() {
                        return Ok(()); // the learner is gone
                    }
                    open[i] = Open::start(&next, i, ctx, &reset_privileged[i]);
                } else {
                    let privileged = privileged_of(&next, &ctx.privileged, i);
                    open[i].push_frame(
                        &frame(&next.images, i, image_bytes),
                        &next.joints,
                        i,
                        ctx,
                        &privileged,
                    );
                    continue;
                }
                if let Some(window) = window.as_mut() {
                    window.clear(i as i64);
                }
                noise.reset(i, rng);
            }
            batch = next;
            ctx.shared
                .actor_ns
                .fetch_add(started.elapsed().as_nanos() as u64, Ordering::SeqCst);
        }
    }
}

/// Holds the actors back while they are more than `max_lead_steps` ahead of the updates.
async fn wait_for_learner(ctx: &ActorContext, evals_done: u64) {
    let sac = &ctx.config.sac;
    let started = Instant::now();
    loop {
        let env_steps = ctx.shared.env_steps.load(Ordering::SeqCst);
        let eval_pending = ctx.shared.eval_round.load(Ordering::SeqCst) > evals_done;
        let starved = !ctx.shared.learner_ready.load(Ordering::SeqCst);
        if env_steps < sac.warmup_steps
            || ctx.shared.stop.load(Ordering::SeqCst)
            || eval_pending
            || starved
        {
            break;
        }
        let owed = (env_steps - sac.warmup_steps) as f64 * sac.updates_per_step;
        let done = ctx.shared.updates.load(Ordering::SeqCst) as f64;
        if owed - done <= ctx.config.run.max_lead_steps as f64 * sac.updates_per_step {
            break;
        }
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    ctx.shared
        .env_wait_ns
        .fetch_add(started.elapsed().as_nanos() as u64, Ordering::SeqCst);
}

/// Deterministic episodes on the worker's K envs, with seeds of their own: this worker's
/// share of `eval_episodes`, in whole batches of K.
async fn evaluate(
    ctx: &ActorContext,
    client: &mut EnvClient,
    rng: &mut SplitMix64,
    round: u64,
    memory_sizes: Option<(i64, i64)>,
) -> Result<Vec<f64>> {
    let k = client.spec.num_envs;
    let batches = ctx
        .config
        .run
        .eval_episodes
        .div_ceil(ctx.workers.max(1) * k)
        .max(1);
    let mut scores = Vec::with_capacity(batches * k);
    for batch_index in 0..batches {
        let seeds: Vec<i64> = (0..k as i64)
            .map(|i| {
                2_000_000_000
                    + (round as i64) * 100_000
                    + (batch_index as i64) * 1_000
                    + (ctx.worker as i64) * 100
                    + i
            })
            .collect();
        scores.extend(evaluation_batch(ctx, client, rng, &seeds, memory_sizes).await?);
    }
    info!(
        worker = ctx.worker,
        round,
        episodes = scores.len(),
        "evaluation episodes done"
    );
    Ok(scores)
}

/// One deterministic episode on each of the K envs, reset with `seeds`: their success rates.
async fn evaluation_batch(
    ctx: &ActorContext,
    client: &mut EnvClient,
    rng: &mut SplitMix64,
    seeds: &[i64],
    memory_sizes: Option<(i64, i64)>,
) -> Result<Vec<f64>> {
    let k = seeds.len();
    let mut batch = client.reset(seeds, "").await?;
    let mut window =
        memory_sizes.map(|(h, w)| Window::with_sizes(k as i64, h, w, tch::Device::Cpu));
    let mut successes: Vec<Vec<f64>> = vec![vec![]; k];
    let mut ended = vec![false; k];
    while !ended.iter().all(|&e| e) {
        let acted = ctx.act(&batch, window.as_mut(), &[], Mode::Deterministic, rng);
        let next = client.step(&acted.actions).await?;
        for i in 0..k {
            if ended[i] {
                continue;
            }
            if let Some(s) = next.info("success") {
                successes[i].push(s[i]);
            }
            ended[i] = next.terminated[i] || next.truncated[i];
        }
        batch = next;
    }
    Ok(successes.iter().map(|s| mean(s)).collect())
}

pub fn mean(values: &[f64]) -> f64 {
    if values.is_empty() {
        f64::NAN
    } else {
        values.iter().sum::<f64>() / values.len() as f64
    }
}
