//! `vacm train`: its arguments, the config they build, and the run.

use std::path::PathBuf;

use clap::Args;

use crate::config::{Config, ModelKind};
use crate::error::{LearnerError, Result};
use crate::runtime::checkpoint;
use crate::runtime::run_dir::RunDir;
use crate::runtime::train::{self, TrainOptions};

#[derive(Args, Debug)]
pub struct TrainArgs {
    /// Which model: sac, vision (spatial attention), cognition (LSTM + contextual
    /// attention) or vacm (both).
    #[arg(long, value_enum)]
    pub model: Option<ModelKind>,
    /// gymnasium id the workers host (vacm/ValveScrew-v0; vacm/Mock-v0 for the mock).
    #[arg(long)]
    pub env: Option<String>,
    /// Seed of the networks, sampling, exploration and env resets.
    #[arg(long)]
    pub seed: Option<u64>,
    /// Env steps to train for.
    #[arg(long)]
    pub steps: Option<u64>,
    /// Local env-worker processes to start.
    #[arg(long)]
    pub workers: Option<usize>,
    /// Envs per worker (K).
    #[arg(long)]
    pub envs_per_worker: Option<usize>,
    /// A TOML config (see `vacm config`); flags override it.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Run folder: config, metrics, TensorBoard events, checkpoints, worker logs.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Continue the run in this folder from its checkpoint (its config.toml is used).
    #[arg(long, conflicts_with = "out")]
    pub resume: Option<PathBuf>,
    /// With --out: continue the run there if it has a checkpoint, else start it (a
    /// restarted container picks up where it stopped).
    #[arg(long, requires = "out")]
    pub resume_if_present: bool,
    /// Use running workers instead of local ones: HOST:PORT, repeatable, or one DNS name
    /// that resolves to many replicas.
    #[arg(long = "env-addr")]
    pub env_addr: Vec<String>,
    /// gymnasium.make option for local workers, KEY=VALUE (repeatable).
    #[arg(long = "env-option")]
    pub env_option: Vec<String>,
    /// Reset option of the in-run evaluation's episodes, KEY=VALUE (repeatable), e.g.
    /// --eval-reset-option valve_start=fixed beside --env-option valve_start=random.
    #[arg(long = "eval-reset-option")]
    pub eval_reset_option: Vec<String>,
    /// Reset option of the training episodes, KEY=VALUE (repeatable), e.g.
    /// --train-reset-option scripted_episodes=1 (the valve env's scripted gait).
    #[arg(long = "train-reset-option")]
    pub train_reset_option: Vec<String>,
    /// cpu or cuda.
    #[arg(long)]
    pub device: Option<String>,
    /// Any other config entry, SECTION.KEY=VALUE with a TOML value (repeatable), e.g.
    /// --set sac.reward_scale=0.1 --set model.lstm_hidden=128.
    #[arg(long = "set")]
    pub set: Vec<String>,
    /// No progress bar (periodic status lines are still logged).
    #[arg(long)]
    pub no_progress: bool,
}

/// `config` with one `SECTION.KEY=VALUE` assignment (a TOML value) applied.
pub fn apply_set(config: Config, assignment: &str) -> Result<Config> {
    let form =
        || LearnerError::Config(format!("--set takes SECTION.KEY=VALUE, got {assignment:?}"));
    let (path, value) = assignment.split_once('=').ok_or_else(form)?;
    let (section, key) = path.split_once('.').ok_or_else(form)?;
    let mut tree = toml::Value::try_from(&config)
        .map_err(|e| LearnerError::Config(format!("config as TOML: {e}")))?;
    let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .map(|t| t["v"].clone())
        .unwrap_or_else(|_| toml::Value::String(value.to_string()));
    let table = tree
        .get_mut(section)
        .and_then(|s| s.as_table_mut())
        .ok_or_else(|| LearnerError::Config(format!("no config section {section:?}")))?;
    if !table.contains_key(key) {
        return Err(LearnerError::Config(format!(
            "no config entry {section}.{key}; see `vacm config`"
        )));
    }
    table.insert(key.to_string(), parsed);
    tree.try_into()
        .map_err(|e| LearnerError::Config(format!("--set {assignment}: {e}")))
}

/// The run's config, its folder and whether it resumes, from the flags (over `--config`,
/// over the defaults; a resumed run starts from its own saved config).
pub fn build_config(args: &TrainArgs) -> Result<(Config, RunDir, bool)> {
    let resumable = args
        .out
        .clone()
        .filter(|out| args.resume_if_present && checkpoint::has_checkpoint(&RunDir::new(out)));
    let (mut config, out, resume) = if let Some(run) = args.resume.as_ref().or(resumable.as_ref()) {
        let run = RunDir::new(run);
        (run.read_config()?, run, true)
    } else {
        let config =
            match &args.config {
                Some(path) => Config::from_toml(&std::fs::read_to_string(path).map_err(|e| {
                    LearnerError::Config(format!("--config {}: {e}", path.display()))
                })?)?,
                None => Config::default(),
            };
        let model = args.model.unwrap_or(config.model.kind);
        let out = args.out.clone().unwrap_or_else(|| {
            PathBuf::from(format!(
                "runs/{}-seed{}",
                model.name(),
                args.seed.unwrap_or(config.run.seed)
            ))
        });
        (config, RunDir::new(out), false)
    };
    if let Some(model) = args.model {
        config.model.kind = model;
    }
    if let Some(env) = &args.env {
        config.run.env = env.clone();
    }
    if let Some(seed) = args.seed {
        config.run.seed = seed;
    }
    if let Some(steps) = args.steps {
        config.run.steps = steps;
    }
    if let Some(workers) = args.workers {
        config.run.workers = workers;
    }
    if let Some(k) = args.envs_per_worker {
        config.run.envs_per_worker = k;
    }
    if !args.env_addr.is_empty() {
        config.run.env_addr = args.env_addr.clone();
    }
    if !args.env_option.is_empty() {
        config.run.env_options = args.env_option.clone();
    }
    if !args.eval_reset_option.is_empty() {
        config.run.eval_reset_options = args.eval_reset_option.clone();
    }
    if !args.train_reset_option.is_empty() {
        config.run.train_reset_options = args.train_reset_option.clone();
    }
    if let Some(device) = &args.device {
        config.run.device = device.clone();
    }
    for assignment in &args.set {
        config = apply_set(config, assignment)?;
    }
    config.validate()?;
    Ok((config, out, resume))
}

/// Runs `vacm train`: the summary goes to stdout, the run's folder to stderr.
pub async fn run(args: TrainArgs) -> Result<()> {
    let (config, run, resume) = build_config(&args)?;
    let progress = !args.no_progress && std::io::IsTerminal::is_terminal(&std::io::stderr());
    // Ctrl-C ends the run early, with a checkpoint.
    let shutdown = async {
        if tokio::signal::ctrl_c().await.is_err() {
            std::future::pending::<()>().await;
        }
    };
    let root = run.root().to_path_buf();
    let summary = train::train(
        config,
        TrainOptions {
            run,
            resume,
            progress,
        },
        shutdown,
    )
    .await?;
    println!(
        "{}",
        serde_json::to_string_pretty(&summary).unwrap_or_default()
    );
    eprintln!("run written to {}", root.display());
    Ok(())
}
