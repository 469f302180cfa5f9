//! Checkpoints: networks, targets, optimizer state, entropy coefficient (one safetensors
//! file, keys by path), counters and RNG state (state.json). Written into a fresh folder and
//! renamed over the old one, so a crash mid-write never leaves a half checkpoint.
//!
//! The replay itself lives in `RUN/replay/` (`replay_store`), appended episode by episode; a
//! checkpoint makes it durable first and then records which stored episodes it covers, so
//! a resumed run rebuilds the replay it stopped with.
//!
//! `state.json` carries its format (`FORMAT`), and every change to what a checkpoint holds
//! goes through it; each format still loads:
//! - 1 (no `format` field): networks, optimisers and temperature; counters, the learner's
//!   generator, `best`, `network_resets`.
//! - 2: `format`; `replay`, the stored episodes it covers; `torch_seed`, the seed torch's
//!   generator was given as the checkpoint was written (so a resumed run draws the same
//!   noise as the run would have). Where the run keeps a running average of its policy
//!   (`sac.policy_average`) it also holds `average.*` tensors; one without them (written
//!   before the average was turned on) starts the average at the online weights.
//!
//! Besides the checkpoint to resume from, a run keeps `best/`: the acting networks (no
//! targets, no optimizers) of its best deterministic evaluation so far, with `best.json`
//! saying when and how well they scored. Off-policy learning on this task is not monotone,
//! so the last weights are not always the best ones (SB3's `EvalCallback` keeps the same).

use std::path::{Path, PathBuf};

use serde::{Deserialize, Serialize};
use tch::Tensor;
use tracing::{info, warn};

use crate::algo::networks::{Dims, Networks};
use crate::algo::replay::Replay;
use crate::algo::sac::Sac;
use crate::config::Config;
use crate::error::{LearnerError, Result};
use crate::rng::Rng;
use crate::runtime::replay_store::{Coverage, ReplayStore};
use crate::runtime::run_dir::RunDir;

/// The checkpoint format this build writes (and the newest it reads).
pub const FORMAT: u32 = 2;

fn format_before_numbering() -> u32 {
    1
}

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
    /// `FORMAT` when written; 1 for checkpoints from before formats were numbered.
    #[serde(default = "format_before_numbering")]
    pub format: u32,
    pub counters: Counters,
    /// The learner's generator (replay sampling, augmentation).
    #[serde(deserialize_with = "saved_rng")]
    pub rng: Rng,
    pub code_version: String,
    /// The best deterministic evaluation so far (what `best/` holds); none before the first.
    #[serde(default)]
    pub best: Option<BestEvaluation>,
    /// The updates at which the networks were reset (`sac.reset_every`; none in runs
    /// written before resets existed).
    #[serde(default)]
    pub network_resets: Vec<u64>,
    /// The stored episodes this checkpoint covers (none without `run.persist_replay`, and
    /// in format 1).
    #[serde(default)]
    pub replay: Option<Coverage>,
    /// The seed torch's generator was reset to when this checkpoint was written (none in
    /// format 1: a resume then seeds it from the learner's generator).
    #[serde(default)]
    pub torch_seed: Option<u64>,
}

impl State {
    /// A fresh run's state: nothing counted yet, the learner's generator given.
    pub fn fresh(rng: Rng, workers: usize) -> Self {
        Self {
            format: FORMAT,
            counters: Counters {
                resets: vec![0; workers],
                ..Default::default()
            },
            rng,
            code_version: crate::CODE_VERSION.into(),
            best: None,
            network_resets: vec![],
            replay: None,
            torch_seed: None,
        }
    }
}

/// When the networks in `best/` were evaluated, and how they scored.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct BestEvaluation {
    /// Mean success rate of the deterministic evaluation episodes.
    pub success: f64,
    pub episodes: usize,
    /// Env steps and updates when the evaluation round started (the weights it played).
    pub env_steps: u64,
    pub updates: u64,
    pub code_version: String,
}

/// Reads the learner's generator; a checkpoint written before the generator was Xoshiro256++
/// held one 64-bit SplitMix state (`{"state": N}`), which seeds a fresh generator so that old
/// runs still resume.
fn saved_rng<'de, D: serde::Deserializer<'de>>(deserializer: D) -> Result<Rng, D::Error> {
    #[derive(Deserialize)]
    #[serde(untagged)]
    enum Saved {
        Current(Rng),
        SplitMix { state: u64 },
    }
    Ok(match Saved::deserialize(deserializer)? {
        Saved::Current(rng) => rng,
        Saved::SplitMix { state } => {
            tracing::warn!("checkpoint holds the old SplitMix generator; reseeding from it");
            rand::SeedableRng::seed_from_u64(state)
        }
    })
}

fn error(path: &Path, message: impl ToString) -> LearnerError {
    LearnerError::Checkpoint {
        path: path.display().to_string(),
        message: message.to_string(),
    }
}

/// The checkpoint's files inside its folder.
const STATE: &str = "state.json";
const TENSORS: &str = "model.safetensors";
const BEST: &str = "best.json";
const LAST: &str = "last.json";
const SELECTED: &str = "selected.json";

/// Whether `run` holds a checkpoint to resume (one that a kill left moved aside counts:
/// it is put back first).
pub fn has_checkpoint(run: &RunDir) -> bool {
    recover(&run.checkpoint()).is_ok() && run.checkpoint().join(STATE).exists()
}

/// Whether `run` has kept a best policy (its weights file is there).
pub fn has_best(run: &RunDir) -> bool {
    run.best().join(TENSORS).is_file()
}

/// Which weights of a run to load: "policy" in `vacm eval --policy` and `vacm saliency`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Weights {
    /// `best/`: the weights of the run's best in-run evaluation (selected on those
    /// evaluations' episodes).
    Best,
    /// The weights the run ended with: `last/`, or its last checkpoint's where a run has
    /// no `last/` (one still training, or one kept before `last/` existed).
    Last,
    /// `selected/`: the weights `vacm select` chose among the run's last checkpoints on
    /// validation episodes (episodes no score reads).
    Selected,
}

impl Weights {
    pub fn name(self) -> &'static str {
        match self {
            Weights::Best => "best",
            Weights::Last => "last",
            Weights::Selected => "selected",
        }
    }
}

/// The networks of a run's `weights`, on the CPU, built with the run's config.
pub fn load_weights(
    run: &RunDir,
    weights: Weights,
    config: &Config,
    action_low: &[f32],
    action_high: &[f32],
    dims: &Dims,
) -> Result<Networks> {
    match weights {
        Weights::Best => {
            let mut nets = Networks::new(config, dims, tch::Device::Cpu);
            let best = load_best(run, &mut nets)?;
            info!(
                env_steps = best.env_steps,
                success = best.success,
                "loaded best/"
            );
            Ok(nets)
        }
        Weights::Selected => {
            let mut nets = Networks::new(config, dims, tch::Device::Cpu);
            let selected = load_selected(run, &mut nets)?;
            info!(
                env_steps = selected.env_steps,
                source = %selected.source,
                "loaded selected/"
            );
            Ok(nets)
        }
        Weights::Last if run.last().join(TENSORS).is_file() => {
            let mut nets = Networks::new(config, dims, tch::Device::Cpu);
            let last = load_last(run, &mut nets)?;
            info!(env_steps = last.env_steps, "loaded last/");
            Ok(nets)
        }
        Weights::Last => {
            recover(&run.checkpoint())?;
            let (nets, state) =
                checkpoint_networks(&run.checkpoint(), config, action_low, action_high, dims)?;
            info!(
                env_steps = state.counters.env_steps,
                "loaded the last checkpoint"
            );
            Ok(nets)
        }
    }
}

/// The networks of the checkpoint copy a run kept at `steps` env steps
/// (`RUN/snapshots/STEPS/`); a missing one is an error that lists those kept.
pub fn load_snapshot(
    run: &RunDir,
    steps: u64,
    config: &Config,
    action_low: &[f32],
    action_high: &[f32],
    dims: &Dims,
) -> Result<Networks> {
    let path = snapshot_path(run, steps)?;
    let (nets, state) = checkpoint_networks(&path, config, action_low, action_high, dims)?;
    info!(env_steps = state.counters.env_steps, path = %path.display(), "loaded a snapshot");
    Ok(nets)
}

/// The running average of the policy (`sac.policy_average`) that a run's last checkpoint
/// holds, or its copy kept at `snapshot` env steps; an error where the run kept none.
pub fn load_average(
    run: &RunDir,
    snapshot: Option<u64>,
    config: &Config,
    action_low: &[f32],
    action_high: &[f32],
    dims: &Dims,
) -> Result<Networks> {
    if config.sac.policy_average <= 0.0 {
        return Err(LearnerError::Config(
            "the run kept no average of its policy (its sac.policy_average is 0)".into(),
        ));
    }
    let path = match snapshot {
        Some(steps) => snapshot_path(run, steps)?,
        None => {
            recover(&run.checkpoint())?;
            run.checkpoint()
        }
    };
    let tensors = Tensor::read_safetensors(path.join(TENSORS)).map_err(|e| error(&path, e))?;
    if !tensors.iter().any(|(name, _)| name.starts_with("average.")) {
        return Err(error(
            &path,
            "holds no average of the policy (written before sac.policy_average was set)",
        ));
    }
    let mut sac = Sac::new(config, dims, action_low, action_high, tch::Device::Cpu);
    let state = load_from(&path, &mut sac)?;
    info!(env_steps = state.counters.env_steps, path = %path.display(), "loaded the policy's average");
    sac.average
        .ok_or_else(|| LearnerError::Config("sac.policy_average is 0".into()))
}

/// `RUN/snapshots/STEPS/`, or an error that lists the snapshots kept.
fn snapshot_path(run: &RunDir, steps: u64) -> Result<PathBuf> {
    let kept = kept_copies(&run.snapshots()).unwrap_or_default();
    if let Some((_, path)) = kept.iter().find(|(s, _)| *s == steps) {
        return Ok(path.clone());
    }
    let kept = if kept.is_empty() {
        "none (the run did not set run.keep_checkpoints)".to_string()
    } else {
        kept.iter()
            .map(|(s, _)| s.to_string())
            .collect::<Vec<_>>()
            .join(", ")
    };
    Err(LearnerError::Config(format!(
        "no snapshot at {steps} env steps in {}; kept: {kept}",
        run.snapshots().display()
    )))
}

/// The checkpoint copies in `dir` (`DIR/STEPS/state.json`), in order of env steps.
pub fn kept_copies(dir: &Path) -> std::io::Result<Vec<(u64, PathBuf)>> {
    let mut found: Vec<(u64, PathBuf)> = std::fs::read_dir(dir)?
        .filter_map(|entry| {
            let path = entry.ok()?.path();
            let steps = path.file_name()?.to_str()?.parse::<u64>().ok()?;
            path.join(STATE).is_file().then_some((steps, path))
        })
        .collect();
    found.sort();
    Ok(found)
}

/// Where `publish` moves the folder it replaces while it renames the new one in.
fn previous_of(target: &Path) -> PathBuf {
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    target
        .parent()
        .unwrap_or(Path::new("."))
        .join(format!(".{name}-previous"))
}

/// Puts back the last whole copy of `target` when a process was killed between
/// `publish`'s two renames (the old copy moved aside, the new one not yet in place).
pub fn recover(target: &Path) -> Result<()> {
    let previous = previous_of(target);
    if !target.exists() && previous.exists() {
        warn!(path = %target.display(), "restoring the last whole copy after an interrupted write");
        std::fs::rename(previous, target)?;
    }
    Ok(())
}

/// Writes the tensors and a JSON file into a fresh folder beside `target`, then renames it
/// over `target`. Killed at any point, it leaves `target` whole: the old one, the new one,
/// or the old one moved aside, which `recover` puts back.
fn publish(
    target: &Path,
    tensors: &[(String, Tensor)],
    json_name: &str,
    json: String,
) -> Result<()> {
    let parent = target.parent().unwrap_or(Path::new("."));
    let name = target
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_default();
    let staging = parent.join(format!(".{name}-{}", std::process::id()));
    if staging.exists() {
        std::fs::remove_dir_all(&staging)?;
    }
    std::fs::create_dir_all(&staging)?;
    let named: Vec<(&str, &Tensor)> = tensors.iter().map(|(n, t)| (n.as_str(), t)).collect();
    Tensor::write_safetensors(&named, staging.join(TENSORS)).map_err(|e| error(target, e))?;
    std::fs::write(staging.join(json_name), json)?;
    recover(target)?;
    let previous = previous_of(target);
    if previous.exists() {
        std::fs::remove_dir_all(&previous)?;
    }
    if target.exists() {
        std::fs::rename(target, &previous)?;
    }
    std::fs::rename(&staging, target)?;
    if previous.exists() {
        std::fs::remove_dir_all(&previous)?;
    }
    Ok(())
}

pub fn save(run: &RunDir, sac: &Sac, state: &State) -> Result<()> {
    let target = run.checkpoint();
    let state = State {
        format: FORMAT,
        network_resets: sac.resets.clone(),
        ..state.clone()
    };
    let json = serde_json::to_string_pretty(&state).map_err(|e| error(&target, e))?;
    publish(&target, &sac.state_tensors(), STATE, json)
}

/// A checkpoint with the replay behind it: the store's episodes made durable first, the
/// checkpoint (recording what they cover) renamed in second, and only then the segments
/// it no longer needs deleted. If the store cannot vouch for its episodes (a write failed)
/// nothing is written and the last good checkpoint stays.
pub fn save_with_replay(
    run: &RunDir,
    sac: &Sac,
    state: &mut State,
    stored: Option<(&mut ReplayStore, &Replay)>,
) -> Result<()> {
    let Some((store, replay)) = stored else {
        state.replay = None;
        return save(run, sac, state);
    };
    let coverage = store.sync(replay)?;
    state.replay = Some(coverage.clone());
    save(run, sac, state)?;
    store.forget_before(&coverage)
}

/// Copies the checkpoint just written to `RUN/snapshots/ENV_STEPS/` (`run.keep_checkpoints`),
/// for `vacm diagnose --snapshots RUN/snapshots`.
pub fn keep_copy(run: &RunDir, env_steps: u64) -> Result<()> {
    let target = run.snapshots().join(env_steps.to_string());
    std::fs::create_dir_all(&target)?;
    for name in [STATE, TENSORS] {
        std::fs::copy(run.checkpoint().join(name), target.join(name))?;
    }
    Ok(())
}

/// Where a run's weights ended: `last/last.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct LastWeights {
    pub env_steps: u64,
    pub updates: u64,
    pub code_version: String,
}

/// Keeps the networks a run ends with in `last/` (small: no optimiser, no targets), so
/// that a kept run's final policy can be scored after its checkpoint is gone.
pub fn save_last(run: &RunDir, nets: &Networks, last: &LastWeights) -> Result<()> {
    let json = serde_json::to_string_pretty(last).map_err(|e| error(&run.last(), e))?;
    publish(&run.last(), &nets.named_variables(), LAST, json)
}

/// Loads a run's `last/` into `nets` (built with the run's config).
fn load_last(run: &RunDir, nets: &mut Networks) -> Result<LastWeights> {
    let target = run.last();
    recover(&target)?;
    let last: LastWeights = serde_json::from_str(&std::fs::read_to_string(target.join(LAST))?)
        .map_err(|e| error(&target, format!("{LAST}: {e}")))?;
    load_networks(&target, nets)?;
    Ok(last)
}

/// What `vacm select` chose: `selected/selected.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SelectedWeights {
    /// The env steps of the chosen checkpoint (the final policy's, where it won).
    pub env_steps: u64,
    /// The candidate's name as `vacm eval` files it: `snapshot-STEPS` or `last`.
    pub source: String,
    /// Its mean success on the validation episodes.
    pub validation_success: f64,
    pub code_version: String,
}

/// The online networks' tensors of a checkpoint folder, under the names `last/` and
/// `best/` give them (no optimiser, no targets).
fn online_tensors(target: &Path) -> Result<Vec<(String, Tensor)>> {
    let tensors = Tensor::read_safetensors(target.join(TENSORS)).map_err(|e| error(target, e))?;
    Ok(tensors
        .into_iter()
        .filter_map(|(name, t)| Some((name.strip_prefix("online.")?.to_string(), t)))
        .collect())
}

/// Keeps as the run's `selected/` the networks of its checkpoint copy at `snapshot` env
/// steps, or of its final policy (`None`: `last/`, or the last checkpoint's), without
/// building them: the copy's online networks are what `last/` holds of a checkpoint.
pub fn save_selected(
    run: &RunDir,
    snapshot: Option<u64>,
    selected: &SelectedWeights,
) -> Result<()> {
    let tensors = match snapshot {
        Some(steps) => online_tensors(&snapshot_path(run, steps)?)?,
        None if run.last().join(TENSORS).is_file() => {
            let path = run.last().join(TENSORS);
            Tensor::read_safetensors(&path).map_err(|e| error(&run.last(), e))?
        }
        None => {
            recover(&run.checkpoint())?;
            online_tensors(&run.checkpoint())?
        }
    };
    if tensors.is_empty() {
        return Err(error(
            &run.selected(),
            "the chosen checkpoint holds no networks",
        ));
    }
    let json = serde_json::to_string_pretty(selected).map_err(|e| error(&run.selected(), e))?;
    publish(&run.selected(), &tensors, SELECTED, json)
}

/// Loads a run's `selected/` into `nets` (built with the run's config).
fn load_selected(run: &RunDir, nets: &mut Networks) -> Result<SelectedWeights> {
    let target = run.selected();
    recover(&target)?;
    let text = std::fs::read_to_string(target.join(SELECTED)).map_err(|_| {
        error(
            &target,
            "no selected policy here (`vacm select --run RUN` chooses one)",
        )
    })?;
    let selected: SelectedWeights =
        serde_json::from_str(&text).map_err(|e| error(&target, format!("{SELECTED}: {e}")))?;
    load_networks(&target, nets)?;
    Ok(selected)
}

/// Copies the weights file of a published folder (`best/`, `last/`) into `nets`.
fn load_networks(target: &Path, nets: &mut Networks) -> Result<()> {
    let saved = Tensor::read_safetensors(target.join(TENSORS))
        .map_err(|e| error(target, e))?
        .into_iter()
        .collect();
    nets.load_variables(&saved, "")
        .map_err(|e| error(target, e))
}

/// Keeps `nets` (the weights an evaluation played) as the run's best policy.
pub fn save_best(run: &RunDir, nets: &Networks, best: &BestEvaluation) -> Result<()> {
    let json = serde_json::to_string_pretty(best).map_err(|e| error(&run.best(), e))?;
    publish(&run.best(), &nets.named_variables(), BEST, json)
}

/// What a run's `best/` says about itself, if it has one.
pub fn read_best(run: &RunDir) -> Result<Option<BestEvaluation>> {
    recover(&run.best())?;
    let path = run.best().join(BEST);
    if !path.exists() {
        return Ok(None);
    }
    serde_json::from_str(&std::fs::read_to_string(&path)?)
        .map(Some)
        .map_err(|e| error(&path, e))
}

/// Loads a run's best policy into `nets` (built with the run's config).
pub fn load_best(run: &RunDir, nets: &mut Networks) -> Result<BestEvaluation> {
    let target = run.best();
    let best = read_best(run)?.ok_or_else(|| {
        error(
            &target,
            "no best policy here (a run keeps one after its first evaluation)",
        )
    })?;
    load_networks(&target, nets)?;
    Ok(best)
}

pub fn load(run: &RunDir, sac: &mut Sac) -> Result<State> {
    let target = run.checkpoint();
    recover(&target)?;
    load_from(&target, sac)
}

/// Loads a checkpoint folder that may lie outside its run (a copy kept aside, e.g. one per
/// evaluation for `vacm diagnose --snapshots`).
pub fn load_from(target: &Path, sac: &mut Sac) -> Result<State> {
    if !target.join(STATE).exists() {
        return Err(error(target, "no checkpoint here (run with --out first)"));
    }
    let state: State = serde_json::from_str(&std::fs::read_to_string(target.join(STATE))?)
        .map_err(|e| error(target, format!("{STATE}: {e}")))?;
    if state.format > FORMAT {
        return Err(error(
            target,
            format!(
                "written in checkpoint format {}; this build reads formats up to {FORMAT} (use the vacm that wrote it, or a newer one)",
                state.format
            ),
        ));
    }
    let tensors = Tensor::read_safetensors(target.join(TENSORS)).map_err(|e| error(target, e))?;
    sac.load_state_tensors(tensors)
        .map_err(|e| error(target, e))?;
    sac.updates = state.counters.updates;
    sac.resets = state.network_resets.clone();
    Ok(state)
}

/// The online networks of the checkpoint folder `target`, on the CPU, with its state.
pub fn checkpoint_networks(
    target: &Path,
    config: &Config,
    action_low: &[f32],
    action_high: &[f32],
    dims: &Dims,
) -> Result<(Networks, State)> {
    let mut sac = Sac::new(config, dims, action_low, action_high, tch::Device::Cpu);
    let state = load_from(target, &mut sac)?;
    Ok((sac.nets, state))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::networks::{Dims, VALVE};
    use crate::config::Config;
    use tch::{Device, Kind};

    #[test]
    fn save_and_load_give_identical_outputs() {
        let config = Config::default();
        let dims = VALVE;
        tch::manual_seed(1);
        let mut saved = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        saved.resets = vec![7, 14];
        tch::manual_seed(2);
        let mut loaded = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let images = Tensor::randint(255, [3, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        let vector = Tensor::randn([3, 9], (Kind::Float, Device::Cpu));
        let outputs = |sac: &Sac| {
            tch::no_grad(|| {
                let (y, mask) = sac.nets.observation_features(Some(&images), &vector);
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
        let root = std::env::temp_dir().join(format!("vacm-ckpt-{}", std::process::id()));
        std::fs::create_dir_all(&root).unwrap();
        let run = RunDir::new(&root);
        let state = State {
            counters: Counters {
                env_steps: 42,
                updates: 7,
                episodes: 1,
                resets: vec![3],
            },
            ..State::fresh(crate::rng::stream(5, crate::rng::Purpose::Learner, 0), 1)
        };
        save(&run, &saved, &state).unwrap();
        save(&run, &saved, &state).unwrap(); // over an existing checkpoint
        let restored = load(&run, &mut loaded).unwrap();
        assert_eq!(loaded.resets, [7, 14], "the resets so far are checkpointed");
        assert_eq!(restored.network_resets, [7, 14]);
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
        // Killed between publish's renames: the old copy aside, the new one not yet in
        // place (and a killed process's staging folder left over). Resume finds the old.
        std::fs::rename(run.checkpoint(), previous_of(&run.checkpoint())).unwrap();
        std::fs::create_dir_all(root.join(".checkpoint-99999")).unwrap();
        assert!(!run.checkpoint().exists());
        let recovered = load(&run, &mut loaded).unwrap();
        assert_eq!(recovered.counters, state.counters);
        assert!(
            run.checkpoint().join("state.json").exists()
                && !previous_of(&run.checkpoint()).exists()
        );
        save(&run, &saved, &state).unwrap(); // and the next save goes through
        std::fs::remove_dir_all(root).unwrap();
    }

    /// An empty run folder of its own in the temp dir: (its path, the run).
    fn scratch_run(name: &str) -> (PathBuf, RunDir) {
        let root = std::env::temp_dir().join(format!("vacm-{name}-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let run = RunDir::new(&root);
        (root, run)
    }

    /// Two checkpoints of different weights (torch seeds 1 and 2), kept as copies at 5000
    /// and 10000 env steps; the second is also the run's last checkpoint.
    fn keep_two_copies(run: &RunDir, config: &Config) -> [Sac; 2] {
        [(1, 5000), (2, 10000)].map(|(seed, steps)| {
            tch::manual_seed(seed);
            let sac = Sac::new(config, &VALVE, &[0.0; 6], &[1.0; 6], Device::Cpu);
            let fresh = crate::rng::stream(5, crate::rng::Purpose::Learner, 0);
            save(run, &sac, &State::fresh(fresh, 1)).unwrap();
            keep_copy(run, steps).unwrap();
            sac
        })
    }

    /// The largest difference between two networks' observation features on one random
    /// batch of frames and vectors.
    fn feature_gap(a: &Networks, b: &Networks) -> f64 {
        let vector = Tensor::randn([2, 9], (Kind::Float, Device::Cpu));
        let images = Tensor::randint(255, [2, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        let features =
            |nets: &Networks| tch::no_grad(|| nets.observation_features(Some(&images), &vector).0);
        (features(a) - features(b)).abs().max().double_value(&[])
    }

    #[test]
    fn a_kept_copy_loads_by_its_env_steps_and_a_missing_one_names_those_kept() {
        let config = Config::default();
        let dims = VALVE;
        let (root, run) = scratch_run("snapshot");
        let error_of =
            |steps| match load_snapshot(&run, steps, &config, &[0.0; 6], &[1.0; 6], &dims) {
                Ok(_) => panic!("a snapshot at {steps} env steps loaded"),
                Err(e) => e.to_string(),
            };
        let missing = error_of(5000);
        assert!(missing.contains("run.keep_checkpoints"), "{missing}");
        // Two checkpoints kept aside, with different weights: the one asked for loads.
        let [first, _] = keep_two_copies(&run, &config);
        let loaded = load_snapshot(&run, 5000, &config, &[0.0; 6], &[1.0; 6], &dims).unwrap();
        let gap = feature_gap(&first.nets, &loaded);
        assert_eq!(gap, 0.0, "the 5000-step copy, not the last checkpoint");
        let missing = error_of(7000);
        assert!(missing.contains("kept: 5000, 10000"), "{missing}");
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn the_selected_policy_is_the_chosen_copys_networks_and_loads_as_they_do() {
        let config = Config::default();
        let dims = VALVE;
        let (root, run) = scratch_run("selected");
        let load = |weights| load_weights(&run, weights, &config, &[0.0; 6], &[1.0; 6], &dims);
        let missing = load(Weights::Selected).err().expect("nothing selected yet");
        assert!(missing.to_string().contains("vacm select"), "{missing}");
        let [at_5000, at_10000] = keep_two_copies(&run, &config);
        let chosen = SelectedWeights {
            env_steps: 5000,
            source: "snapshot-5000".into(),
            validation_success: 0.97,
            code_version: "test".into(),
        };
        save_selected(&run, Some(5000), &chosen).unwrap();
        assert_eq!(
            feature_gap(&at_5000.nets, &load(Weights::Selected).unwrap()),
            0.0
        );
        // The final policy chosen: the last checkpoint's networks (no last/ here).
        let last = SelectedWeights {
            env_steps: 10000,
            source: "last".into(),
            ..chosen
        };
        save_selected(&run, None, &last).unwrap();
        assert_eq!(
            feature_gap(&at_10000.nets, &load(Weights::Selected).unwrap()),
            0.0
        );
        let text = std::fs::read_to_string(run.selected().join(SELECTED)).unwrap();
        assert_eq!(
            serde_json::from_str::<SelectedWeights>(&text).unwrap(),
            last
        );
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn the_policy_average_loads_only_where_the_run_kept_one() {
        let mut config = Config::default();
        let dims = VALVE;
        let root = std::env::temp_dir().join(format!("vacm-average-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let run = RunDir::new(&root);
        let state = State::fresh(crate::rng::stream(5, crate::rng::Purpose::Learner, 0), 1);
        let error_of =
            |config: &Config| match load_average(&run, None, config, &[0.0; 6], &[1.0; 6], &dims) {
                Ok(_) => panic!("an average loaded"),
                Err(e) => e.to_string(),
            };
        assert!(error_of(&config).contains("sac.policy_average is 0"));
        // A checkpoint written without the average, read with a config that asks for one.
        save(
            &run,
            &Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu),
            &state,
        )
        .unwrap();
        config.sac.policy_average = 0.01;
        assert!(
            error_of(&config).contains("holds no average"),
            "{}",
            error_of(&config)
        );
        let sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        // An average apart from the online weights, so the test can tell which one loaded.
        let average = sac.average.as_ref().unwrap();
        tch::no_grad(|| {
            for (_, mut t) in average.named_variables() {
                let _ = t.g_add_scalar_(0.5);
            }
        });
        save(&run, &sac, &state).unwrap();
        let loaded = load_average(&run, None, &config, &[0.0; 6], &[1.0; 6], &dims).unwrap();
        let loaded_vars: std::collections::HashMap<String, Tensor> =
            loaded.named_variables().into_iter().collect();
        for (name, t) in average.named_variables() {
            assert_eq!(
                (&t - &loaded_vars[&name]).abs().max().double_value(&[]),
                0.0
            );
        }
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn the_best_policy_loads_into_fresh_networks_with_identical_outputs() {
        let config = Config {
            model: crate::config::ModelConfig {
                kind: crate::config::ModelKind::Vacm,
                ..Default::default()
            },
            ..Config::default()
        };
        let dims = VALVE;
        tch::manual_seed(3);
        let saved = Networks::new(&config, &dims, Device::Cpu);
        tch::manual_seed(4);
        let mut loaded = Networks::new(&config, &dims, Device::Cpu);
        let images = Tensor::randint(255, [2, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        let vector = Tensor::randn([2, 9], (Kind::Float, Device::Cpu));
        let features =
            |nets: &Networks| tch::no_grad(|| nets.observation_features(Some(&images), &vector).0);
        let before = features(&saved);
        assert!((&before - features(&loaded)).abs().max().double_value(&[]) > 0.0);
        let root = std::env::temp_dir().join(format!("vacm-best-{}", std::process::id()));
        std::fs::create_dir_all(&root).unwrap();
        let run = RunDir::new(&root);
        let best = BestEvaluation {
            success: 0.93,
            episodes: 4,
            env_steps: 65_000,
            updates: 58_000,
            code_version: "test".into(),
        };
        save_best(&run, &saved, &best).unwrap();
        save_best(&run, &saved, &best).unwrap(); // over an existing one
        assert_eq!(load_best(&run, &mut loaded).unwrap(), best);
        assert_eq!(
            (&before - features(&loaded)).abs().max().double_value(&[]),
            0.0
        );
        // A model of another shape is refused by name, and the error says which tensor.
        let other = Config {
            model: crate::config::ModelConfig {
                hidden: 64,
                ..config.model.clone()
            },
            ..config.clone()
        };
        let mut wrong = Networks::new(&other, &dims, Device::Cpu);
        let error = load_best(&run, &mut wrong).unwrap_err().to_string();
        assert!(error.contains("shape"), "{error}");
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn an_old_checkpoint_generator_still_loads() {
        let old = r#"{"counters": {"env_steps": 1, "updates": 0, "episodes": 0, "resets": []},
                      "rng": {"state": 12345}, "code_version": "old"}"#;
        let state: State = serde_json::from_str(old).unwrap();
        let again: State = serde_json::from_str(old).unwrap();
        assert_eq!(state.rng, again.rng);
        let round_trip: State =
            serde_json::from_str(&serde_json::to_string(&state).unwrap()).unwrap();
        assert_eq!(round_trip.rng, state.rng);
    }

    fn sac_model() -> (Config, Dims) {
        let mut config = Config::default();
        config.model.kind = crate::config::ModelKind::Sac;
        (config, VALVE)
    }

    #[test]
    fn a_format_one_checkpoint_still_loads_and_a_newer_format_is_refused() {
        let (config, dims) = sac_model();
        let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let root = std::env::temp_dir().join(format!("vacm-format-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let run = RunDir::new(&root);
        let state = State::fresh(crate::rng::stream(1, crate::rng::Purpose::Learner, 0), 2);
        save(&run, &sac, &state).unwrap();
        let path = run.checkpoint().join(STATE);
        let mut json: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(json["format"], FORMAT);
        // As a checkpoint written before formats were numbered: no format, no replay.
        for key in ["format", "replay", "torch_seed"] {
            json.as_object_mut().unwrap().remove(key);
        }
        std::fs::write(&path, json.to_string()).unwrap();
        let old = load(&run, &mut sac).unwrap();
        assert_eq!((old.format, old.replay, old.torch_seed), (1, None, None));
        json["format"] = (FORMAT + 1).into();
        std::fs::write(&path, json.to_string()).unwrap();
        let error = load(&run, &mut sac).unwrap_err().to_string();
        assert!(error.contains(&format!("format {}", FORMAT + 1)), "{error}");
        std::fs::remove_dir_all(root).unwrap();
    }

    /// The store's episodes are durable before the checkpoint that counts them, and a store
    /// that failed a write cannot vouch for a checkpoint: the last good one stays as it was.
    #[test]
    fn a_failed_replay_write_leaves_the_last_checkpoint_untouched() {
        let (config, dims) = sac_model();
        let sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let root = std::env::temp_dir().join(format!("vacm-failing-{}", std::process::id()));
        let _ = std::fs::remove_dir_all(&root);
        std::fs::create_dir_all(&root).unwrap();
        let run = RunDir::new(&root);
        let layout = sac.nets.replay_layout();
        let mut store = ReplayStore::create(&run.replay(), layout).unwrap();
        let mut replay = Replay::new(layout, 10_000);
        let mut rng = crate::rng::stream(2, crate::rng::Purpose::Learner, 0);
        let mut add = |replay: &mut Replay, store: &mut ReplayStore| {
            let episode = crate::algo::replay::fixtures::random_episode(layout, &mut rng);
            let placed = replay.push(&episode);
            store.append(placed.id, placed.first_frame, &episode)
        };
        add(&mut replay, &mut store).unwrap();
        add(&mut replay, &mut store).unwrap();
        let mut state = State::fresh(crate::rng::stream(1, crate::rng::Purpose::Learner, 0), 1);
        save_with_replay(&run, &sac, &mut state, Some((&mut store, &replay))).unwrap();
        let good = std::fs::read(run.checkpoint().join(STATE)).unwrap();
        store.fail_writes = true;
        assert!(add(&mut replay, &mut store).is_err());
        store.fail_writes = false;
        state.counters.env_steps = 999;
        let error = save_with_replay(&run, &sac, &mut state, Some((&mut store, &replay)))
            .unwrap_err()
            .to_string();
        assert!(error.contains("stored replay"), "{error}");
        assert_eq!(std::fs::read(run.checkpoint().join(STATE)).unwrap(), good);
        let mut loaded = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let kept = load(&run, &mut loaded).unwrap();
        assert_eq!(kept.replay.unwrap().next_episode, 2);
        std::fs::remove_dir_all(root).unwrap();
    }

    #[test]
    fn a_missing_checkpoint_is_a_clear_error() {
        let config = Config::default();
        let dims = Dims {
            privileged: 0,
            ..VALVE
        };
        let mut sac = Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let error = load(&RunDir::new("/nonexistent/run"), &mut sac).unwrap_err();
        assert!(error.to_string().contains("no checkpoint"), "{error}");
    }
}
