//! The learner's deterministic evaluation rounds: weights frozen when a round starts, the
//! episodes of every worker connected then gathered (a worker that leaves is no longer
//! waited for; one that joins adds its episodes), and the result compared with the run's
//! best.

use std::collections::{BTreeSet, HashSet};

use crate::algo::networks::Networks;
use crate::error::Result;
use crate::runtime::checkpoint::BestEvaluation;
use crate::runtime::coordination::Coordination;

/// One round in progress.
#[derive(Debug)]
pub struct EvaluationRound {
    pub round: u64,
    /// Env steps and updates when the round started: the weights it plays.
    pub env_steps: u64,
    pub updates: u64,
    successes: Vec<f64>,
    reported: HashSet<usize>,
    /// Workers whose episodes the round waits for.
    expected: BTreeSet<usize>,
}

/// A finished round.
#[derive(Clone, Debug, PartialEq)]
pub struct EvaluationResult {
    pub env_steps: u64,
    pub updates: u64,
    /// Mean and (population) standard deviation of the episodes' success rates.
    pub mean: f64,
    pub std: f64,
    pub episodes: usize,
}

impl EvaluationRound {
    /// Freezes `nets` as the round's policy and asks every actor for one more round; the
    /// round waits for the `expected` workers.
    pub fn start(
        coordination: &Coordination,
        nets: &Networks,
        env_steps: u64,
        expected: BTreeSet<usize>,
    ) -> Result<Self> {
        let round = coordination.open_evaluation(nets)?;
        Ok(Self::new(
            round,
            env_steps,
            coordination.updates(),
            expected,
        ))
    }

    pub fn new(round: u64, env_steps: u64, updates: u64, expected: BTreeSet<usize>) -> Self {
        Self {
            round,
            env_steps,
            updates,
            successes: vec![],
            reported: HashSet::new(),
            expected,
        }
    }

    /// Adds one worker's episodes; returns the round's result once every expected worker
    /// has reported (a worker reporting twice counts once).
    pub fn add(&mut self, worker: usize, successes: &[f64]) -> Option<EvaluationResult> {
        if self.reported.insert(worker) {
            self.successes.extend_from_slice(successes);
        }
        self.result()
    }

    /// Stops waiting for `worker` (it dropped or left); the round may be complete now.
    pub fn forget(&mut self, worker: usize) -> Option<EvaluationResult> {
        self.expected.remove(&worker);
        self.result()
    }

    fn result(&self) -> Option<EvaluationResult> {
        let waiting = self.expected.iter().any(|w| !self.reported.contains(w));
        if waiting || self.successes.is_empty() {
            return None;
        }
        let (mean, std) = mean_and_std(&self.successes);
        Some(EvaluationResult {
            env_steps: self.env_steps,
            updates: self.updates,
            mean,
            std,
            episodes: self.successes.len(),
        })
    }
}

impl EvaluationResult {
    /// Whether these weights should replace the run's best (a strictly better mean).
    pub fn beats(&self, best: Option<&BestEvaluation>) -> bool {
        best.is_none_or(|b| self.mean > b.success)
    }

    pub fn as_best(&self, code_version: &str) -> BestEvaluation {
        BestEvaluation {
            success: self.mean,
            episodes: self.episodes,
            env_steps: self.env_steps,
            updates: self.updates,
            code_version: code_version.into(),
        }
    }
}

/// Mean and population standard deviation of episode success rates.
pub fn mean_and_std(successes: &[f64]) -> (f64, f64) {
    let n = successes.len() as f64;
    let mean = successes.iter().sum::<f64>() / n;
    let variance = successes.iter().map(|s| (s - mean).powi(2)).sum::<f64>() / n;
    (mean, variance.sqrt())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_round_ends_when_every_expected_worker_reported() {
        let mut round = EvaluationRound::new(3, 5000, 4000, BTreeSet::from([0, 1]));
        assert_eq!(round.add(0, &[0.5, 0.7]), None);
        // A repeated report of the same worker neither counts twice nor ends the round.
        assert_eq!(round.add(0, &[0.0]), None);
        let result = round.add(1, &[0.9, 0.7]).expect("both workers reported");
        assert_eq!(result.episodes, 4);
        assert!((result.mean - 0.7).abs() < 1e-12);
        assert!((result.std - 0.02f64.sqrt()).abs() < 1e-12);
        assert_eq!((result.env_steps, result.updates), (5000, 4000));
    }

    #[test]
    fn only_a_strictly_better_round_replaces_the_best() {
        let mut round = EvaluationRound::new(1, 100, 50, BTreeSet::from([0]));
        let result = round.add(0, &[0.8]).unwrap();
        assert!(result.beats(None));
        let best = result.as_best("v");
        assert!(!result.beats(Some(&best)));
        let mut better = EvaluationRound::new(2, 200, 150, BTreeSet::from([0]));
        assert!(better.add(0, &[0.81]).unwrap().beats(Some(&best)));
        assert_eq!((best.env_steps, best.updates, best.episodes), (100, 50, 1));
    }

    #[test]
    fn a_worker_that_leaves_is_not_waited_for_and_one_that_joins_counts() {
        let mut round = EvaluationRound::new(1, 100, 50, BTreeSet::from([0, 1]));
        assert_eq!(round.add(0, &[1.0]), None);
        // Worker 2 joined after the round started: its episodes count, and the round
        // still waits for worker 1 ...
        assert_eq!(round.add(2, &[0.0]), None);
        // ... until worker 1 leaves.
        let result = round.forget(1).expect("no one left to wait for");
        assert_eq!(result.episodes, 2);
        assert!((result.mean - 0.5).abs() < 1e-12);
        // Every expected worker gone and no episode yet: the round waits for a joiner.
        let mut empty = EvaluationRound::new(2, 200, 100, BTreeSet::from([0]));
        assert_eq!(empty.forget(0), None);
        assert_eq!(empty.add(3, &[0.25]).map(|r| r.episodes), Some(1));
    }
}
