//! A run's folder: the one place that knows the names inside it.
//!
//! ```text
//! RUN/config.toml        the run's whole config (what --resume reads)
//! RUN/runs.jsonl         one line per invocation: seed, code version, command, machine
//! RUN/metrics.jsonl      metric records (names in `metrics`), RUN/tensorboard/ the same
//! RUN/summary.json       the last invocation's summary
//! RUN/checkpoint/        networks, optimisers, counters, generator (`checkpoint`)
//! RUN/replay/            the replay's episodes, in compressed segments (`replay_store`)
//! RUN/best/              the weights of the best in-run evaluation (selected on it)
//! RUN/last/              the weights the run ended with (its last checkpoint's networks)
//! RUN/selected/          the weights `vacm select` chose among the last checkpoints
//! RUN/snapshots/STEPS/   checkpoint copies: the last quarter's (`run.keep_checkpoints_from`), or all
//! RUN/eval/NAME.json     `vacm eval`'s results (and .csv): NAME = best | last | selected |
//!                        snapshot-STEPS | averaged, then -noiseSIGMA under action noise;
//!                        `vacm select`'s selection.json and validation-*.json
//! RUN/saliency/          `vacm saliency --run`'s strip, GIF and maps
//! RUN/workers/, RUN/eval/workers/, RUN/saliency-workers/   local workers' logs
//! ```

use std::path::{Path, PathBuf};

use crate::config::Config;
use crate::error::{LearnerError, Result};

/// Whose local workers write logs where (each job its own folder, so none overwrites
/// another's).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum WorkerLogs {
    Train,
    Eval,
    Saliency,
}

#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RunDir {
    root: PathBuf,
}

impl RunDir {
    pub const CONFIG: &'static str = "config.toml";
    pub const RUNS: &'static str = "runs.jsonl";
    pub const METRICS: &'static str = "metrics.jsonl";
    pub const TENSORBOARD: &'static str = "tensorboard";
    pub const SUMMARY: &'static str = "summary.json";
    pub const CHECKPOINT: &'static str = "checkpoint";
    pub const BEST: &'static str = "best";
    pub const LAST: &'static str = "last";
    pub const SELECTED: &'static str = "selected";
    pub const SNAPSHOTS: &'static str = "snapshots";
    pub const REPLAY: &'static str = "replay";
    pub const EVAL: &'static str = "eval";
    pub const SALIENCY: &'static str = "saliency";
    /// What `vacm reproduce` keeps of an evaluated run, relative to its folder.
    pub const KEPT: [&'static str; 12] = [
        "config.toml",
        "summary.json",
        "runs.jsonl",
        "metrics.jsonl",
        "eval/best.json",
        "eval/best.csv",
        "best/best.json",
        "best/model.safetensors",
        "eval/last.json",
        "eval/last.csv",
        "last/last.json",
        "last/model.safetensors",
    ];

    /// Kept beside `KEPT` where a run has them: the final policy's base score as the mean of
    /// several base episodes under a tiny action noise (`vacm reproduce` writes it; runs kept
    /// before it existed lack it until a reproduction evaluates their kept copy).
    /// The same goes for the policy `vacm select` chose (`vacm reproduce` chooses one in
    /// every run it trains): its weights, the choice and its scores.
    pub const KEPT_IF_PRESENT: [&'static str; 9] = [
        "eval/last-noise1e-4.json",
        "eval/last-noise1e-4.csv",
        "selected/selected.json",
        "selected/model.safetensors",
        "eval/selection.json",
        "eval/selected.json",
        "eval/selected.csv",
        "eval/selected-noise1e-4.json",
        "eval/selected-noise1e-4.csv",
    ];

    pub fn new(root: impl Into<PathBuf>) -> Self {
        Self { root: root.into() }
    }

    pub fn root(&self) -> &Path {
        &self.root
    }

    pub fn config(&self) -> PathBuf {
        self.root.join(Self::CONFIG)
    }

    /// The run's config; the error names the run when it has none.
    pub fn read_config(&self) -> Result<Config> {
        let text = std::fs::read_to_string(self.config()).map_err(|e| {
            LearnerError::Config(format!(
                "{} has no {}: {e}",
                self.root.display(),
                Self::CONFIG
            ))
        })?;
        Config::from_toml(&text)
    }

    pub fn write_config(&self, config: &Config) -> Result<()> {
        std::fs::create_dir_all(&self.root)?;
        std::fs::write(self.config(), config.to_toml())?;
        Ok(())
    }

    pub fn runs_log(&self) -> PathBuf {
        self.root.join(Self::RUNS)
    }

    pub fn metrics(&self) -> PathBuf {
        self.root.join(Self::METRICS)
    }

    pub fn tensorboard(&self) -> PathBuf {
        self.root.join(Self::TENSORBOARD)
    }

    pub fn summary(&self) -> PathBuf {
        self.root.join(Self::SUMMARY)
    }

    /// The env steps the run ended at (its `summary.json`, written as training ends); an
    /// error names a missing or unreadable summary.
    pub fn ended_env_steps(&self) -> Result<u64> {
        let path = self.summary();
        let text = std::fs::read_to_string(&path).map_err(|e| {
            LearnerError::Config(format!("{}: {e} (has the run ended?)", path.display()))
        })?;
        let summary: serde_json::Value = serde_json::from_str(&text)
            .map_err(|e| LearnerError::Config(format!("{}: {e}", path.display())))?;
        summary["env_steps"]
            .as_u64()
            .ok_or_else(|| LearnerError::Config(format!("{}: no env_steps", path.display())))
    }

    pub fn checkpoint(&self) -> PathBuf {
        self.root.join(Self::CHECKPOINT)
    }

    pub fn best(&self) -> PathBuf {
        self.root.join(Self::BEST)
    }

    pub fn last(&self) -> PathBuf {
        self.root.join(Self::LAST)
    }

    pub fn selected(&self) -> PathBuf {
        self.root.join(Self::SELECTED)
    }

    pub fn snapshots(&self) -> PathBuf {
        self.root.join(Self::SNAPSHOTS)
    }

    /// The stored replay's segment files.
    pub fn replay(&self) -> PathBuf {
        self.root.join(Self::REPLAY)
    }

    /// `vacm eval`'s results of `weights` (without extension: `.json` and `.csv` go beside).
    pub fn eval(&self, weights: &str) -> PathBuf {
        self.root.join(Self::EVAL).join(weights)
    }

    /// Whether `vacm eval` has scored `weights` here (its JSON is written last).
    pub fn has_eval(&self, weights: &str) -> bool {
        self.eval(weights).with_extension("json").is_file()
    }

    pub fn saliency(&self) -> PathBuf {
        self.root.join(Self::SALIENCY)
    }

    pub fn worker_logs(&self, job: WorkerLogs) -> PathBuf {
        match job {
            WorkerLogs::Train => self.root.join("workers"),
            WorkerLogs::Eval => self.root.join(Self::EVAL).join("workers"),
            WorkerLogs::Saliency => self.root.join("saliency-workers"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_missing_config_is_named_with_its_run() {
        let root = std::env::temp_dir().join(format!("vacm-rundir-{}", std::process::id()));
        let run = RunDir::new(&root);
        let error = run.read_config().unwrap_err().to_string();
        assert!(error.contains(&root.display().to_string()) && error.contains("config.toml"));
        let mut config = Config::default();
        config.run.seed = 7;
        run.write_config(&config).unwrap();
        assert_eq!(run.read_config().unwrap(), config);
        std::fs::remove_dir_all(root).unwrap();
    }
}
