//! `vacm`: train, benchmark and inspect VACM's models.

use std::path::PathBuf;

use anyhow::{bail, Context};
use clap::{Args, Parser, Subcommand};
use tracing_subscriber::EnvFilter;

use vacm::config::{Config, ModelKind};
use vacm::runtime::train::{self, TrainOptions};

#[derive(Parser)]
#[command(name = "vacm", version = vacm::CODE_VERSION, about = "SAC with the vision-aware cognition model, from pixels")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train a model. By default on W local env workers it starts and stops itself.
    Train(Box<TrainArgs>),
    /// Evaluate a trained run's policy on each scenario, on held-out seeds.
    Eval(vacm::cmd::eval::EvalArgs),
    /// Table I: train every (model, seed) not yet trained, evaluate each, write the table.
    Reproduce(vacm::cmd::reproduce::ReproduceArgs),
    /// Saliency maps of one episode: perturbation saliency (SAC, Cognition Model) or the
    /// model's own spatial attention (Vision Model, VACM), as a strip, a GIF and data.
    Saliency(vacm::cmd::saliency::SaliencyArgs),
    /// The reproduction as one static HTML page (Table I beside the paper's, statistics,
    /// curves, saliency, configs): `python -m vacm_analysis report`.
    Report(ReportArgs),
    /// Time updates (per model, and against naive re-encoding) and end-to-end env steps.
    Bench(vacm::cmd::bench::BenchArgs),
    /// Print the default config (every hyperparameter) as TOML.
    Config,
}

#[derive(Args)]
struct ReportArgs {
    /// Table I's folder (`vacm reproduce --out`).
    #[arg(long, default_value = "results/table1")]
    results: PathBuf,
    /// The kept runs (`vacm reproduce --keep`).
    #[arg(long, default_value = "results/runs")]
    runs: PathBuf,
    /// Saliency strips and GIFs (`vacm saliency --out`).
    #[arg(long, default_value = "results/saliency")]
    saliency: PathBuf,
    #[arg(long, default_value = "report")]
    out: PathBuf,
}

#[derive(Args)]
struct TrainArgs {
    /// Which model: sac, vision (spatial attention), cognition (LSTM + contextual
    /// attention) or vacm (both).
    #[arg(long, value_enum)]
    model: Option<ModelKind>,
    /// gymnasium id the workers host (vacm/ValveScrew-v0; vacm/Mock-v0 for the mock).
    #[arg(long)]
    env: Option<String>,
    /// Seed of the networks, sampling, exploration and env resets.
    #[arg(long)]
    seed: Option<u64>,
    /// Env steps to train for.
    #[arg(long)]
    steps: Option<u64>,
    /// Local env-worker processes to start.
    #[arg(long)]
    workers: Option<usize>,
    /// Envs per worker (K).
    #[arg(long)]
    envs_per_worker: Option<usize>,
    /// A TOML config (see `vacm config`); flags override it.
    #[arg(long)]
    config: Option<PathBuf>,
    /// Run folder: config, metrics, TensorBoard events, checkpoints, worker logs.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Continue the run in this folder from its checkpoint (its config.toml is used).
    #[arg(long, conflicts_with = "out")]
    resume: Option<PathBuf>,
    /// With --out: continue the run there if it has a checkpoint, else start it (a
    /// restarted container picks up where it stopped).
    #[arg(long, requires = "out")]
    resume_if_present: bool,
    /// Use running workers instead of local ones: HOST:PORT, repeatable, or one DNS name
    /// that resolves to many replicas.
    #[arg(long = "env-addr")]
    env_addr: Vec<String>,
    /// gymnasium.make option for local workers, KEY=VALUE (repeatable).
    #[arg(long = "env-option")]
    env_option: Vec<String>,
    /// cpu or cuda.
    #[arg(long)]
    device: Option<String>,
    /// Any other config entry, SECTION.KEY=VALUE with a TOML value (repeatable), e.g.
    /// --set sac.reward_scale=0.1 --set model.lstm_hidden=128.
    #[arg(long = "set")]
    set: Vec<String>,
    /// No progress bar (periodic status lines are still logged).
    #[arg(long)]
    no_progress: bool,
}

fn apply_set(config: Config, assignment: &str) -> anyhow::Result<Config> {
    let (path, value) = assignment
        .split_once('=')
        .context("--set takes SECTION.KEY=VALUE")?;
    let (section, key) = path
        .split_once('.')
        .context("--set takes SECTION.KEY=VALUE")?;
    let mut tree = toml::Value::try_from(&config)?;
    let parsed: toml::Value = toml::from_str::<toml::Table>(&format!("v = {value}"))
        .map(|t| t["v"].clone())
        .unwrap_or_else(|_| toml::Value::String(value.to_string()));
    let table = tree
        .get_mut(section)
        .and_then(|s| s.as_table_mut())
        .with_context(|| format!("no config section {section:?}"))?;
    if !table.contains_key(key) {
        bail!("no config entry {section}.{key}; see `vacm config`");
    }
    table.insert(key.to_string(), parsed);
    Ok(tree.try_into()?)
}

fn build_config(args: &TrainArgs) -> anyhow::Result<(Config, PathBuf, bool)> {
    let resumable = args
        .out
        .clone()
        .filter(|out| args.resume_if_present && vacm::runtime::checkpoint::has_checkpoint(out));
    let (mut config, out, resume) = if let Some(run) = args.resume.as_ref().or(resumable.as_ref()) {
        let text = std::fs::read_to_string(run.join("config.toml"))
            .with_context(|| format!("{} has no config.toml to resume", run.display()))?;
        (Config::from_toml(&text)?, run.clone(), true)
    } else {
        let config = match &args.config {
            Some(path) => Config::from_toml(
                &std::fs::read_to_string(path)
                    .with_context(|| format!("reading {}", path.display()))?,
            )?,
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
        (config, out, false)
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
    if let Some(device) = &args.device {
        config.run.device = device.clone();
    }
    for assignment in &args.set {
        config = apply_set(config, assignment)?;
    }
    config.validate()?;
    Ok((config, out, resume))
}

#[tokio::main]
async fn main() -> anyhow::Result<()> {
    tracing_subscriber::fmt()
        .with_env_filter(
            EnvFilter::try_from_default_env().unwrap_or_else(|_| EnvFilter::new("info")),
        )
        .with_writer(std::io::stderr)
        // Colour codes only for a person at a terminal, not in a log file or a pipe.
        .with_ansi(std::io::IsTerminal::is_terminal(&std::io::stderr()))
        .init();
    match Cli::parse().command {
        Command::Config => print!("{}", Config::default().to_toml()),
        Command::Bench(args) => vacm::cmd::bench::run(args).await?,
        Command::Eval(args) => {
            vacm::cmd::eval::run(args).await?;
        }
        Command::Reproduce(args) => vacm::cmd::reproduce::run(args).await?,
        Command::Report(args) => {
            let status = std::process::Command::new(vacm::runtime::local_worker::python())
                .args(["-m", "vacm_analysis", "report", "--results"])
                .arg(&args.results)
                .arg("--runs")
                .arg(&args.runs)
                .arg("--saliency")
                .arg(&args.saliency)
                .arg("--out")
                .arg(&args.out)
                .status()?;
            anyhow::ensure!(
                status.success(),
                "python -m vacm_analysis report failed ({status})"
            );
        }
        Command::Saliency(args) => {
            vacm::cmd::saliency::run(args).await?;
        }
        Command::Train(args) => {
            let (config, out, resume) = build_config(&args)?;
            let progress =
                !args.no_progress && std::io::IsTerminal::is_terminal(&std::io::stderr());
            // Ctrl-C ends the run early, with a checkpoint.
            let shutdown = async {
                if tokio::signal::ctrl_c().await.is_err() {
                    std::future::pending::<()>().await;
                }
            };
            let summary = train::train(
                config,
                TrainOptions {
                    out: out.clone(),
                    resume,
                    progress,
                },
                shutdown,
            )
            .await?;
            println!("{}", serde_json::to_string_pretty(&summary)?);
            eprintln!("run written to {}", out.display());
        }
    }
    Ok(())
}
