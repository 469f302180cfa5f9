//! Checkpoints: networks, targets, optimizer state, entropy coefficient (one safetensors
//! file, keys by path), counters and RNG state (state.json). Written into a fresh folder and
//! renamed over the old one, so a crash mid-write never leaves a half checkpoint.

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::Tensor;

use crate::error::{LearnerError, Result};
use crate::rng::SplitMix64;
use crate::sac::Sac;

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Counters {
    pub env_steps: u64,
    pub updates: u64,
    pub episodes: u64,
    /// Training-episode resets so far, per worker slot (their seeds derive from it).
    pub resets: Vec<u64>,
}

#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct State {
    pub counters: Counters,
    pub rng: SplitMix64,
    pub code_version: String,
}

pub fn dir(run: &Path) -> PathBuf {
    run.join("checkpoint")
}

pub fn save(run: &Path, sac: &Sac, state: &State) -> Result<()> {
    let target = dir(run);
    let staging = run.join(format!(".checkpoint-{}", std::process::id()));
    let fail = |message: String| LearnerError::Checkpoint {
        path: target.display().to_string(),
        message,
    };
    if staging.exists() {
        std::fs::remove_dir_all(&staging)?;
    }
    std::fs::create_dir_all(&staging)?;
    let tensors = sac.state_tensors();
    let named: Vec<(&str, &Tensor)> = tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
    Tensor::write_safetensors(&named, staging.join("model.safetensors"))
        .map_err(|e| fail(e.to_string()))?;
    let json = serde_json::to_string_pretty(state).map_err(|e| fail(e.to_string()))?;
    std::fs::write(staging.join("state.json"), json)?;
    let previous = run.join(".checkpoint-previous");
    if previous.exists() {
        std::fs::remove_dir_all(&previous)?;
    }
    if target.exists() {
        std::fs::rename(&target, &previous)?;
    }
    std::fs::rename(&staging, &target)?;
    if previous.exists() {
        std::fs::remove_dir_all(&previous)?;
    }
    Ok(())
}

pub fn load(run: &Path, sac: &mut Sac) -> Result<State> {
    let target = dir(run);
    let fail = |message: String| LearnerError::Checkpoint {
        path: target.display().to_string(),
        message,
    };
    if !target.join("state.json").exists() {
        return Err(fail("no checkpoint here (run with --out first)".into()));
    }
    let state: State = serde_json::from_str(&std::fs::read_to_string(target.join("state.json"))?)
        .map_err(|e| fail(format!("state.json: {e}")))?;
    let tensors = Tensor::read_safetensors(target.join("model.safetensors"))
        .map_err(|e| fail(e.to_string()))?;
    sac.load_state_tensors(tensors).map_err(fail)?;
    sac.updates = state.counters.updates;
    Ok(state)
}
