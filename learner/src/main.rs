//! `vacm`: train, benchmark and inspect VACM's models. Each subcommand's arguments and
//! work live in its own module under `vacm::cmd`; this file parses and dispatches.

use clap::{Parser, Subcommand};
use tracing_subscriber::EnvFilter;

use vacm::cmd;

#[derive(Parser)]
#[command(name = "vacm", version = vacm::CODE_VERSION, about = "SAC with the vision-aware cognition model, from pixels")]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Train a model. By default on W local env workers it starts and stops itself.
    Train(Box<cmd::train::TrainArgs>),
    /// Evaluate a trained run's policy on each scenario, on held-out seeds.
    Eval(cmd::eval::EvalArgs),
    /// Table I: train every (model, seed) not yet trained, evaluate each, write the table.
    Reproduce(cmd::reproduce::ReproduceArgs),
    /// Saliency maps of one episode: perturbation saliency (SAC, Cognition Model) or the
    /// model's own spatial attention (Vision Model, VACM), as a strip, a GIF and data.
    Saliency(cmd::saliency::SaliencyArgs),
    /// The reproduction as one static HTML page (Table I beside the paper's, statistics,
    /// curves, saliency, configs): `python -m vacm_analysis report`.
    Report(cmd::report::ReportArgs),
    /// Time updates (per model, and against naive re-encoding) and end-to-end env steps.
    Bench(cmd::bench::BenchArgs),
    /// What a policy does on one deterministic episode and the state of its networks
    /// (actions and their saturation, Q against observed returns, the auxiliary head's
    /// error, dormant units), for one set of weights or every kept checkpoint.
    Diagnose(cmd::diagnose::DiagnoseArgs),
    /// The policy a finished run is scored by, chosen among its last kept checkpoints on
    /// validation episodes of its own, then scored on held-out ones.
    Select(cmd::select::SelectArgs),
    /// Print the default config (every hyperparameter) as TOML.
    Config,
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
    let cli = Cli::parse();
    // Before the first tensor: it decides whether freed tensors' memory stays in the process.
    let freed_memory = vacm::platform::FreedMemory::apply_from_env()?;
    tracing::debug!(freed_memory = freed_memory.name(), "allocator");
    match cli.command {
        Command::Config => cmd::config::run(),
        Command::Bench(args) => cmd::bench::run(args).await?,
        Command::Eval(args) => {
            cmd::eval::run(args).await?;
        }
        Command::Reproduce(args) => cmd::reproduce::run(args).await?,
        Command::Report(args) => cmd::report::run(args)?,
        Command::Saliency(args) => {
            cmd::saliency::run(args).await?;
        }
        Command::Train(args) => cmd::train::run(*args).await?,
        Command::Diagnose(args) => {
            cmd::diagnose::run(args).await?;
        }
        Command::Select(args) => {
            cmd::select::run(args).await?;
        }
    }
    Ok(())
}
