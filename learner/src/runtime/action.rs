//! Batched inference for K envs: the acting copy's actions (with the noise of `noise`) and
//! deterministic episodes (in-run evaluation and `vacm eval`).

use tch::{Kind, Tensor};

use crate::algo::model::actor::to_bounds;
use crate::algo::model::memory::Window;
use crate::algo::networks::Networks;
use crate::config::ModelConfig;
use crate::envclient::{Batch, EnvClient};
use crate::error::Result;
use crate::rng::{uniforms, Rng};

/// How the policy picks actions.
pub enum Choice<'a> {
    /// Uniform in the squashed space (the warm-up).
    Random(&'a mut Rng),
    /// The policy's Gaussian with this (K x du) standard-normal noise, squashed.
    Explore(&'a [f32]),
    /// The squashed mean.
    Deterministic,
}

/// The env's action bounds (plain vectors: the actors share them across threads).
#[derive(Clone, Debug)]
pub struct ActionBounds {
    low: Vec<f32>,
    high: Vec<f32>,
}

impl ActionBounds {
    pub fn new(low: &[f32], high: &[f32]) -> Self {
        Self {
            low: low.to_vec(),
            high: high.to_vec(),
        }
    }

    /// The action's dimensions.
    pub fn dims(&self) -> usize {
        self.low.len()
    }

    /// Maps squashed actions (K, du) in [-1, 1] onto the bounds, as the actor's
    /// log-probability assumes (`actor::to_bounds`).
    pub fn to_env(&self, squashed: &Tensor) -> Tensor {
        let bound = |values: &[f32]| Tensor::from_slice(values).to_device(squashed.device());
        to_bounds(squashed, &bound(&self.low), &bound(&self.high))
    }

    /// The inverse of `to_env` for actions in the env's bounds (K x du, row-major), clamped
    /// into [-1, 1]: how the replay stores actions an env executed in place of ours. A
    /// dimension whose bounds are one value maps to 0, the middle.
    pub fn to_squashed(&self, actions: &[f32]) -> Vec<f32> {
        actions
            .chunks_exact(self.dims())
            .flat_map(|row| {
                row.iter()
                    .zip(self.low.iter().zip(&self.high))
                    .map(|(&a, (&low, &high))| {
                        if high > low {
                            (2.0 * (a - low) / (high - low) - 1.0).clamp(-1.0, 1.0)
                        } else {
                            0.0
                        }
                    })
            })
            .collect()
    }
}

/// K envs' actions.
pub struct Acted {
    /// K x du in the env's bounds.
    pub actions: Vec<f32>,
    /// K x du in [-1, 1] (what the replay stores).
    pub squashed: Vec<f32>,
    /// K x state: LSTM (h, c) before this observation (empty without memory).
    pub states_before: Vec<f32>,
}

/// The actions of K envs for their current observations (`batch`), advancing their
/// memory `window` (the memory models).
pub fn act(
    nets: &Networks,
    batch: &Batch,
    window: Option<&mut Window>,
    choice: Choice,
    bounds: &ActionBounds,
) -> Acted {
    tch::no_grad(|| {
        let dims = &nets.dims;
        let k = batch.num_envs(dims.vector as usize, dims.image_bytes()) as i64;
        let device = nets.device();
        let images = nets.images_of(&batch.images, k);
        let vector = Tensor::from_slice(&batch.vector)
            .view([k, dims.vector])
            .to_device(device);
        let states_before = match &window {
            Some(window) => to_vec(&Tensor::cat(&[&window.state.h, &window.state.c], -1)),
            None => vec![],
        };
        let z = nets.step_features(images.as_ref(), &vector, window).z;
        let squashed = match choice {
            Choice::Random(rng) => {
                Tensor::from_slice(&uniforms(rng, (k * dims.action) as usize, -1.0, 1.0))
                    .view([k, dims.action])
                    .to_device(device)
            }
            Choice::Deterministic => nets.actor.deterministic(&z),
            Choice::Explore(noise) => {
                let (mean, log_std) = nets.actor.distribution(&z);
                let eps = Tensor::from_slice(noise)
                    .view([k, dims.action])
                    .to_device(device);
                (mean + log_std.exp() * eps).tanh()
            }
        };
        Acted {
            actions: to_vec(&bounds.to_env(&squashed)),
            squashed: to_vec(&squashed),
            states_before,
        }
    })
}

/// A memory window for `envs` envs, for the memory models (None for the others).
pub fn memory_window(model: &ModelConfig, envs: usize) -> Option<Window> {
    model.kind.memory().then(|| {
        Window::with_sizes(
            envs as i64,
            model.lstm_hidden,
            model.window,
            tch::Device::Cpu,
        )
    })
}

/// The K envs' actions, each env's computed alone (a batch of one, with its own memory
/// window). A batched forward pass rounds differently for different batch sizes (the
/// kernels differ), and an episode of contacts amplifies a last-digit difference, so a
/// deterministic score would otherwise depend on how many envs its worker serves
/// (`vacm eval --envs`, `vacm diagnose` on one env).
pub fn act_each(
    batch: &Batch,
    windows: &mut [Option<Window>],
    mut act: impl FnMut(usize, &Batch, Option<&mut Window>) -> Acted,
) -> Vec<f32> {
    let k = windows.len();
    windows
        .iter_mut()
        .enumerate()
        .flat_map(|(i, window)| act(i, &batch.one_env(i, k), window.as_mut()).actions)
        .collect()
}

/// `acted` with `noise` (as many entries, in the squashed [-1, 1] units) added to its
/// squashed actions, clipped to [-1, 1], and mapped onto the env's bounds again.
pub fn perturbed(acted: Acted, noise: &[f32], bounds: &ActionBounds) -> Acted {
    let squashed: Vec<f32> = acted
        .squashed
        .iter()
        .zip(noise)
        .map(|(u, e)| (u + e).clamp(-1.0, 1.0))
        .collect();
    let du = bounds.dims().max(1);
    let tensor = Tensor::from_slice(&squashed).view([(squashed.len() / du) as i64, du as i64]);
    Acted {
        actions: to_vec(&bounds.to_env(&tensor)),
        squashed,
        states_before: acted.states_before,
    }
}

/// One deterministic episode on each of a worker's K envs, reset with `seeds` (K of them)
/// in `scenario` ("" for the worker's own) with the reset options `options_json` ("" for
/// none): their scores (`episode_score`: the success
/// rate, or the return where the env reports no success). `act(env, observation,
/// window)` picks one env's action (`act_each`), advancing its row of `window` (the
/// memory models).
pub async fn deterministic_episodes(
    client: &mut EnvClient,
    seeds: &[i64],
    scenario: &str,
    options_json: &str,
    window: Option<Window>,
    mut act: impl FnMut(usize, &Batch, Option<&mut Window>) -> Acted,
) -> Result<Vec<f64>> {
    let k = seeds.len();
    let mut windows: Vec<Option<Window>> = (0..k)
        .map(|i| window.as_ref().map(|w| w.repeat(i as i64, 1)))
        .collect();
    let mut batch = client
        .reset_with_options(seeds, scenario, options_json)
        .await?;
    let mut successes: Vec<Vec<f64>> = vec![vec![]; k];
    let mut returns = vec![0.0; k];
    let mut ended = vec![false; k];
    while !ended.iter().all(|&e| e) {
        let actions = act_each(&batch, &mut windows, &mut act);
        let next = client.step(&actions).await?;
        for i in 0..k {
            if ended[i] {
                continue;
            }
            if let Some(s) = next.info("success").filter(|s| !s[i].is_nan()) {
                successes[i].push(s[i]);
            }
            returns[i] += next.rewards[i] as f64;
            ended[i] = next.terminated[i] || next.truncated[i];
        }
        batch = next;
    }
    Ok(successes
        .iter()
        .zip(returns)
        .map(|(s, episode_return)| {
            let success = if s.is_empty() {
                f64::NAN
            } else {
                s.iter().sum::<f64>() / s.len() as f64
            };
            episode_score(success, episode_return)
        })
        .collect())
}

/// An episode's score: its mean success rate (eqs. 6-8), or its return where the env
/// reports no success (`success` NaN; an env such as Pendulum).
pub fn episode_score(success: f64, episode_return: f64) -> f64 {
    if success.is_nan() {
        episode_return
    } else {
        success
    }
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to(tch::Device::Cpu).to_kind(Kind::Float).flatten(0, -1))
        .expect("f32 tensor")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::networks::VALVE;
    use crate::config::{Config, ModelKind};
    use crate::rng::{normals, stream, Purpose};

    fn batch(k: usize) -> Batch {
        Batch {
            images: vec![100; k * VALVE.image_bytes()],
            vector: vec![0.1; k * VALVE.vector as usize],
            ..Default::default()
        }
    }

    #[test]
    fn actions_lie_in_the_env_bounds_and_match_their_squashed_form() {
        let mut config = Config::default();
        config.model.kind = ModelKind::Vacm;
        let nets = Networks::new(&config, &VALVE, tch::Device::Cpu);
        let mut window = Window::new(3, nets.memory.as_ref().unwrap(), tch::Device::Cpu);
        let bounds = ActionBounds::new(&[0.0; 6], &[2.0; 6]);
        let mut rng = stream(0, Purpose::Acting, 0);
        let noise = normals(&mut rng, 18);
        for choice in [
            Choice::Random(&mut stream(1, Purpose::Acting, 0)),
            Choice::Explore(&noise),
            Choice::Deterministic,
        ] {
            let acted = act(&nets, &batch(3), Some(&mut window), choice, &bounds);
            assert_eq!(acted.actions.len(), 18);
            assert_eq!(
                acted.states_before.len(),
                3 * 2 * config.model.lstm_hidden as usize
            );
            for (a, u) in acted.actions.iter().zip(&acted.squashed) {
                assert!((-1.0..=1.0).contains(u));
                assert!((a - (u + 1.0)).abs() < 1e-6, "{a} from {u}");
            }
        }
        // The window moved on: the LSTM state before the second step is not zero.
        let acted = act(
            &nets,
            &batch(3),
            Some(&mut window),
            Choice::Deterministic,
            &bounds,
        );
        assert!(acted.states_before.iter().any(|&s| s != 0.0));
    }

    #[test]
    fn executed_actions_map_back_into_the_squashed_space() {
        let bounds = ActionBounds::new(&[0.0, -2.0], &[1.0, 2.0]);
        // Three envs' rows: the bounds' ends, their middles, values outside them (clamped).
        let squashed = bounds.to_squashed(&[0.0, 2.0, 0.5, 0.0, 1.5, -3.0]);
        assert_eq!(squashed, [-1.0, 1.0, 0.0, 0.0, 1.0, -1.0]);
        let fixed = ActionBounds::new(&[0.5], &[0.5]);
        assert_eq!(fixed.to_squashed(&[0.5, 0.7]), [0.0, 0.0]);
        // The inverse of `to_env` inside the bounds.
        let u = [0.3f32, -0.7];
        let env = to_vec(&bounds.to_env(&Tensor::from_slice(&u).view([1, 2])));
        for (back, u) in bounds.to_squashed(&env).iter().zip(u) {
            assert!((back - u).abs() < 1e-6, "{back} from {u}");
        }
    }

    #[test]
    fn each_env_acts_as_it_would_alone() {
        let mut config = Config::default();
        config.model.kind = ModelKind::Vacm;
        let nets = Networks::new(&config, &VALVE, tch::Device::Cpu);
        let memory = nets.memory.as_ref().unwrap();
        let bounds = ActionBounds::new(&[0.0; 6], &[2.0; 6]);
        let deterministic = |_: usize, b: &Batch, w: Option<&mut Window>| {
            act(&nets, b, w, Choice::Deterministic, &bounds)
        };
        // Three envs that see different observations.
        let frame = VALVE.image_bytes();
        let j = VALVE.vector as usize;
        let mut three = batch(3);
        for i in 0..3 {
            three.images[i * frame..(i + 1) * frame].fill(40 + 70 * i as u8);
            three.vector[i * j..(i + 1) * j].fill(0.3 * i as f32);
        }
        let window = Window::new(3, memory, tch::Device::Cpu);
        let mut windows: Vec<_> = (0..3).map(|i| Some(window.repeat(i, 1))).collect();
        let mut alone = Window::new(1, memory, tch::Device::Cpu);
        let du = 6;
        // Two steps, so the memory's second step reads the first.
        for _ in 0..2 {
            let together = act_each(&three, &mut windows, deterministic);
            let single = deterministic(1, &three.one_env(1, 3), Some(&mut alone)).actions;
            assert_eq!(together.len(), 3 * du);
            assert_eq!(
                together[du..2 * du],
                single[..],
                "env 1 acts as it would alone"
            );
            assert_ne!(
                together[..du],
                together[du..2 * du],
                "the envs' rows are their own"
            );
        }
    }

    #[test]
    fn perturbed_actions_stay_in_bounds_and_move_by_the_noise() {
        let bounds = ActionBounds::new(&[0.0, -2.0], &[1.0, 2.0]);
        let acted = Acted {
            actions: vec![0.5, 0.0, 1.0, 2.0],
            squashed: vec![0.0, 0.0, 1.0, 1.0],
            states_before: vec![],
        };
        let moved = perturbed(acted, &[0.1, -0.2, 0.5, -0.5], &bounds);
        assert_eq!(moved.squashed, vec![0.1, -0.2, 1.0, 0.5]);
        // [-1, 1] onto [0, 1] and [-2, 2].
        let expected = [0.55, -0.4, 1.0, 1.0];
        for (a, e) in moved.actions.iter().zip(expected) {
            assert!((a - e).abs() < 1e-6, "{a} against {e}");
        }
    }
}
