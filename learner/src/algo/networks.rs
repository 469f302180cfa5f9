//! The four models assembled: encoder (+ spatial attention) -> y_t -> (LSTM + contextual
//! attention) -> features z, read by the actor and the twin critics.
//!
//! Two VarStores: `representation` (encoder, memory, critics: trained through the critic
//! loss, as the encoder of SAC from pixels usually is) and `actor` (trained on detached
//! features). Variable names are paths (`encoder.conv1.weight`, `critic.q1.fc0.bias`, ...).

use tch::nn::{self, VarStore};
use tch::{Device, Kind, Tensor};

use crate::algo::model::actor::Actor;
use crate::algo::model::critic::TwinCritic;
use crate::algo::model::encoder::{Encoder, EncoderConfig};
use crate::algo::model::memory::{Memory, State, Window};
use crate::algo::model::Precision;
use crate::algo::replay::{Layout, Sampled};
use crate::config::{Config, ModelConfig};
use crate::error::{LearnerError, Result};

/// Sizes the env dictates.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Dims {
    /// (H, W, C) of the image observation; None for an env that observes none.
    pub image: Option<[i64; 3]>,
    /// Entries of the vector observation (the env's non-image entries, concatenated).
    pub vector: i64,
    pub action: i64,
    /// Privileged entries the asymmetric critic reads (0: none).
    pub privileged: i64,
}

/// The valve env's sizes in the paper's action mode, with the privileged state the
/// asymmetric critic reads: for benchmarks and tests that need valve-shaped data.
pub const VALVE: Dims = Dims {
    image: Some([32, 32, 3]),
    vector: 9,
    action: 6,
    privileged: 7,
};

impl Dims {
    pub fn image_bytes(&self) -> usize {
        self.image
            .map_or(0, |shape| shape.iter().product::<i64>() as usize)
    }
}

pub struct Networks {
    pub representation: VarStore,
    pub actor_store: VarStore,
    /// The CNN (+ spatial attention) over the image; None for an env without one.
    pub encoder: Option<Encoder>,
    pub memory: Option<Memory>,
    pub critic: TwinCritic,
    pub actor: Actor,
    /// Predicts the privileged state from z (`sac.auxiliary_weight`), when there is any.
    pub auxiliary: Option<nn::Linear>,
    pub dims: Dims,
    pub model: ModelConfig,
    /// The matmuls' number format, decided for this machine (`run.precision`).
    pub precision: Precision,
    /// `sac.context_encoder_gradient`.
    context_encoder_gradient: bool,
}

/// Features of a sampled batch at T + 1 positions: z for the actor, [z, privileged] for the
/// critics, and the attention the models computed on the way (kept for inspection).
pub struct SequenceFeatures {
    pub z: Tensor,
    pub critic_input: Tensor,
    /// (B L, 1, h, w) spatial attention mask of every frame (the vision models).
    pub spatial_mask: Option<Tensor>,
    /// (B, T + 1, W) contextual attention weights (the memory models).
    pub context_weights: Option<Tensor>,
    /// (B, T + 1, P) privileged state at the same positions (P > 0 only).
    pub privileged: Option<Tensor>,
}

/// Acting features of K envs' current observations, with the attention behind them.
pub struct StepFeatures {
    /// (K, dz).
    pub z: Tensor,
    /// (K, 1, h, w) spatial attention mask (the vision models).
    pub spatial_mask: Option<Tensor>,
    /// (K, W) contextual attention weights over the window, oldest first (memory models).
    pub context_weights: Option<Tensor>,
}

impl Networks {
    pub fn new(config: &Config, dims: &Dims, device: Device) -> Self {
        let model = &config.model;
        let representation = VarStore::new(device);
        let actor_store = VarStore::new(device);
        let root = representation.root();
        let precision = config.run.precision.resolve(device);
        let encoder = dims.image.map(|[h, w, c]| {
            Encoder::new(
                &(&root / "encoder"),
                &EncoderConfig {
                    image_hw: [h, w],
                    image_channels: c,
                    channels: model.conv_channels,
                    feature: model.image_feature,
                    spatial_attention: model.kind.spatial_attention(),
                    precision,
                },
            )
        });
        let dy = observation_width(model, dims);
        let memory = model.kind.memory().then(|| {
            Memory::new(
                &(&root / "memory"),
                dy,
                model.lstm_hidden,
                model.window,
                model.attention_hidden,
            )
        });
        let dz = feature_width(model, dims);
        let critic = build_critic(&(&root / "critic"), model, dims, precision);
        let auxiliary = (config.sac.auxiliary_weight > 0.0 && dims.privileged > 0)
            .then(|| nn::linear(&root / "auxiliary", dz, dims.privileged, Default::default()));
        let actor = Actor::new(
            &(actor_store.root() / "actor"),
            dz,
            model.hidden,
            model.hidden_layers,
            dims.action,
            precision,
        );
        Self {
            representation,
            actor_store,
            encoder,
            memory,
            critic,
            actor,
            auxiliary,
            dims: dims.clone(),
            model: model.clone(),
            precision,
            context_encoder_gradient: config.sac.context_encoder_gradient,
        }
    }

    pub fn device(&self) -> Device {
        self.representation.device()
    }

    /// LSTM (h, c) entries stored per frame.
    pub fn state_size(&self) -> usize {
        self.memory.as_ref().map_or(0, |m| 2 * m.hidden as usize)
    }

    /// What the replay stores per frame and transition for these networks.
    pub fn replay_layout(&self) -> Layout {
        Layout {
            image: self.dims.image_bytes(),
            vector: self.dims.vector as usize,
            privileged: self.dims.privileged as usize,
            state: self.state_size(),
            action: self.dims.action as usize,
        }
    }

    /// y = [image feature, vector] for (N, H, W, C) images and (N, J) vectors; the vector
    /// alone for an env without images (`images` is then None).
    pub fn observation_features(
        &self,
        images: Option<&Tensor>,
        vector: &Tensor,
    ) -> (Tensor, Option<Tensor>) {
        match (&self.encoder, images) {
            (Some(encoder), Some(images)) => {
                let encoded = encoder.forward(images);
                (
                    Tensor::cat(&[encoded.features, vector.shallow_clone()], -1),
                    encoded.mask,
                )
            }
            (None, _) => (vector.shallow_clone(), None),
            (Some(_), None) => panic!("networks with an encoder need images"),
        }
    }

    /// (N, H, W, C) uint8 images from N frames' bytes, on the networks' device; None for
    /// an env without images.
    pub fn images_of(&self, bytes: &[u8], n: i64) -> Option<Tensor> {
        self.dims.image.map(|[h, w, c]| {
            Tensor::from_slice(bytes)
                .view([n, h, w, c])
                .to_device(self.device())
        })
    }

    /// Features of a sampled batch: each frame encoded once.
    pub fn sequence_features(&self, batch: &Sampled) -> SequenceFeatures {
        let device = self.device();
        let (b, l, t) = (
            batch.sequences as i64,
            batch.length as i64,
            batch.steps as i64,
        );
        let images = self
            .images_of(&batch.images, b * l)
            .map(|frames| frames.unflatten(0, [b, l]));
        let vector = Tensor::from_slice(&batch.vector)
            .view([b, l, self.dims.vector])
            .to_device(device);
        // The context frames before the trained span (the memory models' window - 1) only
        // build the recurrent state; without `context_encoder_gradient` they are encoded
        // without a gradient (R2D2's burn-in), which skips their share of the encoder's
        // backward pass, the update's largest part. Their LSTM states still carry gradient
        // to the memory's own weights through the attention windows.
        let context = if self.context_encoder_gradient {
            0
        } else {
            l - t - 1
        };
        let encode = |from: i64, frames: i64| {
            // (B, L, ...) -> the frames' (B frames, ...).
            let span = |t: &Tensor| {
                let mut shape = t.size()[1..].to_vec();
                shape[0] = b * frames;
                t.narrow(1, from, frames).reshape(shape.as_slice())
            };
            let (y, mask) =
                self.observation_features(images.as_ref().map(span).as_ref(), &span(&vector));
            (
                y.view([b, frames, -1]),
                mask.map(|m| m.view([b, frames, 1, m.size()[2], m.size()[3]])),
            )
        };
        let (y, spatial_mask) = if context > 0 {
            let (y_context, mask_context) = tch::no_grad(|| encode(0, context));
            let (y_trained, mask_trained) = encode(context, l - context);
            let mask = mask_context
                .zip(mask_trained)
                .map(|(a, b)| Tensor::cat(&[a, b], 1));
            (Tensor::cat(&[y_context, y_trained], 1), mask)
        } else {
            encode(0, l)
        };
        let spatial_mask = spatial_mask.map(|m| m.flatten(0, 1));
        let (z, context_weights) = match &self.memory {
            Some(memory) => {
                let first = bool_tensor(&batch.first, [b, l], device);
                let valid = bool_tensor(&batch.valid, [b, l], device);
                let state = Tensor::from_slice(&batch.initial_state)
                    .view([b, 2 * memory.hidden])
                    .to_device(device);
                let parts = state.chunk(2, -1);
                let initial = State {
                    h: parts[0].shallow_clone(),
                    c: parts[1].shallow_clone(),
                };
                let (z, alpha) = memory.unroll(&y, &first, &valid, &initial, t + 1);
                (z, Some(alpha))
            }
            None => (y.narrow(1, l - t - 1, t + 1), None),
        };
        let privileged = (self.dims.privileged > 0).then(|| {
            Tensor::from_slice(&batch.privileged)
                .view([b, l, self.dims.privileged])
                .to_device(device)
                .narrow(1, l - t - 1, t + 1)
        });
        let critic_input = match &privileged {
            Some(privileged) => Tensor::cat(&[z.shallow_clone(), privileged.shallow_clone()], -1),
            None => z.shallow_clone(),
        };
        SequenceFeatures {
            z,
            critic_input,
            spatial_mask,
            context_weights,
            privileged,
        }
    }

    /// Acting: z for K envs' current observations, advancing their memory window.
    pub fn step_features(
        &self,
        images: Option<&Tensor>,
        vector: &Tensor,
        window: Option<&mut Window>,
    ) -> StepFeatures {
        let (y, spatial_mask) = self.observation_features(images, vector);
        let (z, context_weights) = match (&self.memory, window) {
            (Some(memory), Some(window)) => {
                let (z, weights) = window.advance(memory, &y);
                (z, Some(weights))
            }
            (None, _) => (y, None),
            (Some(_), None) => panic!("a memory model acts with a window"),
        };
        StepFeatures {
            z,
            spatial_mask,
            context_weights,
        }
    }

    /// Copies another instance's weights (the learner's into an actor's).
    pub fn copy_from(&mut self, other: &Networks) -> Result<()> {
        self.representation.copy(&other.representation)?;
        Ok(self.actor_store.copy(&other.actor_store)?)
    }

    /// Copies saved tensors into every variable, looking each up as `{prefix}{path}`; a
    /// missing key or a different shape is an error naming the tensor.
    pub fn load_variables(
        &self,
        saved: &std::collections::HashMap<String, Tensor>,
        prefix: &str,
    ) -> Result<()> {
        tch::no_grad(|| {
            for (name, mut t) in self.named_variables() {
                let key = format!("{prefix}{name}");
                let s = saved
                    .get(&key)
                    .ok_or_else(|| LearnerError::MissingTensor { name: key.clone() })?;
                if s.size() != t.size() {
                    return Err(LearnerError::TensorShape {
                        name: key,
                        saved: s.size(),
                        model: t.size(),
                    });
                }
                t.copy_(s);
            }
            Ok(())
        })
    }

    /// Every variable by its path, both stores.
    pub fn named_variables(&self) -> Vec<(String, Tensor)> {
        let mut all: Vec<(String, Tensor)> = self
            .representation
            .variables()
            .into_iter()
            .chain(self.actor_store.variables())
            .collect();
        all.sort_by(|a, b| a.0.cmp(&b.0));
        all
    }
}

/// dy: the image feature (where there is an image) and the vector.
pub fn observation_width(model: &ModelConfig, dims: &Dims) -> i64 {
    dims.image.map_or(0, |_| model.image_feature) + dims.vector
}

/// dz, what the actor reads: [g, s] (2 x LSTM state) for the memory models, y otherwise.
pub fn feature_width(model: &ModelConfig, dims: &Dims) -> i64 {
    if model.kind.memory() {
        2 * model.lstm_hidden
    } else {
        observation_width(model, dims)
    }
}

/// The twin critic over [z, privileged state] and the action, at `path` (the online
/// networks' and the targets' alike).
pub fn build_critic(
    path: &nn::Path,
    model: &ModelConfig,
    dims: &Dims,
    precision: Precision,
) -> TwinCritic {
    TwinCritic::new(
        path,
        feature_width(model, dims) + dims.privileged,
        dims.action,
        model.hidden,
        model.hidden_layers,
        precision,
    )
}

pub fn bool_tensor(values: &[bool], shape: [i64; 2], device: Device) -> Tensor {
    let bytes: Vec<u8> = values.iter().map(|&v| v as u8).collect();
    Tensor::from_slice(&bytes)
        .view(shape)
        .to_kind(Kind::Bool)
        .to_device(device)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::replay::{Episode, Replay};
    use crate::config::ModelKind;

    fn networks(kind: ModelKind) -> Networks {
        let mut config = Config::default();
        config.model.kind = kind;
        Networks::new(&config, &VALVE, Device::Cpu)
    }

    #[test]
    fn acting_keeps_the_attention_it_computed() {
        let images = Tensor::randint(255, [3, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        let vector = Tensor::randn([3, 9], (Kind::Float, Device::Cpu));
        let vacm = networks(ModelKind::Vacm);
        let mut window = Window::new(3, vacm.memory.as_ref().unwrap(), Device::Cpu);
        let step = tch::no_grad(|| vacm.step_features(Some(&images), &vector, Some(&mut window)));
        assert_eq!(step.z.size(), [3, 2 * vacm.model.lstm_hidden]);
        let mask = step.spatial_mask.expect("VACM has spatial attention");
        assert_eq!(mask.size(), [3, 1, 8, 8]);
        let weights = step.context_weights.expect("VACM has contextual attention");
        assert_eq!(weights.size(), [3, vacm.model.window]);
        // One frame seen: all the weight is on it (the window's newest entry).
        let newest = weights.narrow(1, vacm.model.window - 1, 1);
        assert!((newest - 1.0).abs().max().double_value(&[]) < 1e-6);
        let sac = networks(ModelKind::Sac);
        let step = tch::no_grad(|| sac.step_features(Some(&images), &vector, None));
        assert!(step.spatial_mask.is_none() && step.context_weights.is_none());
        assert_eq!(step.z.size(), [3, feature_width(&sac.model, &VALVE)]);
    }

    #[test]
    fn an_env_without_images_trains_on_its_vector() {
        let dims = Dims {
            image: None,
            vector: 3,
            action: 1,
            privileged: 0,
        };
        for kind in [ModelKind::Sac, ModelKind::Cognition] {
            let mut config = Config::default();
            config.model.kind = kind;
            let nets = Networks::new(&config, &dims, Device::Cpu);
            assert!(nets.encoder.is_none());
            assert!(!nets
                .named_variables()
                .iter()
                .any(|(name, _)| name.starts_with("encoder.")));
            assert_eq!(observation_width(&nets.model, &dims), 3);
            let layout = nets.replay_layout();
            assert_eq!((layout.image, layout.vector), (0, 3));
            let mut rng = crate::rng::stream(1, crate::rng::Purpose::Learner, 0);
            let replay = crate::algo::replay::fixtures::filled_replay(layout, 2, &mut rng);
            let batch = replay.sample(&mut rng, 2, 8, config.prefix() as usize);
            let features = tch::no_grad(|| nets.sequence_features(&batch));
            assert_eq!(features.z.size()[..2], [2, 9], "{kind:?}");
        }
    }

    #[test]
    fn the_critic_reads_the_features_and_the_privileged_state() {
        for kind in [ModelKind::Sac, ModelKind::Cognition] {
            let nets = networks(kind);
            let width = feature_width(&nets.model, &VALVE) + VALVE.privileged;
            let input = nets
                .named_variables()
                .into_iter()
                .find(|(name, _)| name == "critic.q1.fc0.weight")
                .expect("the first critic layer")
                .1;
            assert_eq!(input.size()[1], width + VALVE.action, "{kind:?}");
        }
    }

    #[test]
    fn burn_in_encodes_the_context_without_its_gradient() {
        let mut config = Config::default();
        config.run.precision = Precision::Float32;
        // One set of weights for both (torch's generator is shared with parallel tests).
        let weights = Networks::new(&config, &VALVE, Device::Cpu);
        let mut grads = |context_encoder_gradient: bool| {
            config.sac.context_encoder_gradient = context_encoder_gradient;
            let mut nets = Networks::new(&config, &VALVE, Device::Cpu);
            nets.copy_from(&weights).unwrap();
            let mut rng = crate::rng::stream(4, crate::rng::Purpose::Learner, 0);
            let replay =
                crate::algo::replay::fixtures::filled_replay(nets.replay_layout(), 2, &mut rng);
            let batch = replay.sample(&mut rng, 2, 8, config.prefix() as usize);
            let features = nets.sequence_features(&batch);
            let mask = features.spatial_mask.as_ref().unwrap();
            assert_eq!(mask.size(), [2 * batch.length as i64, 1, 8, 8]);
            features.z.square().sum(Kind::Float).backward();
            let vars = nets.representation.variables();
            let grad = |name: &str| vars[name].grad().copy();
            (
                features.z.detach(),
                mask.detach(),
                grad("encoder.conv1.weight"),
                grad("memory.lstm.weight_ih_l0"),
            )
        };
        let (z_full, mask_full, conv_full, lstm_full) = grads(true);
        let (z_lean, mask_lean, conv_lean, lstm_lean) = grads(false);
        // The same features and masks in the same order: only the backward pass differs.
        assert!(z_full.allclose(&z_lean, 1e-6, 1e-6, false));
        assert!(mask_full.allclose(&mask_lean, 1e-6, 1e-6, false));
        assert!(conv_lean.abs().sum(Kind::Float).double_value(&[]) > 0.0);
        assert!((&conv_full - &conv_lean).abs().max().double_value(&[]) > 1e-6);
        // The memory still learns from the context states, and the same way: its input is
        // the same, whatever the encoder's gradient.
        assert!(lstm_full.allclose(&lstm_lean, 1e-5, 1e-6, false));
    }

    #[test]
    fn valve_replay_of_1e6_fits_in_4_gb() {
        // The layout the learner really builds for VACM on the valve env (the largest: LSTM
        // state per frame), and a real replay of 4 chunks filled to capacity: what it
        // allocates per slot, scaled to 1e6 slots.
        let mut config = Config::default();
        config.model.kind = ModelKind::Vacm;
        let nets = Networks::new(&config, &VALVE, tch::Device::Cpu);
        let layout = nets.replay_layout();
        assert_eq!(layout.state, 2 * config.model.lstm_hidden as usize);
        let capacity = 4 * crate::algo::replay::CHUNK_SLOTS;
        let mut replay = Replay::new(layout, capacity);
        let frames = 81; // a valve episode: 80 steps

        let episode = Episode {
            images: vec![7; frames * layout.image],
            vector: vec![0.5; frames * layout.vector],
            privileged: vec![0.5; frames * layout.privileged],
            states: vec![0.5; frames * layout.state],
            actions: vec![0.5; (frames - 1) * layout.action],
            rewards: vec![1.0; frames - 1],
            terminal: vec![false; frames - 1],
        };
        for _ in 0..capacity / frames {
            replay.push(&episode);
        }
        let per_slot = replay.allocated_bytes() as f64 / capacity as f64;
        let projected = per_slot * 1e6;
        assert!(
            projected <= 4e9,
            "{per_slot:.0} bytes a slot: 1e6 slots would take {:.2} GB",
            projected / 1e9
        );
        // Most of it is the frames themselves.
        assert!(per_slot >= layout.image as f64, "{per_slot}");
    }
}
