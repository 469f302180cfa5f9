//! `vacm reproduce`: Table I end to end. Trains every (model, seed) that has no finished
//! run (resuming any that stopped early), `P` at a time, evaluates each on the scenarios
//! (`vacm eval`) and keeps it as soon as it is trained, and writes the table (`python -m vacm_analysis table1`).
//!
//! Runs live in `--runs` (default `runs/reproduce`) as `MODEL-seedS`; a run is finished when
//! its `summary.json` reports at least its configured env steps. Rerunning the command
//! picks up where it stopped: finished runs are only evaluated again.
//!
//! An evaluated run's small outputs are kept in `--keep` (default `results/runs`, in the
//! repository) as `MODEL-seedS`: `RunDir::KEPT` (and `KEPT_IF_PRESENT`), the evaluated policy's weights among them
//! (about 1.4 MB for VACM). A (model, seed) kept there, from this machine or another, is
//! done: it is neither trained nor evaluated again, so a reproduction accumulates across
//! machines. Table I is computed from the kept copies, which `vacm eval` and
//! `vacm saliency` read as they read a run.
//!
//! Base is the one scene without randomness, so a deterministic evaluation plays one
//! episode there, and one episode of a learned policy is one draw from a spread of up to
//! 0.11 under float rounding's size of noise (docs/experiments.md, "one episode's score").
//! So every run's final policy is also scored on `NOISY_BASE_EPISODES` base episodes under
//! `--action-noise BASE_ACTION_NOISE` (`eval/last-noise1e-4.*`), Table I's base column; a
//! kept run without that evaluation gets it in its kept copy.
//!
//! Each trained run's policy is then chosen among its last checkpoints by `vacm select`
//! (validation episodes that no score reads; docs/decisions.md, `annealsel`) and scored as
//! the final policy is (`eval/selected.*`, `eval/selected-noise1e-4.*`); its weights are
//! kept (`selected/`). Table I scores the chosen policies where every kept run has one,
//! else every run's final policy (`table_weights`).

use std::collections::VecDeque;
use std::path::{Path, PathBuf};
use std::process::Stdio;
use std::time::Instant;

use clap::Args;
use tokio::process::Command;
use tracing::info;

use crate::config::ModelKind;
use crate::error::{LearnerError, Result};
use crate::runtime::checkpoint::{self, Weights};
use crate::runtime::run_dir::RunDir;

/// Base episodes, and their action noise (squashed units), of the noisy base score.
pub const NOISY_BASE_EPISODES: usize = 16;
pub const BASE_ACTION_NOISE: &str = "1e-4";
/// The noisy base score's results in `eval/` (`vacm eval`'s name for them).
pub const NOISY_BASE_LABEL: &str = "last-noise1e-4";

#[derive(Args, Debug)]
pub struct ReproduceArgs {
    /// Seeds: a range `0-9` or a list `0,3,5`.
    #[arg(long, default_value = "0-9")]
    pub seeds: String,
    /// Models, comma-separated.
    #[arg(
        long,
        value_delimiter = ',',
        default_value = "sac,vision,cognition,vacm"
    )]
    pub models: Vec<ModelKind>,
    /// Env steps per run (default: the config's).
    #[arg(long)]
    pub steps: Option<u64>,
    /// Runs trained at once (each starts its own env workers).
    #[arg(long, default_value_t = 1)]
    pub parallel: usize,
    /// Where the table goes.
    #[arg(long, default_value = "results/table1")]
    pub out: PathBuf,
    /// Where the runs go.
    #[arg(long, default_value = "runs/reproduce")]
    pub runs: PathBuf,
    /// Where each evaluated run's small outputs are kept (module docs).
    #[arg(long, default_value = "results/runs")]
    pub keep: PathBuf,
    /// Evaluation episodes per run and scenario.
    #[arg(long, default_value_t = 20)]
    pub episodes: usize,
    /// Passed to every new run's `vacm train` (repeatable), e.g. --train-arg=--set
    /// --train-arg=run.torch_threads=1 or --train-arg=--env-option=action_mode=paper.
    #[arg(long = "train-arg", allow_hyphen_values = true)]
    pub train_args: Vec<String>,
}

/// Copies a run's `RunDir::KEPT` files into `kept` (replacing an older copy whole: a partial copy
/// never looks done, as `eval/best.json` is written last).
pub fn keep_run(run: &Path, kept: &Path) -> Result<()> {
    let staging = kept.with_extension("partial");
    let _ = std::fs::remove_dir_all(&staging);
    for file in RunDir::KEPT {
        let from = run.join(file);
        if !from.is_file() {
            return Err(LearnerError::Reproduce(format!(
                "{} has no {file} to keep",
                run.display()
            )));
        }
        let to = staging.join(file);
        std::fs::create_dir_all(to.parent().expect("a file in a folder"))?;
        std::fs::copy(from, to)?;
    }
    for file in RunDir::KEPT_IF_PRESENT {
        let from = run.join(file);
        if from.is_file() {
            let to = staging.join(file);
            std::fs::create_dir_all(to.parent().expect("a file in a folder"))?;
            std::fs::copy(from, to)?;
        }
    }
    let _ = std::fs::remove_dir_all(kept);
    std::fs::rename(staging, kept)?;
    Ok(())
}

/// Whether a (model, seed) is kept: trained and evaluated, here or elsewhere.
pub fn is_kept(kept: &Path) -> bool {
    let kept = RunDir::new(kept);
    kept.has_eval(Weights::Best.name()) && checkpoint::has_best(&kept)
}

/// Whether a kept run still needs its noisy base score: it has the last weights to score
/// and no score yet (a run kept before last/ existed has nothing to score).
pub fn needs_noisy_base(kept: &Path) -> bool {
    let kept = RunDir::new(kept);
    kept.has_eval(Weights::Last.name()) && !kept.has_eval(NOISY_BASE_LABEL)
}

/// `vacm eval`'s arguments for the noisy base score of a run's `weights`.
fn noisy_base_args(run: &Path, weights: Weights) -> Vec<String> {
    [
        "eval",
        "--run",
        &run.display().to_string(),
        "--policy",
        weights.name(),
        "--scenarios",
        "base",
        "--episodes",
        &NOISY_BASE_EPISODES.to_string(),
        "--action-noise",
        BASE_ACTION_NOISE,
    ]
    .map(String::from)
    .to_vec()
}

/// `vacm eval`'s arguments for a run's `weights` on every scenario, `episodes` each (one
/// on base, which is deterministic).
fn scenarios_args(run: &Path, weights: Weights, episodes: usize) -> Vec<String> {
    vec![
        "eval".into(),
        "--run".into(),
        run.display().to_string(),
        "--policy".into(),
        weights.name().into(),
        "--episodes".into(),
        episodes.to_string(),
    ]
}

/// Parses `0-9` or `0,3,5`.
pub fn parse_seeds(text: &str) -> Result<Vec<u64>> {
    let bad = || LearnerError::Config(format!("--seeds takes 0-9 or 0,3,5, got {text:?}"));
    let number = |s: &str| s.trim().parse::<u64>().map_err(|_| bad());
    let seeds: Vec<u64> = match text.split_once('-') {
        Some((low, high)) => (number(low)?..=number(high)?).collect(),
        None => text.split(',').map(number).collect::<Result<_>>()?,
    };
    if seeds.is_empty() {
        return Err(bad());
    }
    Ok(seeds)
}

/// What a run folder holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum RunState {
    New,
    /// A checkpoint, and fewer env steps than the run was configured for.
    Unfinished,
    Finished,
}

/// The env steps a run (or its kept copy) was configured for: `run.steps` of its
/// `config.toml`.
pub fn configured_steps(run: &Path) -> Option<u64> {
    let text = std::fs::read_to_string(run.join(RunDir::CONFIG)).ok()?;
    toml::from_str::<toml::Value>(&text)
        .ok()?
        .get("run")?
        .get("steps")?
        .as_integer()
        .map(|s| s as u64)
}

pub fn run_state(run: &Path) -> RunState {
    if !checkpoint::has_checkpoint(&RunDir::new(run)) {
        return RunState::New;
    }
    let done = RunDir::new(run).ended_env_steps().ok();
    match (done, configured_steps(run)) {
        (Some(done), Some(wanted)) if done >= wanted => RunState::Finished,
        _ => RunState::Unfinished,
    }
}

/// A kept copy counts as done, and a started run is finished or resumed by its own
/// config, so either, configured for another budget, would stand in a table that says
/// `steps`: the kept folders (of `kept`) and the started runs (of `runs`) configured
/// otherwise, each with its own steps.
pub fn at_other_steps(
    kept: &[PathBuf],
    runs: &[PathBuf],
    steps: u64,
) -> Vec<(PathBuf, Option<u64>)> {
    let kept = kept.iter().filter(|dir| is_kept(dir));
    let started = runs
        .iter()
        .filter(|dir| checkpoint::has_checkpoint(&RunDir::new(dir)));
    kept.chain(started)
        .map(|dir| (dir.clone(), configured_steps(dir)))
        .filter(|(_, their_steps)| *their_steps != Some(steps))
        .collect()
}

async fn vacm(args: &[String], log: &Path) -> Result<()> {
    let exe = std::env::current_exe()?;
    // /proc/self/exe opens this very binary even after a rebuild has replaced its file
    // during a reproduction's hours (the path would then name the new one, or nothing).
    let image = Path::new("/proc/self/exe");
    let file = std::fs::File::create(log)?;
    let status = Command::new(if image.exists() { image } else { exe.as_path() })
        .arg0(&exe)
        .args(args)
        .stdin(Stdio::null())
        .stdout(file.try_clone()?)
        .stderr(file)
        .status()
        .await?;
    if status.success() {
        Ok(())
    } else {
        Err(LearnerError::Reproduce(format!(
            "vacm {} exited with {status}; see {}",
            args.first().map_or("", |a| a.as_str()),
            log.display()
        )))
    }
}

fn train_args(args: &ReproduceArgs, model: ModelKind, seed: u64, run: &Path) -> Vec<String> {
    let run_text = run.display().to_string();
    match run_state(run) {
        RunState::Unfinished => vec![
            "train".into(),
            "--resume".into(),
            run_text,
            "--no-progress".into(),
        ],
        _ => {
            let mut out: Vec<String> = vec![
                "train".into(),
                "--model".into(),
                model.name().into(),
                "--seed".into(),
                seed.to_string(),
                "--out".into(),
                run_text,
                "--no-progress".into(),
            ];
            if let Some(steps) = args.steps {
                out.extend(["--steps".into(), steps.to_string()]);
            }
            // Runs side by side share the cores: unless told otherwise, each gets its share
            // of torch threads (oversubscribed OpenMP threads wait for each other).
            if !args.train_args.iter().any(|a| a.contains("torch_threads")) {
                let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
                let threads = (cores / args.parallel.max(1)).max(1);
                out.extend(["--set".into(), format!("run.torch_threads={threads}")]);
            }
            out.extend(args.train_args.iter().cloned());
            out
        }
    }
}

/// One (model, seed): trains it unless `train` is false (finished before), evaluates its
/// last and its `best/` weights on the scenarios and keeps its small outputs in `kept`.
async fn train_evaluate_keep(
    args: &ReproduceArgs,
    model: ModelKind,
    seed: u64,
    run: &Path,
    train: bool,
    kept: &Path,
) -> Result<()> {
    if train {
        let command = train_args(args, model, seed, run);
        let log = args.runs.join(format!("{}-seed{seed}.log", model.name()));
        info!(model = model.name(), seed, "training");
        vacm(&command, &log).await?;
        // A run stopped early (a signal, a wall-time limit in --train-arg) exits 0 too: it
        // is resumed by the next reproduction, never kept as done.
        if run_state(run) != RunState::Finished {
            return Err(LearnerError::Reproduce(format!(
                "{} stopped before its configured env steps; run the reproduction again to \
                 resume it",
                run.display()
            )));
        }
    }
    let log = args
        .runs
        .join(format!("{}-seed{seed}.eval.log", model.name()));
    let log_of = |weights: Weights| log.with_extension(format!("{}.log", weights.name()));
    // Both: the weights the run ended with (what a table should score) and best/ (selected
    // on the in-run evaluations, whose base episode is the held-out base episode).
    for weights in [Weights::Last, Weights::Best] {
        vacm(
            &scenarios_args(run, weights, args.episodes),
            &log_of(weights),
        )
        .await?;
    }
    let noisy_base = noisy_base_args(run, Weights::Last);
    vacm(&noisy_base, &log.with_extension("noisy-base.log")).await?;
    // The policy chosen among the last checkpoints on validation episodes, scored as the
    // others (docs/decisions.md, `annealsel`): Table I's weights where every run has them.
    let budget = configured_steps(run).ok_or_else(|| {
        LearnerError::Reproduce(format!("{} has no run.steps in its config", run.display()))
    })?;
    vacm(&select_args(run, budget), &log.with_extension("select.log")).await?;
    let selected = Weights::Selected;
    vacm(
        &scenarios_args(run, selected, args.episodes),
        &log_of(selected),
    )
    .await?;
    let noisy_selected = noisy_base_args(run, selected);
    vacm(&noisy_selected, &log.with_extension("noisy-selected.log")).await?;
    keep_run(run, kept)
}

/// `vacm select`'s arguments for a run of `budget` env steps: the candidates a quarter, a
/// sixth and a twelfth of the budget before its end (90k, 100k and 110k of 120k, as the
/// screen registered them), and the final policy; choose only (the scores follow).
fn select_args(run: &Path, budget: u64) -> Vec<String> {
    let before = [budget / 4, budget / 6, budget / 12].map(|b| b.to_string());
    vec![
        "select".into(),
        "--run".into(),
        run.display().to_string(),
        "--before".into(),
        before.join(","),
        "--no-score".into(),
    ]
}

/// The weights Table I scores, the same for every run (a table never mixes two kinds):
/// the policy `vacm select` chose where every kept run has it, else the weights each run
/// ended with, else (runs kept before `last/` existed) `best/`, selected on the in-run
/// evaluations' base episode.
pub fn table_weights(kept: &[RunDir]) -> Weights {
    [Weights::Selected, Weights::Last]
        .into_iter()
        .find(|weights| kept.iter().all(|run| run.has_eval(weights.name())))
        .unwrap_or(Weights::Best)
}

/// What a reproduction does for one (model, seed).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Job {
    /// Train (unless finished before), evaluate and keep.
    Run { train: bool },
    /// Kept before the noisy base score existed: score its kept copy.
    NoisyBase,
}

pub async fn run(args: ReproduceArgs) -> Result<()> {
    let seeds = parse_seeds(&args.seeds)?;
    std::fs::create_dir_all(&args.runs)?;
    // Seed by seed, so that a reproduction cut short has every model on its first seeds.
    let jobs: Vec<(ModelKind, u64, PathBuf)> = seeds
        .iter()
        .flat_map(|&s| args.models.iter().map(move |&m| (m, s)))
        .map(|(m, s)| (m, s, args.runs.join(format!("{}-seed{s}", m.name()))))
        .collect();
    let keep = args.keep.clone();
    let kept_dir =
        move |model: ModelKind, seed: u64| keep.join(format!("{}-seed{seed}", model.name()));
    if let Some(steps) = args.steps {
        let kept: Vec<PathBuf> = jobs.iter().map(|(m, s, _)| kept_dir(*m, *s)).collect();
        let runs: Vec<PathBuf> = jobs.iter().map(|(_, _, run)| run.clone()).collect();
        let other = at_other_steps(&kept, &runs, steps);
        if !other.is_empty() {
            let named: Vec<String> = other
                .iter()
                .map(|(dir, kept_steps)| match kept_steps {
                    Some(k) => format!("{} ({k})", dir.display()),
                    None => format!("{} (no run.steps in its config)", dir.display()),
                })
                .collect();
            return Err(LearnerError::Reproduce(format!(
                "this reproduction asks for {steps} env steps, but {} kept or started run(s) \
                 were configured for another number (a kept run is never trained again, a \
                 started one ends at its own budget): {}. Move them aside, or give this \
                 reproduction its own folders (--keep DIR --runs DIR --out DIR)",
                other.len(),
                named.join(", ")
            )));
        }
    }
    let kept = jobs
        .iter()
        .filter(|(m, s, _)| is_kept(&kept_dir(*m, *s)))
        .count();
    // Every (model, seed) without a kept copy: trained unless finished, then evaluated and
    // kept at once, so an interrupted reproduction keeps every run it finished. Kept runs
    // without their noisy base score get it first (minutes, not hours).
    let mut pending: VecDeque<_> = jobs
        .iter()
        .filter_map(|(m, s, run)| {
            let kept = kept_dir(*m, *s);
            let job = if !is_kept(&kept) {
                Job::Run {
                    train: run_state(run) != RunState::Finished,
                }
            } else if needs_noisy_base(&kept) {
                Job::NoisyBase
            } else {
                return None;
            };
            Some((*m, *s, run.clone(), job))
        })
        .collect();
    // Stable: the rescoring first, the runs in their seed-by-seed order after it.
    pending
        .make_contiguous()
        .sort_by_key(|job| job.3 != Job::NoisyBase);
    let total = pending
        .iter()
        .filter(|job| job.3 == Job::Run { train: true })
        .count();
    let rescored = pending.iter().filter(|job| job.3 == Job::NoisyBase).count();
    println!(
        "reproduce: {} runs, {kept} kept in {} ({rescored} of them to score on noisy base), \
         {} finished, {total} to train, {} at a time",
        jobs.len(),
        args.keep.display(),
        pending.len() - total - rescored,
        args.parallel.max(1)
    );
    let args = std::sync::Arc::new(args);
    let started = Instant::now();
    let mut running = tokio::task::JoinSet::new();
    let mut trained = 0;
    // A failed run stops new ones from starting; those running go on to be kept.
    let mut failures: Vec<String> = vec![];
    while !running.is_empty() || (failures.is_empty() && !pending.is_empty()) {
        while failures.is_empty() && running.len() < args.parallel.max(1) {
            let Some((model, seed, run, job)) = pending.pop_front() else {
                break;
            };
            let args = args.clone();
            let kept = kept_dir(model, seed);
            running.spawn(async move {
                let outcome = match job {
                    Job::Run { train } => {
                        train_evaluate_keep(&args, model, seed, &run, train, &kept).await
                    }
                    Job::NoisyBase => {
                        let log = args
                            .runs
                            .join(format!("{}-seed{seed}.noisy-base.log", model.name()));
                        info!(
                            model = model.name(),
                            seed, "scoring the kept copy on noisy base"
                        );
                        vacm(&noisy_base_args(&kept, Weights::Last), &log).await
                    }
                };
                (model, seed, job, kept, outcome)
            });
        }
        if let Some(finished) = running.join_next().await {
            let (model, seed, job, kept, outcome) =
                finished.map_err(|source| LearnerError::Task {
                    task: "a training run",
                    source,
                })?;
            if let Err(error) = outcome {
                tracing::error!(model = model.name(), seed, %error, "run failed");
                failures.push(error.to_string());
                continue;
            }
            if job == Job::NoisyBase {
                println!(
                    "reproduce: {} seed {seed} scored on noisy base in {}",
                    model.name(),
                    kept.display()
                );
                continue;
            }
            if job == (Job::Run { train: true }) {
                trained += 1;
                let per_run = started.elapsed().as_secs_f64() / trained as f64;
                let left = (total - trained) as f64 * per_run / args.parallel.max(1) as f64;
                println!(
                    "reproduce: {} seed {seed} trained ({trained}/{total}; ETA {:.0} min)",
                    model.name(),
                    left / 60.0
                );
            }
            println!(
                "reproduce: {} seed {seed} evaluated, kept in {}",
                model.name(),
                kept.display()
            );
        }
    }
    if !failures.is_empty() {
        return Err(LearnerError::Reproduce(format!(
            "{} run(s) failed, no table written (the others were kept): {}",
            failures.len(),
            failures.join("; ")
        )));
    }
    let kept: Vec<RunDir> = jobs
        .iter()
        .map(|(m, s, _)| RunDir::new(kept_dir(*m, *s)))
        .collect();
    let weights = table_weights(&kept);
    if weights != Weights::Selected {
        tracing::warn!(
            weights = weights.name(),
            "some kept runs have no selected policy (kept before `vacm reproduce` chose one): \
             Table I scores every run's {}",
            weights.name()
        );
    }
    let status = Command::new(crate::runtime::local_worker::python())
        .args(["-m", "vacm_analysis", "table1"])
        .args(jobs.iter().map(|(m, s, _)| kept_dir(*m, *s)))
        .args(["--policy", weights.name()])
        .arg("--out")
        .arg(&args.out)
        .status()
        .await?;
    if !status.success() {
        return Err(LearnerError::Reproduce(format!(
            "python -m vacm_analysis table1 failed ({status})"
        )));
    }
    println!(
        "reproduce: Table I in {}",
        args.out.join("table1.md").display()
    );
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn seeds_parse_as_ranges_or_lists() {
        assert_eq!(parse_seeds("0-3").unwrap(), [0, 1, 2, 3]);
        assert_eq!(parse_seeds("4,1").unwrap(), [4, 1]);
        assert_eq!(parse_seeds("7").unwrap(), [7]);
        assert!(parse_seeds("a-b").is_err() && parse_seeds("3-1").is_err());
    }

    /// A run folder holding every `RunDir::KEPT` file, each containing its own name.
    fn write_kept_files(run: &Path) {
        for file in RunDir::KEPT {
            let path = run.join(file);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(path, file).unwrap();
        }
    }

    #[test]
    fn keeping_a_run_copies_its_small_outputs_whole() {
        let root = std::env::temp_dir().join(format!("vacm-keep-{}", std::process::id()));
        let (run, kept) = (root.join("run"), root.join("kept/vacm-seed0"));
        let _ = std::fs::remove_dir_all(&root);
        write_kept_files(&run);
        std::fs::create_dir_all(run.join("checkpoint")).unwrap();
        std::fs::write(run.join("checkpoint/model.safetensors"), "big").unwrap();
        assert!(!is_kept(&kept));
        keep_run(&run, &kept).unwrap();
        assert!(is_kept(&kept));
        // Without its noisy base score, a kept run is due for one, and gets it kept.
        assert!(needs_noisy_base(&kept));
        assert_eq!(table_weights(&[RunDir::new(&kept)]), Weights::Last);
        for file in RunDir::KEPT_IF_PRESENT {
            let path = run.join(file);
            std::fs::create_dir_all(path.parent().unwrap()).unwrap();
            std::fs::write(path, file).unwrap();
        }
        keep_run(&run, &kept).unwrap();
        assert!(!needs_noisy_base(&kept));
        assert!(kept.join(format!("eval/{NOISY_BASE_LABEL}.csv")).is_file());
        // The chosen policy's weights and scores are kept too, and Table I scores them.
        assert!(kept.join("selected/model.safetensors").is_file());
        assert_eq!(table_weights(&[RunDir::new(&kept)]), Weights::Selected);
        // Beside a run kept with neither, the table falls back to best/ for all.
        assert_eq!(
            table_weights(&[RunDir::new(&kept), RunDir::new(root.join("kept/sac-seed0"))]),
            Weights::Best
        );
        assert_eq!(
            std::fs::read_to_string(kept.join("eval/best.csv")).unwrap(),
            "eval/best.csv"
        );
        assert!(
            !kept.join("checkpoint").exists(),
            "the checkpoint is not kept"
        );
        // A run missing a file is refused by name, and the earlier copy stays.
        std::fs::remove_file(run.join("eval/best.json")).unwrap();
        let err = keep_run(&run, &kept).unwrap_err().to_string();
        assert!(err.contains("eval/best.json"), "{err}");
        assert!(is_kept(&kept));
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn kept_and_started_runs_of_another_budget_are_named() {
        let root = std::env::temp_dir().join(format!("vacm-keep-steps-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        let keep_with = |name: &str, config: &str| {
            let run = root.join("runs").join(name);
            write_kept_files(&run);
            std::fs::write(run.join(RunDir::CONFIG), config).unwrap();
            let kept = root.join("kept").join(name);
            keep_run(&run, &kept).unwrap();
            kept
        };
        let short = keep_with("sac-seed0", "[run]\nsteps = 70000\n");
        let right = keep_with("sac-seed1", "[run]\nsteps = 120000\n");
        let unknown = keep_with("sac-seed2", "[model]\nkind = \"sac\"\n");
        let absent = root.join("kept/sac-seed3"); // not kept: it will be trained
        let kept = [short.clone(), right, unknown.clone(), absent];
        // A started run (a checkpoint) of another budget is named; one not started is not.
        let started = root.join("runs/sac-seed0");
        std::fs::create_dir_all(started.join("checkpoint")).unwrap();
        std::fs::write(started.join("checkpoint/state.json"), "{}").unwrap();
        let fresh = root.join("runs/sac-seed3");
        let runs = [started.clone(), fresh];
        assert_eq!(
            at_other_steps(&kept, &runs, 120_000),
            [
                (short, Some(70_000)),
                (unknown, None),
                (started, Some(70_000))
            ]
        );
        assert!(at_other_steps(&kept[1..2], &[], 120_000).is_empty());
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn a_run_is_new_unfinished_or_finished() {
        let run = std::env::temp_dir().join(format!("vacm-reproduce-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&run);
        assert_eq!(run_state(&run), RunState::New);
        std::fs::create_dir_all(run.join("checkpoint")).unwrap();
        std::fs::write(run.join("checkpoint/state.json"), "{}").unwrap();
        std::fs::write(run.join("config.toml"), "[run]\nsteps = 1000\n").unwrap();
        assert_eq!(run_state(&run), RunState::Unfinished);
        std::fs::write(run.join("summary.json"), r#"{"env_steps": 600}"#).unwrap();
        assert_eq!(run_state(&run), RunState::Unfinished); // stopped early
        std::fs::write(run.join("summary.json"), r#"{"env_steps": 1004}"#).unwrap();
        assert_eq!(run_state(&run), RunState::Finished);
        std::fs::remove_dir_all(run).unwrap();
    }
}
