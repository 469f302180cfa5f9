//! Every size and rate of a run, documented once, here.
//!
//! Defaults are the paper's where it gives them (da = 8, dy = 17, hidden 256, window 20,
//! batch 256, replay 1e6, one update per env step). What the paper does not give, and what
//! learning from pixels on this task needs beyond it, is an option with its default stated
//! and marked "not in the paper". A run writes its config to `config.toml`; `--config` reads
//! one back, and command-line flags override it.

use serde::{Deserialize, Serialize};

use crate::error::LearnerError;

/// The four models of the paper's Table I.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize, clap::ValueEnum)]
#[serde(rename_all = "lowercase")]
pub enum ModelKind {
    /// Plain SAC: CNN features + the vector observation, no attention, no memory (on an
    /// env without images: SAC from states, an MLP on the vector).
    Sac,
    /// Vision model: spatial attention over the CNN feature map, eq. (4).
    Vision,
    /// Cognition model: LSTM with contextual attention over a window, eqs. (1)-(3).
    Cognition,
    /// VACM: both.
    Vacm,
}

impl ModelKind {
    pub fn spatial_attention(self) -> bool {
        matches!(self, ModelKind::Vision | ModelKind::Vacm)
    }
    pub fn memory(self) -> bool {
        matches!(self, ModelKind::Cognition | ModelKind::Vacm)
    }
    pub fn name(self) -> &'static str {
        match self {
            ModelKind::Sac => "sac",
            ModelKind::Vision => "vision",
            ModelKind::Cognition => "cognition",
            ModelKind::Vacm => "vacm",
        }
    }
}

/// Sizes of the networks.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ModelConfig {
    /// Which of the four models.
    pub kind: ModelKind,
    /// da: image feature size after the CNN (paper: 8).
    pub image_feature: i64,
    /// Channels of the two convolutions (not in the paper).
    pub conv_channels: [i64; 2],
    /// Units of each hidden layer of the actor and critics (paper: 256).
    pub hidden: i64,
    /// Hidden layers of the actor and critics (the paper's wording allows one or more; 2 is
    /// SAC's usual).
    pub hidden_layers: usize,
    /// LSTM state size (not in the paper).
    pub lstm_hidden: i64,
    /// n: contextual-attention window, steps (paper: 20).
    pub window: i64,
    /// Size of the attention's scoring layer W in e = w^T tanh(W s + b) (not in the paper).
    pub attention_hidden: i64,
}

impl Default for ModelConfig {
    fn default() -> Self {
        Self {
            kind: ModelKind::Vacm,
            image_feature: 8,
            conv_channels: [16, 32],
            hidden: 256,
            hidden_layers: 2,
            lstm_hidden: 64,
            window: 20,
            attention_hidden: 32,
        }
    }
}

/// SAC and its update.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SacConfig {
    /// Samples per update: trained time steps, over all sampled sequences (paper: 256).
    pub batch: i64,
    /// Trained steps per sampled sequence of the memory models (batch / this = sequences
    /// per update). Consecutive steps share their frames, so each is encoded once; shorter
    /// sequences mean more independent ones per batch but more context frames per update
    /// (16 x 16 reached base success 0.9 on three VACM seeds of three, 8 x 32 on one, for
    /// about 10% more time per update: docs/experiments.md).
    pub sequence: i64,
    /// The same for the models without memory (shorter: their samples need no context,
    /// only the next frame, so short runs keep the batch diverse; long enough that most
    /// steps get their full `n_step` return).
    pub sequence_without_memory: i64,
    /// Replay capacity in transitions (paper: 1e6).
    pub replay_capacity: usize,
    /// Updates per env step (paper: 1).
    pub updates_per_step: f64,
    /// Discount (not in the paper; 0.95, a horizon of about 20 of the 80 steps, beat 0.99
    /// side by side for both SAC and VACM: docs/experiments.md).
    pub gamma: f64,
    /// Steps of reward summed before the critic target bootstraps (1: SAC's own one-step
    /// target; not in the paper). Off-policy without correction, as DrQ-v2 and Rainbow use
    /// it; a return is cut short at the end of its sampled span and at a true termination.
    pub n_step: usize,
    /// Polyak factor of the target critics.
    pub tau: f64,
    /// Learning rates.
    pub actor_lr: f64,
    pub critic_lr: f64,
    pub alpha_lr: f64,
    /// Initial entropy coefficient.
    pub init_alpha: f64,
    /// Entropy target per action dimension (target = this x du).
    pub target_entropy_per_dim: f64,
    /// Env steps of uniformly random actions before the policy acts and updates start
    /// (not in the paper).
    pub warmup_steps: u64,
    /// Multiplies rewards before they are learnt from (not in the paper; eq. 5 reaches
    /// +60 a step, and the entropy bonus must keep up with it).
    pub reward_scale: f64,
    /// The critics also read the env's privileged state, the info scalars its spec names
    /// in `critic_info_keys` (the valve env: the valve's angle and the target error), while
    /// the actor sees only its observation (Pinto et al. 2017; not in the paper). The policy
    /// and its saliency stay pixel-only. An env that declares none trains without them.
    pub asymmetric_critic: bool,
    /// Weight of an auxiliary loss: a linear head on the actor's features z predicts the
    /// privileged state (on the valve env: target error, valve and target angles, and the
    /// valve's angle modulo its 3-fold symmetry) from the observation and memory, trained with the critic
    /// loss (0: off; not in the paper). The critics can read that state directly, so
    /// without this the encoder has little reason to learn to see the valve; the actor
    /// reads z, so what the head forces into z is what the policy can use. The privileged
    /// state is recorded only with `asymmetric_critic`, so without it there is no head.
    pub auxiliary_weight: f64,
    /// Exploration noise that is correlated in time: each env's Gaussian draw is an AR(1)
    /// process with this coefficient (0: white noise, SAC's own; not in the paper).
    pub noise_correlation: f64,
    /// Coloured exploration noise in place of the AR(1) above: each env's episode is one
    /// draw of Gaussian noise with power spectrum 1/f^beta, this beta, over `noise_horizon`
    /// steps (0: off; 1: pink noise, Eberhard et al. 2023, "Pink Noise Is All You Need";
    /// 2: smoother still). Every time scale up to the episode's, where the AR(1) remembers
    /// a few steps. A lever against the plateaus (`runtime/noise.rs`); not in the paper.
    pub noise_color: f64,
    /// Steps of one coloured-noise sequence: the env's episode (the valve's is 80 steps);
    /// a longer episode goes on with a fresh sequence.
    pub noise_horizon: usize,
    /// Gradient-norm clip for every network.
    pub grad_clip: f64,
    /// DrQ's random shift of the sampled frames, in pixels each way, edges replicated
    /// (0: off; not in the paper). One offset per sampled sequence; acting sees the
    /// frames as rendered.
    pub random_shift: usize,
    /// Target networks for the encoder and memory too, not only the critic heads: the
    /// critic target then reads features of the Polyak-averaged representation (as DrQ and
    /// CURL do) at the cost of one more forward pass of it per update. Off: the target
    /// critics read the online features, which move with every update.
    pub target_representation: bool,
    /// The encoder's gradient also flows through the context frames before each trained
    /// span of the memory models (not in the paper). Off (R2D2's burn-in): those window - 1
    /// frames per sequence are encoded without a gradient; they still build the LSTM state
    /// and the attention windows, whose own weights keep their gradient.
    pub context_encoder_gradient: bool,
    /// Critic updates per actor and entropy-coefficient update (1: every update, SAC's
    /// own; 2: TD3's delayed policy update; not in the paper).
    pub actor_every: u64,
    /// The lowest temperature the losses use (0: none, SAC's own). The learned coefficient
    /// still follows the entropy target below it; the floor only keeps the policy from
    /// narrowing further while the entropy is at its target (a training aid: the temperature
    /// fell to ~0.02 by 20k env steps in every run, before any run had found the turning gait).
    pub alpha_floor: f64,
    /// Updates between resets of the actor and the critic heads to fresh initial weights,
    /// their optimiser state with them and the target critics re-synced, keeping the replay
    /// and the representation (Nikishin et al. 2022, "The Primacy Bias in Deep RL"; a
    /// training aid against an early commitment that later data cannot undo, not in the
    /// paper). 0: never (the default until evidence adopts it).
    pub reset_every: u64,
    /// With `reset_every`: reset the encoder, the memory and the auxiliary head too (all of
    /// the networks, as D'Oro et al. 2023 do), not only the heads.
    pub reset_representation: bool,
    /// The rate of a running average of the policy's weights (the representation and the
    /// actor), taken after every update: w_avg <- (1 - rate) w_avg + rate w (Polyak-Ruppert
    /// averaging; Nikishin et al. 2018 average RL weights so). Training never reads it; the
    /// checkpoint keeps it and `vacm eval --averaged` scores it, a final policy that does not
    /// hang on the last few updates (1 / rate is its horizon in updates; not in the paper).
    /// A reset (`reset_every`) leaves the average alone. 0: none (the default until
    /// evidence adopts it).
    pub policy_average: f64,
    /// The share of the run's budget (`run.steps`) from which the actor's and the critic's
    /// learning rates fall linearly, to `lr_anneal_to` of `actor_lr` and `critic_lr` at the
    /// budget's end, so that the policy a run ends with has settled rather than being
    /// caught mid-swing (the temperature's rate stays; `critic_lr` is also the encoder's,
    /// the memory's and the auxiliary head's; a training aid, not in the paper; adopted by
    /// the screen in docs/decisions.md, `annealsel`: 0.5 of 120k). In [0, 1]; 1: never.
    /// The schedule is read from the config at every update, so a resume that raises
    /// `run.steps` stretches it, and the rates climb back.
    pub lr_anneal_start: f64,
    /// The anneal's start as an absolute env step, in place of `lr_anneal_start` (0: the
    /// share decides), as the screening's runs set it (`sac.lr_anneal_from=60000`).
    pub lr_anneal_from: u64,
    /// The share of the learning rates left at `run.steps`, in (0, 1] (1: no anneal).
    pub lr_anneal_to: f64,
}

impl Default for SacConfig {
    fn default() -> Self {
        Self {
            batch: 256,
            sequence: 16,
            sequence_without_memory: 8,
            replay_capacity: 1_000_000,
            updates_per_step: 1.0,
            gamma: 0.95,
            n_step: 3,
            tau: 0.005,
            actor_lr: 3e-4,
            critic_lr: 3e-4,
            alpha_lr: 3e-4,
            init_alpha: 0.1,
            target_entropy_per_dim: -1.0,
            warmup_steps: 5_000,
            reward_scale: 0.1,
            asymmetric_critic: true,
            auxiliary_weight: 1.0,
            noise_correlation: 0.8,
            noise_color: 0.0,
            noise_horizon: 80,
            grad_clip: 10.0,
            random_shift: 2,
            target_representation: false,
            context_encoder_gradient: false,
            actor_every: 2,
            alpha_floor: 0.0,
            reset_every: 0,
            reset_representation: false,
            policy_average: 0.0,
            lr_anneal_start: 0.5,
            lr_anneal_from: 0,
            lr_anneal_to: 0.1,
        }
    }
}

/// Env workers and the flow between them and the learner.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct RunConfig {
    /// gymnasium id the workers host.
    pub env: String,
    /// Local worker processes to start (ignored with env_addr).
    pub workers: usize,
    /// Envs per worker (K).
    pub envs_per_worker: usize,
    /// Running workers to use instead of local ones (HOST:PORT, or one DNS name that
    /// resolves to many).
    pub env_addr: Vec<String>,
    /// Extra gymnasium.make options for local workers, as KEY=VALUE.
    pub env_options: Vec<String>,
    /// Reset options of the in-run evaluation's episodes, as KEY=VALUE (VALUE read as JSON
    /// where it parses, else a string, as the workers read env options), sent with each of
    /// their resets; the training episodes' resets carry `train_reset_options` instead.
    /// `valve_start=fixed` scores a run that trains from random valve starts on the task's
    /// own start. Empty: evaluation plays the training episodes' env. The env must accept
    /// them: it is asked once, at start. `vacm eval` does not read them (its `--env-option`
    /// sets the env it scores on).
    pub eval_reset_options: Vec<String>,
    /// Reset options of the training episodes, as KEY=VALUE (read as `eval_reset_options`
    /// are), sent with each training reset: at the run's start, after each in-run evaluation
    /// round but the last, and when a worker is reconnected or a run resumed; the worker's
    /// autoresets hold them in between. `scripted_episodes=1` has the valve env play its
    /// scripted gait in each env's first episode after such a reset (off: docs/decisions.md);
    /// the replay stores the actions an env reports it executed. The env must accept them: it
    /// is asked once, at start. The options the env declares for training
    /// (`Spec.training_reset_options_json`; the valve env's: `scripted_episodes=1`) join them
    /// at start, unless `env_train_reset_options` is off; an entry here wins over the env's
    /// for its key (`scripted_episodes=0`: none scripted). The run's `config.toml` records
    /// the joined list.
    pub train_reset_options: Vec<String>,
    /// Send the training reset options the env declares, under `train_reset_options`.
    pub env_train_reset_options: bool,
    /// Total env steps: the run's budget (120k: the budget the screening adopted,
    /// docs/decisions.md; `sac.lr_anneal_start` is a share of it).
    pub steps: u64,
    /// Seconds of wall time after which the run ends as if it had reached `steps`: final
    /// evaluation, checkpoint (0: no limit). Counted per invocation; `--resume` starts anew.
    /// The log warns when the last 10 minutes' env-step rate would reach the limit before
    /// `steps`.
    pub wall_time_limit_s: f64,
    /// Seed of everything: networks, sampling, exploration, env resets.
    pub seed: u64,
    /// Updates between weight copies to the actors.
    pub weight_sync_every: u64,
    /// Env steps the actors may run ahead of the learner's update budget before they
    /// wait (bounds the update-to-data ratio's drift).
    pub max_lead_steps: u64,
    /// Env steps between checkpoints.
    pub checkpoint_every: u64,
    /// Keep a copy of every checkpoint in `RUN/snapshots/ENV_STEPS/` (3-4 MB each for SAC
    /// on the valve env), for `vacm diagnose --snapshots` (off: only the latest is kept,
    /// and those of `keep_checkpoints_from`).
    pub keep_checkpoints: bool,
    /// The share of the budget (`run.steps`) from which every checkpoint is kept as
    /// `keep_checkpoints` keeps them: 0.75 keeps 90k, 100k and 110k of 120k at the default
    /// `checkpoint_every`, the candidates `vacm select` chooses among (docs/decisions.md,
    /// `annealsel`). In [0, 1]; 1: none.
    pub keep_checkpoints_from: f64,
    /// Keep the replay on disk (`RUN/replay/`, appended episode by episode, compressed),
    /// so that `--resume` continues with the replay the run stopped with instead of an
    /// empty one and a fresh warm-up. Costs: README, "Stopping and resuming".
    pub persist_replay: bool,
    /// Env steps between deterministic evaluations (0: none).
    pub eval_every: u64,
    /// Episodes per evaluation, shared by the workers and rounded up to whole batches of
    /// each worker's K envs. (On the base scene, reset is deterministic, so a deterministic
    /// policy plays the same episode on every env; the visual changes make them differ.)
    pub eval_episodes: usize,
    /// Seconds a worker may take to answer before it is dropped and reconnected.
    pub worker_deadline_s: f64,
    /// Seconds between lookups of a single `env_addr` name (a compose or swarm service):
    /// healthy replicas that appear join the run, replicas that leave are dropped, while
    /// training goes on (0: look it up once).
    pub rediscover_every_s: f64,
    /// Seconds to wait at start for a first healthy worker (workers may start after the
    /// learner).
    pub worker_wait_s: f64,
    /// Torch intra-op threads of the learner (0: torch's default).
    pub torch_threads: i32,
    /// "cpu" or "cuda".
    pub device: String,
    /// Number format of the networks' matmuls and convolutions: "auto" (bfloat16 where the
    /// CPU has AMX, read from its flags at start; float32 elsewhere and on CUDA),
    /// "float32" or "bfloat16". Weights, gradients and the optimiser are float32 in all.
    pub precision: crate::platform::Precision,
}

impl RunConfig {
    /// `wall_time_limit_s` as a duration (`None`: no limit).
    pub fn wall_time_limit(&self) -> Option<std::time::Duration> {
        (self.wall_time_limit_s > 0.0)
            .then(|| std::time::Duration::from_secs_f64(self.wall_time_limit_s))
    }
}

impl Default for RunConfig {
    fn default() -> Self {
        Self {
            env: "vacm/ValveScrew-v0".into(),
            workers: 2,
            envs_per_worker: 4,
            env_addr: vec![],
            env_options: vec![],
            eval_reset_options: vec![],
            train_reset_options: vec![],
            env_train_reset_options: true,
            steps: 120_000,
            wall_time_limit_s: 0.0,
            seed: 0,
            weight_sync_every: 10,
            max_lead_steps: 2_000,
            checkpoint_every: 10_000,
            keep_checkpoints: false,
            keep_checkpoints_from: 0.75,
            persist_replay: true,
            eval_every: 10_000,
            eval_episodes: 8,
            worker_deadline_s: 30.0,
            rediscover_every_s: 5.0,
            worker_wait_s: 300.0,
            torch_threads: 0,
            device: "cpu".into(),
            precision: Default::default(),
        }
    }
}

/// A whole run's configuration.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Config {
    pub model: ModelConfig,
    pub sac: SacConfig,
    pub run: RunConfig,
}

impl Config {
    pub fn from_toml(text: &str) -> Result<Self, LearnerError> {
        let config: Config =
            toml::from_str(text).map_err(|e| LearnerError::Config(e.to_string()))?;
        config.validate()?;
        Ok(config)
    }

    pub fn to_toml(&self) -> String {
        toml::to_string_pretty(self).expect("a config always serialises")
    }

    /// Sequences per update and trained steps per sequence.
    pub fn sequence_shape(&self) -> (i64, i64) {
        let steps = if self.model.kind.memory() {
            self.sac.sequence
        } else {
            self.sac.sequence_without_memory
        };
        (self.sac.batch / steps, steps)
    }

    /// Steps of context before the first trained step of a sequence.
    pub fn prefix(&self) -> i64 {
        if self.model.kind.memory() {
            self.model.window - 1
        } else {
            0
        }
    }

    /// Whether the checkpoint at `env_steps` is also kept as a snapshot
    /// (`run.keep_checkpoints`, `run.keep_checkpoints_from`).
    pub fn keeps_checkpoint(&self, env_steps: u64) -> bool {
        self.run.keep_checkpoints
            || (self.run.keep_checkpoints_from < 1.0
                && env_steps as f64 >= self.run.keep_checkpoints_from * self.run.steps as f64)
    }

    /// The env step the learning rates' anneal starts at (`sac.lr_anneal_from`, else
    /// `sac.lr_anneal_start` of `run.steps`), `None` for a run that never anneals.
    pub fn lr_anneal_begins(&self) -> Option<u64> {
        if self.sac.lr_anneal_from > 0 {
            return Some(self.sac.lr_anneal_from);
        }
        (self.sac.lr_anneal_start < 1.0 && self.sac.lr_anneal_to < 1.0)
            .then(|| (self.sac.lr_anneal_start * self.run.steps as f64).round() as u64)
    }

    /// The share of `actor_lr` and `critic_lr` that updates at `env_steps` use
    /// (`sac.lr_anneal_start`): 1 before the anneal, then linear to `lr_anneal_to` at
    /// `run.steps`, and that share past it.
    pub fn lr_scale(&self, env_steps: u64) -> f64 {
        let Some(from) = self.lr_anneal_begins() else {
            return 1.0;
        };
        if env_steps <= from {
            return 1.0;
        }
        let span = self.run.steps.saturating_sub(from).max(1);
        let done = ((env_steps - from) as f64 / span as f64).min(1.0);
        1.0 - done * (1.0 - self.sac.lr_anneal_to)
    }

    pub fn validate(&self) -> Result<(), LearnerError> {
        let bad = |m: String| Err(LearnerError::Config(m));
        if !(self.sac.lr_anneal_to > 0.0 && self.sac.lr_anneal_to <= 1.0) {
            return bad(format!(
                "sac.lr_anneal_to must lie in (0, 1], got {}",
                self.sac.lr_anneal_to
            ));
        }
        if !(0.0..=1.0).contains(&self.run.keep_checkpoints_from) {
            return bad(format!(
                "run.keep_checkpoints_from must lie in [0, 1] (a share of run.steps), got {}",
                self.run.keep_checkpoints_from
            ));
        }
        if !(0.0..=1.0).contains(&self.sac.lr_anneal_start) {
            return bad(format!(
                "sac.lr_anneal_start must lie in [0, 1] (a share of run.steps), got {}",
                self.sac.lr_anneal_start
            ));
        }
        if self.sac.lr_anneal_from > 0 && self.sac.lr_anneal_from >= self.run.steps {
            return bad(format!(
                "sac.lr_anneal_from ({}) must come before the budget's end (run.steps {})",
                self.sac.lr_anneal_from, self.run.steps
            ));
        }
        if self.model.image_feature < 1 || self.model.hidden < 1 || self.model.lstm_hidden < 1 {
            return bad("model sizes must be positive".into());
        }
        if self.model.window < 1 {
            return bad(format!(
                "model.window must be >= 1, got {}",
                self.model.window
            ));
        }
        let (sequences, steps) = self.sequence_shape();
        if steps < 1 || sequences < 1 || sequences * steps != self.sac.batch {
            return bad(format!(
                "sac.batch ({}) must be a positive multiple of the sequence length ({steps})",
                self.sac.batch
            ));
        }
        if !(self.sac.alpha_floor >= 0.0 && self.sac.alpha_floor.is_finite()) {
            return bad("sac.alpha_floor must be a finite number >= 0".into());
        }
        if !(0.0..1.0).contains(&self.sac.noise_correlation) {
            return bad("sac.noise_correlation must lie in [0, 1)".into());
        }
        if !(0.0..=4.0).contains(&self.sac.noise_color) {
            return bad("sac.noise_color must lie in [0, 4] (0: off, 1: pink)".into());
        }
        if self.sac.noise_color > 0.0 && self.sac.noise_horizon < 2 {
            return bad("sac.noise_horizon must be at least 2 steps".into());
        }
        if !(self.run.wall_time_limit_s >= 0.0 && self.run.wall_time_limit_s.is_finite()) {
            return bad("run.wall_time_limit_s must be a finite number >= 0".into());
        }
        if !(self.sac.auxiliary_weight >= 0.0 && self.sac.auxiliary_weight.is_finite()) {
            return bad("sac.auxiliary_weight must be a finite number >= 0".into());
        }
        if self.sac.n_step < 1 {
            return bad("sac.n_step must be >= 1".into());
        }
        if !(self.sac.gamma > 0.0 && self.sac.gamma <= 1.0) {
            return bad(format!(
                "sac.gamma must lie in (0, 1], got {}",
                self.sac.gamma
            ));
        }
        if self.sac.actor_every < 1 {
            return bad("sac.actor_every must be >= 1".into());
        }
        if self.sac.updates_per_step <= 0.0 {
            return bad("sac.updates_per_step must be > 0".into());
        }
        if self.run.workers == 0 && self.run.env_addr.is_empty() {
            return bad("run.workers must be >= 1 without run.env_addr".into());
        }
        if self.run.envs_per_worker == 0 {
            return bad("run.envs_per_worker must be >= 1".into());
        }
        if self.sac.replay_capacity < 1000 {
            return bad("sac.replay_capacity must be >= 1000".into());
        }
        reset_options_json(&self.run.eval_reset_options)?;
        reset_options_json(&self.run.train_reset_options)?;
        if !matches!(self.run.device.as_str(), "cpu" | "cuda") {
            return bad(format!(
                "run.device must be cpu or cuda, got {}",
                self.run.device
            ));
        }
        Ok(())
    }
}

/// KEY=VALUE reset options as a Reset's `options_json`: one JSON object, VALUE read as JSON
/// where it parses, else as a string; "" for none.
pub fn reset_options_json(options: &[String]) -> Result<String, LearnerError> {
    if options.is_empty() {
        return Ok(String::new());
    }
    let mut object = serde_json::Map::new();
    for option in options {
        let Some((key, value)) = option.split_once('=').filter(|(key, _)| !key.is_empty()) else {
            return Err(LearnerError::Config(format!(
                "reset option {option:?} is not KEY=VALUE"
            )));
        };
        let value =
            serde_json::from_str(value).unwrap_or_else(|_| serde_json::Value::String(value.into()));
        if object.insert(key.into(), value).is_some() {
            return Err(LearnerError::Config(format!(
                "reset option {key:?} is given twice"
            )));
        }
    }
    Ok(serde_json::Value::Object(object).to_string())
}

/// `options` (KEY=VALUE) with each of `declared`'s entries whose key they lack appended
/// as KEY=JSON: the run's own options win key by key, and joining twice changes nothing
/// (a resumed run's recorded list already holds the env's).
pub fn join_reset_options(
    options: &[String],
    declared: &serde_json::Map<String, serde_json::Value>,
) -> Vec<String> {
    let keys: Vec<&str> = options
        .iter()
        .map(|option| {
            option
                .split_once('=')
                .map_or(option.as_str(), |(key, _)| key)
        })
        .collect();
    let mut joined = options.to_vec();
    for (key, value) in declared {
        if !keys.contains(&key.as_str()) {
            joined.push(format!("{key}={value}"));
        }
    }
    joined
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_runs_own_reset_options_win_over_the_envs() {
        let declared = serde_json::json!({"scripted_episodes": 1, "tag": "warm"});
        let declared = declared.as_object().unwrap();
        let joined = join_reset_options(&["scripted_episodes=0".into()], declared);
        assert_eq!(joined, ["scripted_episodes=0", "tag=\"warm\""]);
        // What a resumed run reads back: joining again adds nothing.
        assert_eq!(join_reset_options(&joined, declared), joined);
        let parsed: serde_json::Value =
            serde_json::from_str(&reset_options_json(&joined).unwrap()).unwrap();
        assert_eq!(
            parsed,
            serde_json::json!({"scripted_episodes": 0, "tag": "warm"})
        );
        assert!(join_reset_options(&[], &serde_json::Map::new()).is_empty());
    }

    #[test]
    fn reset_options_become_one_json_object() {
        let options = |list: &[&str]| {
            reset_options_json(&list.iter().map(|s| s.to_string()).collect::<Vec<_>>())
        };
        assert_eq!(options(&[]).unwrap(), "");
        let json = options(&["valve_start=fixed", "episode_steps=12", "scale=[1,2]"]).unwrap();
        let parsed: serde_json::Value = serde_json::from_str(&json).unwrap();
        assert_eq!(
            parsed,
            serde_json::json!({"valve_start": "fixed", "episode_steps": 12, "scale": [1, 2]})
        );
        for bad in [&["valve_start"][..], &["=fixed"], &["a=1", "a=2"]] {
            let error = options(bad).unwrap_err().to_string();
            assert!(error.contains("reset option"), "{error}");
        }
        let mut config = Config::default();
        config.run.eval_reset_options = vec!["no-equals-sign".into()];
        assert!(config.validate().is_err());
    }

    #[test]
    fn the_last_quarter_of_the_budget_keeps_its_checkpoints() {
        let mut config = Config::default();
        assert!(!config.keeps_checkpoint(89_996) && config.keeps_checkpoint(90_004));
        config.run.keep_checkpoints_from = 1.0;
        assert!(!config.keeps_checkpoint(120_004), "1: none");
        config.run.keep_checkpoints = true;
        assert!(config.keeps_checkpoint(5_000), "every one");
        config.run.keep_checkpoints_from = 1.5;
        assert!(config
            .validate()
            .unwrap_err()
            .to_string()
            .contains("keep_checkpoints_from"));
    }

    #[test]
    fn the_learning_rates_anneal_linearly_from_their_step_to_the_budget() {
        let mut config = Config::default();
        // The default: from half the budget, as the screening's `sac.lr_anneal_from=60000`
        // of 120k, which the share follows when the budget changes.
        assert_eq!(config.run.steps, 120_000);
        assert_eq!(config.lr_anneal_begins(), Some(60_000));
        assert!((config.lr_scale(90_000) - 0.55).abs() < 1e-12);
        config.run.steps = 200_000;
        assert_eq!(config.lr_anneal_begins(), Some(100_000));
        config.sac.lr_anneal_start = 1.0;
        assert_eq!(config.lr_scale(199_000), 1.0, "a share of 1: never");
        config.sac.lr_anneal_start = 0.5;
        config.sac.lr_anneal_to = 1.0;
        assert_eq!(config.lr_anneal_begins(), None, "a floor of 1: never");
        for bad in [-0.1, 1.5, f64::NAN] {
            config.sac.lr_anneal_start = bad;
            assert!(config
                .validate()
                .unwrap_err()
                .to_string()
                .contains("lr_anneal_start"));
        }
        config.sac.lr_anneal_start = 1.0;
        // An absolute step wins over the share.
        config.run.steps = 120_000;
        config.sac.lr_anneal_from = 60_000;
        config.sac.lr_anneal_to = 0.1;
        config.validate().unwrap();
        assert_eq!(config.lr_scale(0), 1.0);
        assert_eq!(config.lr_scale(60_000), 1.0);
        assert!((config.lr_scale(90_000) - 0.55).abs() < 1e-12);
        assert!((config.lr_scale(120_000) - 0.1).abs() < 1e-12);
        assert!(
            (config.lr_scale(130_000) - 0.1).abs() < 1e-12,
            "held past the budget"
        );
        config.sac.lr_anneal_from = 120_000;
        assert!(config
            .validate()
            .unwrap_err()
            .to_string()
            .contains("lr_anneal_from"));
        config.sac.lr_anneal_from = 60_000;
        for bad in [0.0, 1.5, f64::NAN] {
            config.sac.lr_anneal_to = bad;
            assert!(config
                .validate()
                .unwrap_err()
                .to_string()
                .contains("lr_anneal_to"));
        }
    }

    #[test]
    fn defaults_are_the_papers() {
        let c = Config::default();
        assert_eq!(c.model.image_feature + 9, 17); // dy
        assert_eq!(c.model.window, 20);
        assert_eq!(c.model.hidden, 256);
        assert_eq!(c.sac.batch, 256);
        assert_eq!(c.sac.replay_capacity, 1_000_000);
        assert_eq!(c.sac.updates_per_step, 1.0);
        c.validate().unwrap();
    }

    #[test]
    fn toml_round_trip_and_unknown_keys() {
        let c = Config::default();
        assert_eq!(Config::from_toml(&c.to_toml()).unwrap(), c);
        let err = Config::from_toml("[sac]\nbatchsize = 3\n").unwrap_err();
        assert!(err.to_string().contains("batchsize"), "{err}");
        let err = Config::from_toml("[sac]\nbatch = 100\nsequence = 32\n").unwrap_err();
        assert!(err.to_string().contains("multiple"), "{err}");
    }

    #[test]
    fn coloured_noise_settings_are_checked() {
        let mut c = Config::default();
        c.sac.noise_color = 1.0;
        c.validate().unwrap();
        c.sac.noise_horizon = 1;
        let err = c.validate().unwrap_err();
        assert!(err.to_string().contains("noise_horizon"), "{err}");
        c.sac.noise_horizon = 80;
        c.sac.noise_color = f64::NAN;
        let err = c.validate().unwrap_err();
        assert!(err.to_string().contains("noise_color"), "{err}");
        // A config written before the option existed reads as white-or-AR(1) noise.
        let old = Config::from_toml("[sac]\nnoise_correlation = 0.8\n").unwrap();
        assert_eq!((old.sac.noise_color, old.sac.noise_horizon), (0.0, 80));
    }

    #[test]
    fn non_recurrent_models_sample_short_spans_without_context() {
        let mut c = Config::default();
        c.model.kind = ModelKind::Sac;
        assert_eq!(c.sequence_shape(), (32, 8));
        assert_eq!(c.prefix(), 0);
        c.model.kind = ModelKind::Vacm;
        assert_eq!(c.sequence_shape(), (16, 16));
        assert_eq!(c.prefix(), 19);
    }
}
