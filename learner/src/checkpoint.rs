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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::Config;
    use crate::nets::{Dims, VALVE};
    use tch::{Device, Kind};

    #[test]
    fn save_and_load_give_identical_outputs() {
        let config = Config::default();
        let dims = VALVE;
        tch::manual_seed(1);
        let saved = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        tch::manual_seed(2);
        let mut loaded = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let images = Tensor::randint(255, [3, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        let joints = Tensor::randn([3, 9], (Kind::Float, Device::Cpu));
        let outputs = |sac: &Sac| {
            tch::no_grad(|| {
                let (y, mask) = sac.nets.observation_features(&images, &joints);
                // Any (3, 128) input that depends on y serves the actor and critics.
                let z = y
                    .sum_dim_intlist(-1, true, Kind::Float)
                    .expand([3, 128], false);
                let action = sac.nets.actor.deterministic(&z);
                let (q1, _) = sac.nets.critic.forward(
                    &Tensor::cat(
                        &[
                            z.shallow_clone(),
                            Tensor::zeros([3, dims.privileged], (Kind::Float, Device::Cpu)),
                        ],
                        -1,
                    ),
                    &action,
                );
                (
                    y,
                    mask.unwrap_or_else(|| Tensor::zeros([1], (Kind::Float, Device::Cpu))),
                    action,
                    q1,
                )
            })
        };
        let before = outputs(&saved);
        assert!(
            (&before.0 - outputs(&loaded).0)
                .abs()
                .max()
                .double_value(&[])
                > 0.0
        );
        let run = std::env::temp_dir().join(format!("vacm-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&run).unwrap();
        let state = State {
            counters: Counters {
                env_steps: 42,
                updates: 7,
                episodes: 1,
                resets: vec![3],
            },
            rng: SplitMix64::new(5),
            code_version: "test".into(),
        };
        save(&run, &saved, &state).unwrap();
        save(&run, &saved, &state).unwrap(); // over an existing checkpoint
        let restored = load(&run, &mut loaded).unwrap();
        assert_eq!(restored.counters, state.counters);
        assert_eq!(restored.rng, state.rng);
        assert_eq!(loaded.updates, 7);
        let after = outputs(&loaded);
        for (a, b) in [
            (&before.0, &after.0),
            (&before.1, &after.1),
            (&before.2, &after.2),
            (&before.3, &after.3),
        ] {
            assert_eq!((a - b).abs().max().double_value(&[]), 0.0);
        }
        assert!((loaded.alpha() - saved.alpha()).abs() < 1e-12);
        std::fs::remove_dir_all(run).unwrap();
    }

    #[test]
    fn a_missing_checkpoint_is_a_clear_error() {
        let config = Config::default();
        let dims = Dims {
            privileged: 0,
            ..VALVE
        };
        let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let error = load(Path::new("/nonexistent/run"), &mut sac).unwrap_err();
        assert!(error.to_string().contains("no checkpoint"), "{error}");
    }
}
