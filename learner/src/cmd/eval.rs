//! `vacm eval`: a trained policy's deterministic success rate on each scenario, on seeds no
//! training run or in-run evaluation uses (`rng::Purpose::HeldOutResets`, the range
//! `[2^62, 2^62 + 2^61)`; training draws from `[0, 2^61)` and in-run evaluations from
//! `[2^61, 2^62)`).
//!
//! Every scenario plays the same seeds, so the scenarios differ only in what is drawn
//! (the visual changes never alter the valve's trajectory). The same run, policy, seed and
//! options give the same numbers. Results go to `RUN/eval/POLICY.json` and `.csv`.
//!
//! `--policy best` loads the weights a run kept for its best in-run evaluation on the base
//! scene, `--policy last` those it ended with. On the base scene a reset is deterministic:
//! the held-out base episode is the very episode `best/` was chosen on, so `best/`'s base
//! score is selected, not held out (its changed scenarios' scores are held out).

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use crate::config::Config;
use crate::error::{LearnerError, Result};
use crate::rng::{EnvSeeds, Purpose};
use crate::runtime::action::{self, ActionBounds, Choice};
use crate::runtime::checkpoint::Weights;
use crate::runtime::eval_rounds::mean_and_std;
use crate::runtime::local_worker::{LocalWorkers, WorkerCommand};
use crate::runtime::run_dir::{RunDir, WorkerLogs};

#[derive(Args, Debug)]
pub struct EvalArgs {
    /// The run folder (its config.toml, best/ and checkpoint/).
    #[arg(long)]
    pub run: PathBuf,
    /// Which weights: best (selected on the in-run evaluations) or last.
    #[arg(long, value_enum, default_value_t = Weights::Best)]
    pub policy: Weights,
    /// Scenarios, comma-separated (default: every scenario the env offers, or its one
    /// scene, labelled "default", for an env without scenarios).
    #[arg(long, value_delimiter = ',')]
    pub scenarios: Option<Vec<String>>,
    /// Episodes per scenario (rounded up to whole batches of the worker's K envs).
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Reset seeds FIRST, FIRST + 1, ... instead of the held-out stream: the very episodes
    /// another tool evaluated on (e.g. `scripts/sb3_reference.py`'s 1000000 onwards).
    #[arg(long = "first-seed")]
    pub first_seed: Option<i64>,
    /// gymnasium.make option for the local worker, KEY=VALUE (repeatable), after the run's
    /// own: e.g. held-out visual changes such as env_dynamics={"light_intensity":[3,5]}.
    #[arg(long = "env-option")]
    pub env_option: Vec<String>,
    /// Envs of the local worker (default: the run's envs per worker).
    #[arg(long)]
    pub envs: Option<usize>,
    /// A running worker to evaluate on instead of a local one (HOST:PORT).
    #[arg(long = "env-addr")]
    pub env_addr: Option<String>,
    /// Where the JSON and CSV go (default RUN/eval/POLICY.{json,csv}); the local worker's
    /// log then goes to OUT.workers/, so that the run folder is only read.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// One scenario's result.
#[derive(Clone, Debug, serde::Serialize)]
pub struct ScenarioResult {
    pub scenario: String,
    pub success_mean: f64,
    pub success_std: f64,
    pub episodes: usize,
    /// (reset seed, success rate) of each episode.
    pub per_episode: Vec<(i64, f64)>,
}

/// Runs `vacm eval`; returns each scenario's result (also written to disk).
pub async fn run(args: EvalArgs) -> Result<Vec<ScenarioResult>> {
    let run = RunDir::new(&args.run);
    let config = run.read_config()?;
    if args.episodes == 0 {
        return Err(LearnerError::Config("--episodes must be at least 1".into()));
    }
    let workers = match &args.env_addr {
        Some(_) => LocalWorkers::none(),
        None => {
            let mut command = WorkerCommand::for_run(
                &run,
                &config.run,
                args.envs,
                &args.env_option,
                WorkerLogs::Eval,
            );
            // With --out elsewhere, the run folder (a kept run, say) is only read.
            if let Some(out) = &args.out {
                command.log_dir = out.with_extension("workers");
            }
            LocalWorkers::start(&command, 1).await?
        }
    };
    let address = match &args.env_addr {
        Some(address) => address.clone(),
        None => workers.addresses().remove(0),
    };
    workers.run(evaluate(&args, &run, &config, &address)).await
}

async fn evaluate(
    args: &EvalArgs,
    run: &RunDir,
    config: &Config,
    address: &str,
) -> Result<Vec<ScenarioResult>> {
    let asked = args.scenarios.clone().unwrap_or_default();
    let (mut client, _, nets) =
        super::connect_with_weights(address, run, config, args.policy, &asked).await?;
    let spec = client.spec.clone();
    let scenarios = match &args.scenarios {
        Some(asked) => asked.clone(),
        None if spec.scenarios.is_empty() => vec![String::new()],
        None => spec.scenarios.clone(),
    };
    // An env without `success` info is scored by episode return (`episode_score`).
    let measure = if spec.reports_success() {
        "success"
    } else {
        "return"
    };
    let bounds = ActionBounds::new(&spec.action_low, &spec.action_high);
    let k = spec.num_envs;
    let batches = args.episodes.div_ceil(k);
    let mut results = vec![];
    for scenario in &scenarios {
        // The same held-out seeds for every scenario.
        let mut seeds = EnvSeeds::new(config.run.seed, Purpose::HeldOutResets, 0);
        let mut per_episode = vec![];
        for batch in 0..batches {
            let batch_seeds = match args.first_seed {
                Some(first) => (0..k as i64)
                    .map(|i| first + (batch * k) as i64 + i)
                    .collect(),
                None => seeds.take(k),
            };
            let window = action::memory_window(&config.model, k);
            let successes = action::deterministic_episodes(
                &mut client,
                &batch_seeds,
                scenario,
                window,
                |b, w| action::act(&nets, b, w, Choice::Deterministic, &bounds),
            )
            .await?;
            per_episode.extend(batch_seeds.into_iter().zip(successes));
        }
        let label = if scenario.is_empty() {
            "default"
        } else {
            scenario
        };
        let result = summarise(label, per_episode);
        println!(
            "{:<14} {measure} {:.3} +- {:.3} over {} episodes",
            result.scenario, result.success_mean, result.success_std, result.episodes
        );
        results.push(result);
    }
    write(args, run, config, &spec.env_id, measure, &results)?;
    Ok(results)
}

fn summarise(scenario: &str, per_episode: Vec<(i64, f64)>) -> ScenarioResult {
    let successes: Vec<f64> = per_episode.iter().map(|(_, s)| *s).collect();
    let (mean, std) = mean_and_std(&successes);
    ScenarioResult {
        scenario: scenario.into(),
        success_mean: mean,
        success_std: std,
        episodes: per_episode.len(),
        per_episode,
    }
}

fn write(
    args: &EvalArgs,
    run: &RunDir,
    config: &Config,
    env: &str,
    measure: &str,
    results: &[ScenarioResult],
) -> Result<()> {
    let base = args
        .out
        .clone()
        .unwrap_or_else(|| run.eval(args.policy.name()));
    if let Some(parent) = base.parent() {
        std::fs::create_dir_all(parent)?;
    }
    let scenarios: serde_json::Map<String, serde_json::Value> = results
        .iter()
        .map(|r| {
            (
                r.scenario.clone(),
                json!({"success_mean": r.success_mean, "success_std": r.success_std, "episodes": r.episodes}),
            )
        })
        .collect();
    let summary = json!({
        "run": args.run,
        "policy": args.policy.name(),
        "model": config.model.kind.name(),
        "seed": config.run.seed,
        "env": env,
        "env_options": config.run.env_options.iter().chain(&args.env_option).collect::<Vec<_>>(),
        "seed_range": match args.first_seed {
            Some(first) => format!("{first} onwards (--first-seed)"),
            None => "held-out [2^62, 2^62 + 2^61)".into(),
        },
        "measure": measure,
        "code_version": crate::CODE_VERSION,
        "scenarios": scenarios,
    });
    std::fs::write(
        base.with_extension("json"),
        serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )?;
    let mut csv = String::from("scenario,episode,seed,success\n");
    for result in results {
        for (episode, (seed, success)) in result.per_episode.iter().enumerate() {
            csv.push_str(&format!("{},{episode},{seed},{success}\n", result.scenario));
        }
    }
    std::fs::write(base.with_extension("csv"), csv)?;
    println!("written to {}", base.with_extension("json").display());
    Ok(())
}
