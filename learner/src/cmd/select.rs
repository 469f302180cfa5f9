//! `vacm select`: the policy a finished run is scored by, chosen among its last checkpoints
//! on episodes of its own (docs/decisions.md, `annealsel`).
//!
//! Each candidate (the first kept checkpoint at or past each of `--before`'s distances
//! from the run's budget, `run.steps`, and the final policy) plays `--episodes` base
//! episodes under `--action-noise` from reset seeds `--first-seed` on: a stream that no
//! training run, in-run evaluation or held-out score draws from. The highest mean is
//! chosen; a tie goes to the later checkpoint (the one nearer the budget's end). Only the
//! choice is then scored on the held-out stream, as `vacm eval` scores any policy (one
//! deterministic base episode and `--episodes` noisy ones), so its score is not a maximum
//! over the episodes that score it.
//!
//! Writes `RUN/eval/validation-snapshot-STEPS.*` and `validation-last.*` (each candidate's
//! episodes), `RUN/eval/selection.json` (every candidate's mean and the choice) and the
//! choice's weights (`RUN/selected/`, `vacm eval --policy selected`; `selected.json` names
//! the checkpoint) and their held-out results (`RUN/eval/selected.*` and
//! `selected-noise1e-4.*`); prints the choice. The run must have reached its budget
//! and kept the candidates' checkpoints (by default it keeps its last quarter's,
//! `run.keep_checkpoints_from`).

use std::path::{Path, PathBuf};

use clap::Args;
use serde_json::json;
use tracing::info;

use crate::cmd::eval::{self, EvalArgs};
use crate::cmd::Policy;
use crate::error::{LearnerError, Result};
use crate::runtime::checkpoint::{self, kept_copies, SelectedWeights, Weights};
use crate::runtime::run_dir::RunDir;

/// The validation stream's first reset seed: far from the seeds that score (the held-out
/// stream starts at 2^62), and from `scripts/sb3_reference.py`'s (1,000,000 on).
pub const VALIDATION_FIRST_SEED: i64 = 5_000_000;

#[derive(Args, Debug)]
pub struct SelectArgs {
    /// The run folder (a finished run that kept its checkpoints).
    #[arg(long)]
    pub run: PathBuf,
    /// The candidates before the final policy, as env steps before the budget's end: the
    /// first kept checkpoint at or past `run.steps` minus each (120k: 90k, 100k, 110k).
    #[arg(long, value_delimiter = ',', default_values_t = [30_000u64, 20_000, 10_000])]
    pub before: Vec<u64>,
    /// Validation episodes per candidate, and noisy held-out episodes of the choice.
    #[arg(long, default_value_t = 16)]
    pub episodes: usize,
    /// The action noise of every candidate's episodes and of the choice's noisy score.
    #[arg(long = "action-noise", default_value_t = 1e-4)]
    pub action_noise: f64,
    /// The validation episodes' first reset seed.
    #[arg(long = "first-seed", default_value_t = VALIDATION_FIRST_SEED)]
    pub first_seed: i64,
    /// gymnasium.make option for the local worker, KEY=VALUE (repeatable), after the run's
    /// own, for every episode (validation's and the held-out score's).
    #[arg(long = "env-option")]
    pub env_option: Vec<String>,
    /// Local workers to spread each evaluation's episodes over.
    #[arg(long, default_value_t = 1)]
    pub workers: usize,
    /// Choose only: leave the held-out scores to `vacm eval`.
    #[arg(long)]
    pub no_score: bool,
}

/// One candidate: its env steps, its policy and its validation mean.
#[derive(Clone, Debug, PartialEq)]
pub struct Candidate {
    pub env_steps: u64,
    pub policy: Policy,
    pub validation_success: f64,
    pub episodes: usize,
    pub eval: PathBuf,
}

/// The candidate with the highest validation mean; of equals, the latest.
pub fn choose(candidates: &[Candidate]) -> Option<&Candidate> {
    candidates.iter().max_by(|a, b| {
        a.validation_success
            .total_cmp(&b.validation_success)
            .then(a.env_steps.cmp(&b.env_steps))
    })
}

/// The candidates' env steps and policies: for each of `before`, the first kept checkpoint
/// at or past `budget - before` that precedes the final policy, then the final policy.
/// An error names a distance no kept checkpoint answers.
pub fn candidates(
    kept: &[u64],
    budget: u64,
    final_steps: u64,
    before: &[u64],
) -> Result<Vec<(u64, Policy)>> {
    let mut chosen: Vec<(u64, Policy)> = vec![];
    for &distance in before {
        let at = budget.saturating_sub(distance);
        let Some(&steps) = kept.iter().find(|&&s| s >= at) else {
            return Err(LearnerError::Config(format!(
                "no kept checkpoint at or past {at} env steps ({distance} before the budget \
                 {budget}); kept: {kept:?} (a run keeps those from run.keep_checkpoints_from of its \
                 budget, or every one with run.keep_checkpoints)"
            )));
        };
        if steps < final_steps && !chosen.iter().any(|(s, _)| *s == steps) {
            chosen.push((steps, Policy::Snapshot(steps)));
        }
    }
    chosen.sort_by_key(|(s, _)| *s);
    chosen.push((final_steps, Policy::Kept(Weights::Last)));
    Ok(chosen)
}

fn eval_args(args: &SelectArgs, policy: Policy, out: Option<PathBuf>) -> EvalArgs {
    let (snapshot, averaged, weights) = match policy {
        Policy::Snapshot(steps) => (Some(steps), false, Weights::Last),
        Policy::Kept(weights) => (None, false, weights),
        Policy::Averaged(steps) => (steps, true, Weights::Last),
    };
    EvalArgs {
        run: args.run.clone(),
        policy: weights,
        snapshot,
        averaged,
        scenarios: Some(vec!["base".into()]),
        episodes: args.episodes,
        first_seed: None,
        env_option: args.env_option.clone(),
        action_noise: args.action_noise,
        envs: None,
        workers: args.workers,
        env_addr: vec![],
        out,
    }
}

/// The base scenario's mean of an evaluation's results.
fn base_mean(results: &[eval::ScenarioResult]) -> Result<(f64, usize)> {
    results
        .iter()
        .find(|r| r.scenario == "base")
        .map(|r| (r.success_mean, r.episodes))
        .ok_or_else(|| LearnerError::Config("the evaluation has no base scenario".into()))
}

fn write_selection(
    path: &Path,
    args: &SelectArgs,
    candidates: &[Candidate],
    chosen: u64,
) -> Result<()> {
    let listed: Vec<_> = candidates
        .iter()
        .map(|c| {
            json!({
                "env_steps": c.env_steps,
                "eval": c.eval.with_extension("json"),
                "policy": c.policy.label(),
                "action_noise": args.action_noise,
                "seed_range": format!("{} onwards (--first-seed)", args.first_seed),
                "episodes": c.episodes,
                "validation_success": c.validation_success,
            })
        })
        .collect();
    let summary = json!({
        "rule": "highest mean validation success; ties to the later checkpoint",
        "chosen_env_steps": chosen,
        "candidates": listed,
        "code_version": crate::CODE_VERSION,
    });
    std::fs::write(
        path,
        serde_json::to_string_pretty(&summary).unwrap_or_default(),
    )?;
    Ok(())
}

/// Runs `vacm select`; returns the chosen candidate.
pub async fn run(args: SelectArgs) -> Result<Candidate> {
    if args.episodes == 0 {
        return Err(LearnerError::Config("--episodes must be at least 1".into()));
    }
    let run = RunDir::new(&args.run);
    let config = run.read_config()?;
    let final_steps = run.ended_env_steps()?;
    if final_steps < config.run.steps {
        return Err(LearnerError::Config(format!(
            "{}: stopped at {final_steps} env steps, short of its budget {} (resume it first)",
            args.run.display(),
            config.run.steps
        )));
    }
    let kept: Vec<u64> = kept_copies(&run.snapshots())
        .unwrap_or_default()
        .into_iter()
        .map(|(steps, _)| steps)
        .collect();
    let mut scored = vec![];
    for (env_steps, policy) in candidates(&kept, config.run.steps, final_steps, &args.before)? {
        let out = run.eval(&format!("validation-{}", policy.label()));
        let mut validation = eval_args(&args, policy, Some(out.clone()));
        validation.first_seed = Some(args.first_seed);
        let (mean, episodes) = base_mean(&eval::run(validation).await?)?;
        info!(env_steps, policy = %policy.label(), validation_success = mean, "candidate");
        scored.push(Candidate {
            env_steps,
            policy,
            validation_success: mean,
            episodes,
            eval: out,
        });
    }
    let chosen = choose(&scored)
        .cloned()
        .ok_or_else(|| LearnerError::Config("no candidates".into()))?;
    let selection = run.eval("selection").with_extension("json");
    write_selection(&selection, &args, &scored, chosen.env_steps)?;
    println!(
        "chose {} at {} env steps (validation {:.4}); {}",
        chosen.policy.label(),
        chosen.env_steps,
        chosen.validation_success,
        selection.display()
    );
    // The choice's weights as the run's `selected/`, so that `vacm eval`, `saliency` and a
    // kept copy (which has no snapshots) load it by name.
    let snapshot = match chosen.policy {
        Policy::Snapshot(steps) => Some(steps),
        _ => None,
    };
    checkpoint::save_selected(
        &run,
        snapshot,
        &SelectedWeights {
            env_steps: chosen.env_steps,
            source: chosen.policy.label(),
            validation_success: chosen.validation_success,
            code_version: crate::CODE_VERSION.to_string(),
        },
    )?;
    if !args.no_score {
        // Filed as `selected`, so that no earlier evaluation of the same weights (a Table I
        // run's `last.json`, every scenario) is overwritten.
        let selected = Policy::Kept(Weights::Selected);
        let mut deterministic = eval_args(&args, selected, None);
        deterministic.episodes = 1;
        deterministic.action_noise = 0.0;
        eval::run(deterministic).await?;
        eval::run(eval_args(&args, selected, None)).await?;
    }
    Ok(chosen)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn candidate(env_steps: u64, validation_success: f64) -> Candidate {
        Candidate {
            env_steps,
            policy: Policy::Snapshot(env_steps),
            validation_success,
            episodes: 16,
            eval: PathBuf::new(),
        }
    }

    #[test]
    fn the_highest_validation_mean_wins_and_ties_go_to_the_later() {
        let all = [
            candidate(90_004, 0.95),
            candidate(100_004, 0.97),
            candidate(110_004, 0.97),
            candidate(120_004, 0.96),
        ];
        assert_eq!(choose(&all).unwrap().env_steps, 110_004);
        assert_eq!(choose(&all[..2]).unwrap().env_steps, 100_004);
        assert!(choose(&[]).is_none());
    }

    #[test]
    fn candidates_are_the_first_kept_checkpoints_past_each_distance_and_the_final() {
        let kept: Vec<u64> = (1..=24).map(|i| i * 5_000 + 4).collect();
        let listed = candidates(&kept, 120_000, 120_004, &[30_000, 20_000, 10_000]).unwrap();
        let steps: Vec<u64> = listed.iter().map(|(s, _)| *s).collect();
        assert_eq!(steps, [90_004, 100_004, 110_004, 120_004]);
        assert_eq!(listed[3].1, Policy::Kept(Weights::Last));
        assert_eq!(listed[0].1, Policy::Snapshot(90_004));
        // A checkpoint that is the final policy's is not a second candidate.
        let listed = candidates(&kept, 120_000, 120_004, &[0]).unwrap();
        assert_eq!(listed, [(120_004, Policy::Kept(Weights::Last))]);
        let error = candidates(&[], 120_000, 120_004, &[10_000])
            .unwrap_err()
            .to_string();
        assert!(error.contains("run.keep_checkpoints"), "{error}");
    }

    #[test]
    fn noisy_results_are_named_as_eval_names_them() {
        let args = SelectArgs {
            run: PathBuf::from("r"),
            before: vec![],
            episodes: 16,
            action_noise: 1e-4,
            first_seed: VALIDATION_FIRST_SEED,
            env_option: vec![],
            workers: 1,
            no_score: false,
        };
        let mut deterministic = eval_args(&args, Policy::Snapshot(110_004), None);
        deterministic.action_noise = 0.0;
        assert_eq!(deterministic.label(), "snapshot-110004");
        let noisy = eval_args(&args, Policy::Kept(Weights::Last), None);
        assert_eq!(noisy.label(), "last-noise1e-4");
        let selected = eval_args(&args, Policy::Kept(Weights::Selected), None);
        assert_eq!(selected.label(), "selected-noise1e-4");
    }
}
