//! Acting: one tokio task per env worker. It keeps the worker's Session, acts for all K
//! envs at once (`acting`), collects whole episodes (`collector`) and hands them to the
//! learner over a bounded channel; between training episodes it plays the learner's
//! evaluation rounds. A worker that fails, hangs past the deadline or disconnects costs its
//! open episodes: the task reconnects with backoff (restarting a local worker process)
//! while the others go on.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crossbeam_channel::Sender;
use tracing::{info, warn};

use crate::algo::model::memory::Window;
use crate::algo::networks::Dims;
use crate::algo::replay::Layout;
use crate::config::{reset_options_json, Config};
use crate::envclient::{Batch, EnvClient};
use crate::error::{LearnerError, Result};
use crate::rng::{stream, EnvSeeds, Purpose, Rng};
use crate::runtime::action::{self, Acted, ActionBounds, Choice};
use crate::runtime::collector::{EpisodeCollector, FinishedEpisode, Frame, Transition};
use crate::runtime::coordination::Coordination;
use crate::runtime::env_shape::{privileged_of, reset_privileged_of};
use crate::runtime::local_worker::LocalWorker;
use crate::runtime::noise::{Noise, NoiseKind};

pub enum ActorMessage {
    Episode {
        worker: usize,
        /// The slot's Session the episode was played in (1, 2, ... per reconnection): an
        /// episode never spans two.
        session: u64,
        finished: Box<FinishedEpisode>,
    },
    Evaluation {
        worker: usize,
        round: u64,
        successes: Vec<f64>,
    },
    Connected {
        worker: usize,
        session: u64,
        address: String,
    },
    /// The Session failed: its open episodes are discarded; the actor reconnects.
    Dropped {
        worker: usize,
        session: u64,
        error: String,
    },
    /// The worker left the run (its name no longer resolves to it): its actor is stopped,
    /// and `session`, the last it opened, is over.
    Retired {
        worker: usize,
        session: u64,
        reason: String,
    },
}

/// Reconnection delays: doubling from `INITIAL` up to `MAX`, back to `INITIAL` once a
/// connection works.
#[derive(Clone, Debug)]
pub struct Backoff {
    delay: Duration,
}

impl Backoff {
    pub const INITIAL: Duration = Duration::from_millis(500);
    pub const MAX: Duration = Duration::from_secs(10);

    pub fn new() -> Self {
        Self {
            delay: Self::INITIAL,
        }
    }

    /// The delay to wait now; the next one is twice as long (at most `MAX`).
    pub fn next_delay(&mut self) -> Duration {
        let delay = self.delay;
        self.delay = (self.delay * 2).min(Self::MAX);
        delay
    }

    pub fn reset(&mut self) {
        self.delay = Self::INITIAL;
    }
}

impl Default for Backoff {
    fn default() -> Self {
        Self::new()
    }
}

/// What every actor of the run shares.
#[derive(Clone)]
pub struct ActorTemplate {
    pub coordination: Arc<Coordination>,
    pub messages: Sender<ActorMessage>,
    pub config: Config,
    pub dims: Dims,
    pub privileged: Vec<String>,
    pub bounds: ActionBounds,
}

/// What one actor task needs: the run's common part and its worker slot's own.
pub struct ActorContext {
    pub common: ActorTemplate,
    pub worker: usize,
    pub address: String,
    pub local: Option<Arc<LocalWorker>>,
    /// Training resets this worker slot has made (its env seeds continue from it).
    pub resets: Arc<AtomicU64>,
    /// Sessions this worker slot has opened, over all its actors (a slot's Sessions are
    /// numbered 1, 2, ... however often its worker leaves and comes back).
    pub sessions: Arc<AtomicU64>,
}

impl ActorContext {
    /// Batched inference on the acting copy of the networks (or, for
    /// `Choice::Deterministic`, the evaluation round's copy), off the async executor.
    fn act(&self, batch: &Batch, window: Option<&mut Window>, choice: Choice) -> Acted {
        tokio::task::block_in_place(|| {
            let coordination = &self.common.coordination;
            let nets = if matches!(choice, Choice::Deterministic) {
                coordination.evaluation_copy()
            } else {
                coordination.acting_copy()
            };
            action::act(&nets, batch, window, choice, &self.common.bounds)
        })
    }

    fn layout(&self) -> Layout {
        Layout {
            image: self.common.dims.image_bytes(),
            vector: self.common.dims.vector as usize,
            privileged: self.common.privileged.len(),
            state: self.state_size(),
            action: self.common.dims.action as usize,
        }
    }

    fn state_size(&self) -> usize {
        let model = &self.common.config.model;
        if model.kind.memory() {
            2 * model.lstm_hidden as usize
        } else {
            0
        }
    }

    /// A memory window for `envs` envs (the memory models).
    fn window(&self, envs: usize) -> Option<Window> {
        action::memory_window(&self.common.config.model, envs)
    }

    fn evaluation_pending(&self, evaluations_done: u64) -> bool {
        self.common.coordination.evaluations_opened() > evaluations_done
    }

    fn check_spec(&self, client: &EnvClient) -> Result<()> {
        let spec = &client.spec;
        let fits = spec.image_shape().map(|s| s.map(|d| d as i64)) == self.common.dims.image
            && spec.vector() as i64 == self.common.dims.vector
            && spec.action_dim as i64 == self.common.dims.action;
        if fits {
            Ok(())
        } else {
            Err(LearnerError::Worker {
                address: self.address.clone(),
                message: format!(
                    "serves {} with other spaces than the first worker",
                    spec.env_id
                ),
            })
        }
    }
}

/// One actor's own state across reconnections.
struct ActorState {
    /// Exploration noise and warm-up actions.
    rng: Rng,
    /// Training reset seeds of this worker slot.
    seeds: EnvSeeds,
    /// Resets a resumed run made before, whose seeds the first reset skips.
    resets_to_skip: u64,
    evaluations_done: u64,
    /// The slot's number of the Session open now.
    session: u64,
    /// Whether the Session open now has made a step: one that fails before its first
    /// (a worker that refuses every reset) keeps the backoff growing instead of
    /// reconnecting twice a second.
    stepped: bool,
}

/// Runs until the run stops: connects, acts, reconnects.
pub async fn run(ctx: ActorContext) {
    let deadline = Duration::from_secs_f64(ctx.common.config.run.worker_deadline_s);
    let seed = ctx.common.config.run.seed;
    let mut state = ActorState {
        rng: stream(seed, Purpose::Acting, ctx.worker as u64),
        seeds: EnvSeeds::new(seed, Purpose::TrainingResets, ctx.worker),
        // A resumed run continues the slot's seed sequence after its earlier resets, of K
        // seeds each (K is the worker's, known once connected).
        resets_to_skip: ctx.resets.load(Ordering::SeqCst),
        evaluations_done: ctx.common.coordination.evaluations_closed(),
        session: 0,
        stepped: false,
    };
    let mut backoff = Backoff::new();
    while !ctx.common.coordination.stopping() {
        if let Some(local) = &ctx.local {
            if !local.ensure_running().await {
                tokio::time::sleep(backoff.next_delay()).await;
                continue;
            }
        }
        let outcome = match EnvClient::connect(&ctx.address, deadline).await {
            Ok(mut client) => {
                state.session = ctx.sessions.fetch_add(1, Ordering::SeqCst) + 1;
                let _ = ctx.common.messages.send(ActorMessage::Connected {
                    worker: ctx.worker,
                    session: state.session,
                    address: ctx.address.clone(),
                });
                state.stepped = false;
                serve(&ctx, &mut client, &mut state).await
            }
            Err(e) => Err(e),
        };
        let Err(error) = outcome else { return };
        if ctx.common.coordination.stopping() {
            return;
        }
        if state.stepped {
            backoff.reset();
        }
        warn!(worker = ctx.worker, address = %ctx.address, %error, "env worker dropped; its open episodes are discarded");
        let _ = ctx.common.messages.send(ActorMessage::Dropped {
            worker: ctx.worker,
            session: state.session,
            error: error.to_string(),
        });
        if let (Some(local), LearnerError::Deadline(_)) = (&ctx.local, &error) {
            local.stop().await; // hung: ensure_running starts a fresh one
        }
        tokio::time::sleep(backoff.next_delay()).await;
    }
}

/// One Session: evaluation rounds when the learner asks, training episodes otherwise.
/// Ok when the run stops or the learner is gone; an error drops the worker.
async fn serve(ctx: &ActorContext, client: &mut EnvClient, state: &mut ActorState) -> Result<()> {
    ctx.check_spec(client)?;
    while !ctx.common.coordination.stopping() {
        let round = ctx.common.coordination.evaluations_opened();
        if round > state.evaluations_done {
            let successes = evaluate(ctx, client, round).await?;
            state.evaluations_done = round;
            state.stepped = true;
            let _ = ctx.common.messages.send(ActorMessage::Evaluation {
                worker: ctx.worker,
                round,
                successes,
            });
        } else if !train(ctx, client, state).await? {
            return Ok(()); // the learner is gone
        }
    }
    Ok(())
}

/// The K envs' open training episodes, with their memory window and noise.
struct TrainingEnvs {
    collectors: Vec<EpisodeCollector>,
    window: Option<Window>,
    noise: Noise,
    /// Each env's privileged state at its first reset: where an autoreset's response
    /// carries no reset info (an older server), the next episode starts from it again.
    reset_privileged: Vec<Vec<f32>>,
}

impl TrainingEnvs {
    fn start(ctx: &ActorContext, k: usize, batch: &Batch, rng: &mut Rng) -> Self {
        let reset_privileged: Vec<Vec<f32>> = (0..k)
            .map(|i| privileged_of(batch, &ctx.common.privileged, i))
            .collect();
        let collectors = (0..k)
            .map(|i| {
                EpisodeCollector::start(ctx.layout(), frame(ctx, batch, i, &reset_privileged[i]))
            })
            .collect();
        Self {
            collectors,
            window: ctx.window(k),
            noise: Noise::new(
                k,
                ctx.common.dims.action as usize,
                NoiseKind::of(&ctx.common.config.sac),
                rng,
            ),
            reset_privileged,
        }
    }

    /// Books one step of every env: the transitions, then for each env either its next
    /// frame, or (ended or failed) a fresh episode. Returns the episodes that ended.
    fn after_step(
        &mut self,
        ctx: &ActorContext,
        acted: &Acted,
        next: &Batch,
        rng: &mut Rng,
    ) -> Result<Vec<FinishedEpisode>> {
        let (state, du) = (ctx.state_size(), ctx.common.dims.action as usize);
        let success = next.info("success");
        for (i, collector) in self.collectors.iter_mut().enumerate() {
            let state_before = if state > 0 {
                &acted.states_before[i * state..(i + 1) * state]
            } else {
                &[]
            };
            let rows = i * du..(i + 1) * du;
            // Where an env played other actions than ours, the replay holds what it played.
            // The worker echoes the rows it did not change exactly, so those keep our
            // squashed action as it was (no round trip through the bounds).
            let executed = next
                .executed
                .as_ref()
                .map(|executed| &executed[rows.clone()])
                .filter(|executed| *executed != &acted.actions[rows.clone()])
                .map(|executed| ctx.common.bounds.to_squashed(executed));
            collector.record(Transition {
                state_before,
                action: executed.as_deref().unwrap_or(&acted.squashed[rows]),
                reward: next.rewards[i],
                terminal: next.terminated[i],
                success: success.map(|s| s[i]),
                executed_other: executed.is_some(),
            });
        }
        for (i, message) in &next.failures {
            warn!(worker = ctx.worker, env = i, %message, "env failed; its episode is discarded");
        }
        let mut finished = vec![];
        for i in 0..self.collectors.len() {
            let failed = next.failures.iter().any(|(f, _)| *f == i);
            let ended = next.terminated[i] || next.truncated[i];
            if !failed && !ended {
                let privileged = privileged_of(next, &ctx.common.privileged, i);
                self.collectors[i].observe(frame(ctx, next, i, &privileged));
                continue;
            }
            // Same-step autoreset: `next` already shows env i's new episode. Its first
            // privileged state is what that reset reported: in the final observation's
            // reset info, or (a failed env, which the server reset) in `next`'s info.
            let keys = &ctx.common.privileged;
            let last = next.final_of(i);
            let start = if failed {
                privileged_of(next, keys, i)
            } else {
                last.and_then(|l| reset_privileged_of(l, keys))
                    .unwrap_or_else(|| self.reset_privileged[i].clone())
            };
            let restarted = EpisodeCollector::start(ctx.layout(), frame(ctx, next, i, &start));
            let done = std::mem::replace(&mut self.collectors[i], restarted);
            if !failed {
                let Some(last) = last else {
                    return Err(LearnerError::Protocol(format!(
                        "env {i} ended without a final observation"
                    )));
                };
                let privileged = privileged_of(next, keys, i);
                finished.push(done.finish(Frame {
                    image: &last.image,
                    vector: &last.vector,
                    privileged: &privileged,
                }));
            }
            if let Some(window) = self.window.as_mut() {
                window.clear(i as i64);
            }
            self.noise.reset(i, rng);
        }
        Ok(finished)
    }
}

/// Env `env`'s frame in `batch`.
fn frame<'a>(ctx: &ActorContext, batch: &'a Batch, env: usize, privileged: &'a [f32]) -> Frame<'a> {
    let (size, j) = (
        ctx.common.dims.image_bytes(),
        ctx.common.dims.vector as usize,
    );
    Frame {
        image: &batch.images[env * size..(env + 1) * size],
        vector: &batch.vector[env * j..(env + 1) * j],
        privileged,
    }
}

/// Resets the K envs with the slot's next seeds and plays training episodes until the run
/// stops or an evaluation round is asked for (open episodes are then dropped). Returns false
/// when the learner has gone.
async fn train(ctx: &ActorContext, client: &mut EnvClient, state: &mut ActorState) -> Result<bool> {
    let k = client.spec.num_envs;
    let skipped = std::mem::take(&mut state.resets_to_skip);
    state.seeds.skip(skipped * k as u64);
    ctx.resets.fetch_add(1, Ordering::SeqCst);
    let seeds = state.seeds.take(k);
    let options = reset_options_json(&ctx.common.config.run.train_reset_options)?;
    let mut batch = client.reset_with_options(&seeds, "", &options).await?;
    let mut envs = TrainingEnvs::start(ctx, k, &batch, &mut state.rng);
    let sac = &ctx.common.config.sac;
    while !ctx.common.coordination.stopping() && !ctx.evaluation_pending(state.evaluations_done) {
        let started = Instant::now();
        wait_for_learner(ctx, state.evaluations_done).await;
        envs.noise.advance(&mut state.rng);
        let choice = if ctx.common.coordination.env_steps() < sac.warmup_steps {
            Choice::Random(&mut state.rng)
        } else {
            Choice::Explore(&envs.noise.values)
        };
        let acted = ctx.act(&batch, envs.window.as_mut(), choice);
        let next = client.step(&acted.actions).await?;
        ctx.common.coordination.count_env_steps(k as u64);
        state.stepped = true;
        for finished in envs.after_step(ctx, &acted, &next, &mut state.rng)? {
            let message = ActorMessage::Episode {
                worker: ctx.worker,
                session: state.session,
                finished: Box::new(finished),
            };
            if tokio::task::block_in_place(|| ctx.common.messages.send(message)).is_err() {
                return Ok(false);
            }
        }
        batch = next;
        ctx.common.coordination.add_acting_time(started.elapsed());
    }
    Ok(true)
}

/// Holds the actors back while they are too far ahead of the updates (the rule is
/// `Coordination::actors_must_wait`), or until an evaluation round opens.
async fn wait_for_learner(ctx: &ActorContext, evaluations_done: u64) {
    let started = Instant::now();
    while ctx.common.coordination.actors_must_wait() && !ctx.evaluation_pending(evaluations_done) {
        tokio::time::sleep(Duration::from_millis(2)).await;
    }
    ctx.common.coordination.add_env_wait(started.elapsed());
}

/// This worker's share of `run.eval_episodes` (in whole batches of its K envs): the
/// deterministic policy's episode success rates. Every round plays the same reset seeds
/// (the slot's evaluation stream), so rounds differ only in the weights they play.
async fn evaluate(ctx: &ActorContext, client: &mut EnvClient, round: u64) -> Result<Vec<f64>> {
    let k = client.spec.num_envs;
    let workers = ctx.common.coordination.active_workers();
    let batches = ctx
        .common
        .config
        .run
        .eval_episodes
        .div_ceil(workers * k)
        .max(1);
    let mut seeds = EnvSeeds::new(
        ctx.common.config.run.seed,
        Purpose::EvaluationResets,
        ctx.worker,
    );
    let options = reset_options_json(&ctx.common.config.run.eval_reset_options)?;
    let mut scores = Vec::with_capacity(batches * k);
    for _ in 0..batches {
        let (batch_seeds, window) = (seeds.take(k), ctx.window(k));
        let played = action::deterministic_episodes(
            client,
            &batch_seeds,
            "",
            &options,
            window,
            |_, b, w| ctx.act(b, w, Choice::Deterministic),
        );
        scores.extend(played.await?);
    }
    info!(
        worker = ctx.worker,
        round,
        episodes = scores.len(),
        "evaluation episodes done"
    );
    Ok(scores)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::networks::{Networks, VALVE};
    use crate::envclient::batch::Final;

    fn context() -> (ActorContext, crossbeam_channel::Receiver<ActorMessage>) {
        let config = Config::default(); // VACM: with memory, so states are recorded
        let dims = Dims {
            privileged: 1, // "angle", the info value: what the batch's level says
            ..VALVE
        };
        let nets = || Networks::new(&config, &dims, tch::Device::Cpu);
        let (messages, received) = crossbeam_channel::bounded(4);
        let ctx = ActorContext {
            common: ActorTemplate {
                coordination: Arc::new(Coordination::new(&config, (0, 0, 0), &[], nets(), nets())),
                messages,
                config: config.clone(),
                dims: dims.clone(),
                privileged: vec!["angle".into()],
                bounds: ActionBounds::new(&[0.0; 6], &[1.0; 6]),
            },
            worker: 0,
            address: "test".into(),
            local: None,
            resets: Arc::new(AtomicU64::new(0)),
            sessions: Arc::new(AtomicU64::new(0)),
        };
        (ctx, received)
    }

    fn observations(k: usize, level: u8) -> Batch {
        Batch {
            images: vec![level; k * VALVE.image_bytes()],
            vector: vec![level as f32; k * 9],
            rewards: vec![0.5; k],
            terminated: vec![false; k],
            truncated: vec![false; k],
            info: vec![("angle".into(), vec![level as f64; k])],
            ..Default::default()
        }
    }

    /// Env `env`'s ended episode: its last frame at `level`, its reset reporting `angle`.
    fn ended(env: usize, level: u8, angle: f64) -> Final {
        Final {
            env,
            image: vec![level; VALVE.image_bytes()],
            vector: vec![level as f32; 9],
            reset_info: vec![("angle".into(), angle)],
        }
    }

    #[test]
    fn an_ended_episode_is_handed_over_whole_and_a_failed_one_dropped() {
        let (ctx, _received) = context();
        let mut rng = stream(0, Purpose::Acting, 0);
        let reset = observations(2, 1);
        let mut envs = TrainingEnvs::start(&ctx, 2, &reset, &mut rng);
        let acted = ctx.act(&reset, envs.window.as_mut(), Choice::Deterministic);
        // Step 1: both go on.
        let next = observations(2, 2);
        assert!(envs
            .after_step(&ctx, &acted, &next, &mut rng)
            .unwrap()
            .is_empty());
        // Step 2: env 0's episode is truncated (its final frame comes aside, `next` shows
        // the new episode); env 1's env raised.
        let acted = ctx.act(&next, envs.window.as_mut(), Choice::Deterministic);
        let mut last = observations(2, 9);
        last.truncated[0] = true;
        last.finals = vec![ended(0, 3, 42.0)];
        last.failures = vec![(1, "boom".into())];
        let finished = envs.after_step(&ctx, &acted, &last, &mut rng).unwrap();
        assert_eq!(finished.len(), 1);
        let episode = &finished[0].episode;
        assert_eq!(episode.transitions(), 2);
        let frame = VALVE.image_bytes();
        assert_eq!(episode.images.len(), 3 * frame);
        // Frames: reset, step 1, then the final observation (not the new episode's).
        assert_eq!(
            [
                episode.images[0],
                episode.images[frame],
                episode.images[2 * frame]
            ],
            [1, 2, 3]
        );
        assert_eq!(episode.states.len(), 3 * ctx.state_size());
        assert_eq!(episode.privileged, [1.0, 2.0, 9.0], "each frame's own info");
        assert_eq!(finished[0].ret, 1.0);
        // Both envs start over: no transition yet, first frame from `last`.
        assert!(envs.collectors.iter().all(|c| c.transitions() == 0));
        // Their first privileged state is their reset's: the final observation's reset info
        // for env 0 (not the ended step's info, 9), the failed env's own info for env 1.
        let acted_again = ctx.act(&last, envs.window.as_mut(), Choice::Deterministic);
        let mut both_end = observations(2, 5);
        both_end.truncated = vec![true, true];
        both_end.finals = vec![ended(0, 6, 0.0), ended(1, 6, 0.0)];
        let next_episodes = envs
            .after_step(&ctx, &acted_again, &both_end, &mut rng)
            .unwrap();
        let firsts: Vec<f32> = next_episodes
            .iter()
            .map(|f| f.episode.privileged[0])
            .collect();
        assert_eq!(firsts, [42.0, 9.0]);
        // A protocol error: an episode that ends without its final observation.
        let acted = ctx.act(&both_end, envs.window.as_mut(), Choice::Deterministic);
        let mut broken = observations(2, 4);
        broken.terminated[1] = true;
        assert!(envs.after_step(&ctx, &acted, &broken, &mut rng).is_err());
    }

    #[test]
    fn the_replay_stores_the_actions_an_env_executed() {
        let (ctx, _received) = context();
        let mut rng = stream(0, Purpose::Acting, 0);
        let reset = observations(2, 1);
        let mut envs = TrainingEnvs::start(&ctx, 2, &reset, &mut rng);
        // Env 0 played its own actions (the bounds are [0, 1]); env 1's row is ours.
        let acted = ctx.act(&reset, envs.window.as_mut(), Choice::Deterministic);
        let mut next = observations(2, 2);
        let mut executed = vec![0.75; 6];
        executed.extend_from_slice(&acted.actions[6..]);
        next.executed = Some(executed);
        next.truncated = vec![true, true];
        next.finals = vec![ended(0, 3, 0.0), ended(1, 3, 0.0)];
        let finished = envs.after_step(&ctx, &acted, &next, &mut rng).unwrap();
        assert_eq!(finished[0].episode.actions, [0.5; 6]);
        assert_eq!(
            (finished[0].executed_steps, finished[1].executed_steps),
            (1, 0)
        );
        for (stored, ours) in finished[1].episode.actions.iter().zip(&acted.squashed[6..]) {
            assert!((stored - ours).abs() < 1e-6, "{stored} against {ours}");
        }
    }

    #[test]
    fn backoff_doubles_up_to_its_cap_and_resets() {
        let mut backoff = Backoff::new();
        let delays: Vec<Duration> = (0..7).map(|_| backoff.next_delay()).collect();
        assert_eq!(delays[0], Backoff::INITIAL);
        assert_eq!(delays[1], 2 * Backoff::INITIAL);
        assert_eq!(*delays.last().unwrap(), Backoff::MAX);
        assert!(delays.windows(2).all(|d| d[1] >= d[0]));
        backoff.reset();
        assert_eq!(backoff.next_delay(), Backoff::INITIAL);
    }
}
