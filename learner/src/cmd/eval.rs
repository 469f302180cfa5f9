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
//! `--snapshot STEPS` loads a checkpoint copy kept at STEPS env steps instead: a shorter
//! budget's final policy, from the same run. `--averaged` loads the running average of the
//! policy's weights a run with `sac.policy_average` keeps (at the end, or at --snapshot).

use std::path::PathBuf;

use clap::Args;
use serde_json::json;

use crate::config::Config;
use crate::error::{LearnerError, Result};
use crate::rng::{normals, stream, EnvSeeds, Purpose};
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
    /// Instead of --policy, a kept checkpoint copy (`RUN/snapshots/STEPS/`, written with
    /// `run.keep_checkpoints`): the policy a run with a budget of STEPS env steps would have
    /// ended with, so that one long run also scores every shorter budget. Results go to
    /// RUN/eval/snapshot-STEPS.{json,csv}.
    #[arg(long, conflicts_with = "policy")]
    pub snapshot: Option<u64>,
    /// Instead of --policy, the running average of the policy's weights that a run with
    /// `sac.policy_average` keeps: at its last checkpoint, or at --snapshot. Results go to
    /// RUN/eval/averaged.* (snapshot-STEPS-averaged.* with --snapshot).
    #[arg(long, conflicts_with = "policy")]
    pub averaged: bool,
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
    /// Gaussian noise of this standard deviation, in the policy's squashed [-1, 1] action
    /// units, added to every action (then clipped), drawn afresh for each episode from its
    /// reset seed. A deterministic episode of contacts is one point of a chaotic system: a
    /// noise far below any effect on the task (1e-4 is 0.005% of the range) shows how far
    /// the score itself moves, i.e. what one episode's score can tell. Results go to
    /// RUN/eval/POLICY-noiseSIGMA.* (SIGMA as 1e-4).
    #[arg(long = "action-noise", default_value_t = 0.0)]
    pub action_noise: f64,
    /// Envs of each local worker (default: the run's envs per worker).
    #[arg(long)]
    pub envs: Option<usize>,
    /// Local workers to spread the episodes over, batch by batch (one process each, so up
    /// to one per core pays). The numbers do not depend on it.
    #[arg(long, default_value_t = 1, conflicts_with = "env_addr")]
    pub workers: usize,
    /// A running worker to evaluate on instead of local ones (HOST:PORT; repeat it to
    /// spread the episodes over several, which must serve the same number of envs).
    #[arg(long = "env-addr")]
    pub env_addr: Vec<String>,
    /// Where the JSON and CSV go (default RUN/eval/POLICY.{json,csv}); the local workers'
    /// logs then go to OUT.workers/, so that the run folder is only read.
    #[arg(long)]
    pub out: Option<PathBuf>,
}

impl EvalArgs {
    /// The results' name: the policy's label, and the noise where there is any.
    pub fn label(&self) -> String {
        let policy = self.chosen_policy().label();
        if self.action_noise > 0.0 {
            // No dot in the name: the files are NAME.json and NAME.csv (1e-4, 2p5e-4).
            let sigma = format!("{:e}", self.action_noise).replace('.', "p");
            format!("{policy}-noise{sigma}")
        } else {
            policy
        }
    }

    fn chosen_policy(&self) -> super::Policy {
        match (self.averaged, self.snapshot) {
            (true, snapshot) => super::Policy::Averaged(snapshot),
            (false, Some(steps)) => super::Policy::Snapshot(steps),
            (false, None) => super::Policy::Kept(self.policy),
        }
    }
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
    if args.workers == 0 {
        return Err(LearnerError::Config("--workers must be at least 1".into()));
    }
    if !(0.0..1.0).contains(&args.action_noise) {
        return Err(LearnerError::Config(format!(
            "--action-noise {}: a standard deviation in [0, 1) (squashed action units)",
            args.action_noise
        )));
    }
    let (workers, addresses) = if args.env_addr.is_empty() {
        let command = WorkerCommand::for_run(
            &run,
            &config.run,
            args.envs,
            &args.env_option,
            WorkerLogs::Eval,
        )
        .logging_beside(args.out.as_deref());
        let workers = LocalWorkers::start(&command, args.workers).await?;
        let addresses = workers.addresses();
        (workers, addresses)
    } else {
        (LocalWorkers::none(), args.env_addr.clone())
    };
    workers
        .run(evaluate(&args, &run, &config, &addresses))
        .await
}

/// One batch of K episodes: which scenario, and the K reset seeds.
struct EpisodeBatch {
    scenario: usize,
    seeds: Vec<i64>,
}

async fn evaluate(
    args: &EvalArgs,
    run: &RunDir,
    config: &Config,
    addresses: &[String],
) -> Result<Vec<ScenarioResult>> {
    let asked = args.scenarios.clone().unwrap_or_default();
    let mut connections = vec![];
    for address in addresses {
        let (client, _, nets) =
            super::connect_with_weights(address, run, config, args.chosen_policy(), &asked).await?;
        connections.push((client, nets));
    }
    let spec = connections[0].0.spec.clone();
    let k = spec.num_envs;
    if let Some((other, _)) = connections.iter().find(|(c, _)| c.spec.num_envs != k) {
        return Err(LearnerError::Config(format!(
            "the workers serve different numbers of envs ({k} and {}): a batch of episodes \
             must be the same on every worker",
            other.spec.num_envs
        )));
    }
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
    let batches = args.episodes.div_ceil(k);
    // Every batch of every scenario, drawn as one worker would draw them: the same held-out
    // seeds for every scenario. Batch i goes to worker i mod N, and each episode's score
    // depends only on its seed and the policy, so N changes nothing but the time.
    let mut jobs = vec![];
    for scenario in 0..scenarios.len() {
        let mut seeds = EnvSeeds::new(config.run.seed, Purpose::HeldOutResets, 0);
        for batch in 0..batches {
            let seeds = match args.first_seed {
                Some(first) => (0..k as i64)
                    .map(|i| first + (batch * k) as i64 + i)
                    .collect(),
                None => seeds.take(k),
            };
            jobs.push(EpisodeBatch { scenario, seeds });
        }
    }
    let n = connections.len();
    let played = futures::future::try_join_all(connections.iter_mut().enumerate().map(
        |(worker, (client, nets))| {
            let (jobs, scenarios, bounds) = (&jobs, &scenarios, &bounds);
            let sigma = args.action_noise as f32;
            async move {
                let mut scores = vec![];
                for (index, job) in jobs.iter().enumerate().skip(worker).step_by(n) {
                    let window = action::memory_window(&config.model, k);
                    // Each episode's noise from its own seed: the same whatever K or N.
                    let mut noise: Vec<_> = job
                        .seeds
                        .iter()
                        .map(|&seed| stream(seed as u64, Purpose::ActionNoise, 0))
                        .collect();
                    let du = bounds.dims();
                    let successes = action::deterministic_episodes(
                        client,
                        &job.seeds,
                        &scenarios[job.scenario],
                        "",
                        window,
                        |env, b, w| {
                            let acted = action::act(nets, b, w, Choice::Deterministic, bounds);
                            if sigma > 0.0 {
                                let draws: Vec<f32> = normals(&mut noise[env], du)
                                    .iter()
                                    .map(|e| e * sigma)
                                    .collect();
                                action::perturbed(acted, &draws, bounds)
                            } else {
                                acted
                            }
                        },
                    )
                    .await?;
                    scores.push((index, successes));
                }
                Ok::<_, LearnerError>(scores)
            }
        },
    ))
    .await?;
    let mut scores: Vec<(usize, Vec<f64>)> = played.into_iter().flatten().collect();
    scores.sort_by_key(|(index, _)| *index);
    let mut per_scenario: Vec<Vec<(i64, f64)>> = vec![vec![]; scenarios.len()];
    for (index, successes) in scores {
        let job = &jobs[index];
        per_scenario[job.scenario].extend(job.seeds.iter().copied().zip(successes));
    }
    let mut results = vec![];
    for (scenario, per_episode) in scenarios.iter().zip(per_scenario) {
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
    let base = args.out.clone().unwrap_or_else(|| run.eval(&args.label()));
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
        "policy": args.chosen_policy().label(),
        "model": config.model.kind.name(),
        "seed": config.run.seed,
        "env": env,
        "env_options": config.run.env_options.iter().chain(&args.env_option).collect::<Vec<_>>(),
        "seed_range": match args.first_seed {
            Some(first) => format!("{first} onwards (--first-seed)"),
            None => "held-out [2^62, 2^62 + 2^61)".into(),
        },
        "measure": measure,
        "action_noise": args.action_noise,
        "code_version": crate::CODE_VERSION,
        // The machine's part in the numbers: a policy evaluated in another number format
        // (bfloat16 where the CPU has AMX) scores a little differently.
        "cpu": crate::platform::cpu_name(),
        "precision": crate::runtime::train::precision_name(config),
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
