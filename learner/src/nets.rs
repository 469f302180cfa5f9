//! The four models assembled: encoder (+ spatial attention) -> y_t -> (LSTM + contextual
//! attention) -> features z, read by the actor and the twin critics.
//!
//! Two VarStores: `representation` (encoder, memory, critics: trained through the critic
//! loss, as the encoder of SAC from pixels usually is) and `actor` (trained on detached
//! features). Variable names are paths (`encoder.conv1.weight`, `critic.q1.fc0.bias`, ...).

use tch::nn::{self, VarStore};
use tch::{Device, Kind, Tensor};

use crate::config::{Config, ModelConfig};
use crate::model::critic::TwinCritic;
use crate::model::encoder::{Encoder, EncoderConfig};
use crate::model::memory::{Memory, State, Window};
use crate::model::policy::Actor;
use crate::replay::{Layout, Sampled};

/// Sizes the env dictates.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Dims {
    pub image: [i64; 3],
    pub joints: i64,
    pub action: i64,
    /// Privileged entries the asymmetric critic reads (0: none).
    pub privileged: i64,
}

/// The valve env's sizes in the paper's action mode, with the privileged state the
/// asymmetric critic reads: for benchmarks and tests that need valve-shaped data.
pub const VALVE: Dims = Dims {
    image: [32, 32, 3],
    joints: 9,
    action: 6,
    privileged: 7,
};

impl Dims {
    pub fn image_bytes(&self) -> usize {
        self.image.iter().product::<i64>() as usize
    }
}

pub struct Networks {
    pub representation: VarStore,
    pub actor_store: VarStore,
    pub encoder: Encoder,
    pub memory: Option<Memory>,
    pub critic: TwinCritic,
    pub actor: Actor,
    /// Predicts the privileged state from z (`sac.auxiliary_weight`), when there is any.
    pub auxiliary: Option<nn::Linear>,
    pub dims: Dims,
    pub model: ModelConfig,
}

/// Features of a sampled batch: z for the actor, zc for the critics, at T + 1 positions.
pub struct SequenceFeatures {
    pub z: Tensor,
    pub zc: Tensor,
    /// (B, T + 1, W) contextual attention, for the memory models.
    pub alpha: Option<Tensor>,
    /// (B, T + 1, P) privileged state at the same positions (P > 0 only).
    pub privileged: Option<Tensor>,
}

impl Networks {
    pub fn new(config: &Config, dims: &Dims, device: Device) -> Self {
        let model = &config.model;
        let representation = VarStore::new(device);
        let actor_store = VarStore::new(device);
        let root = representation.root();
        let encoder = Encoder::new(
            &(&root / "encoder"),
            &EncoderConfig {
                image_hw: [dims.image[0], dims.image[1]],
                channels: model.conv_channels,
                feature: model.image_feature,
                spatial_attention: model.kind.spatial_attention(),
            },
        );
        let dy = model.image_feature + dims.joints;
        let memory = model.kind.memory().then(|| {
            Memory::new(
                &(&root / "memory"),
                dy,
                model.lstm_hidden,
                model.window,
                model.attention_hidden,
            )
        });
        let dz = if memory.is_some() {
            2 * model.lstm_hidden
        } else {
            dy
        };
        let critic = TwinCritic::new(
            &(&root / "critic"),
            dz + dims.privileged,
            dims.action,
            model.hidden,
            model.hidden_layers,
        );
        let auxiliary = (config.sac.auxiliary_weight > 0.0 && dims.privileged > 0)
            .then(|| nn::linear(&root / "auxiliary", dz, dims.privileged, Default::default()));
        let actor = Actor::new(
            &(actor_store.root() / "actor"),
            dz,
            model.hidden,
            model.hidden_layers,
            dims.action,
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
            joints: self.dims.joints as usize,
            privileged: self.dims.privileged as usize,
            state: self.state_size(),
            action: self.dims.action as usize,
        }
    }

    /// y = [image feature, joints] for (N, H, W, C) images and (N, J) joints.
    pub fn observation_features(
        &self,
        images: &Tensor,
        joints: &Tensor,
    ) -> (Tensor, Option<Tensor>) {
        let encoded = self.encoder.forward(images);
        (
            Tensor::cat(&[encoded.features, joints.shallow_clone()], -1),
            encoded.mask,
        )
    }

    /// Features of a sampled batch: each frame encoded once.
    pub fn sequence_features(&self, batch: &Sampled) -> SequenceFeatures {
        let device = self.device();
        let (b, l, t) = (
            batch.sequences as i64,
            batch.length as i64,
            batch.steps as i64,
        );
        let [h, w, c] = self.dims.image;
        let images = Tensor::from_slice(&batch.images)
            .view([b * l, h, w, c])
            .to_device(device);
        let joints = Tensor::from_slice(&batch.joints)
            .view([b * l, self.dims.joints])
            .to_device(device);
        let (y, _) = self.observation_features(&images, &joints);
        let y = y.view([b, l, -1]);
        let (z, alpha) = match &self.memory {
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
        let zc = match &privileged {
            Some(privileged) => Tensor::cat(&[z.shallow_clone(), privileged.shallow_clone()], -1),
            None => z.shallow_clone(),
        };
        SequenceFeatures {
            z,
            zc,
            alpha,
            privileged,
        }
    }

    /// Acting: z for K envs' current observations, advancing their memory window.
    pub fn step_features(
        &self,
        images: &Tensor,
        joints: &Tensor,
        window: Option<&mut Window>,
    ) -> Tensor {
        let (y, _) = self.observation_features(images, joints);
        match (&self.memory, window) {
            (Some(memory), Some(window)) => window.advance(memory, &y),
            (None, _) => y,
            (Some(_), None) => panic!("a memory model acts with a window"),
        }
    }

    /// Copies another instance's weights (the learner's into an actor's).
    pub fn copy_from(&mut self, other: &Networks) -> Result<(), tch::TchError> {
        self.representation.copy(&other.representation)?;
        self.actor_store.copy(&other.actor_store)
    }

    /// Copies saved tensors into every variable, looking each up as `{prefix}{path}`; a
    /// missing key or a different shape is an error naming the tensor.
    pub fn load_variables(
        &self,
        saved: &std::collections::HashMap<String, Tensor>,
        prefix: &str,
    ) -> Result<(), String> {
        tch::no_grad(|| {
            for (name, mut t) in self.named_variables() {
                let key = format!("{prefix}{name}");
                let s = saved.get(&key).ok_or(format!("{key} missing"))?;
                if s.size() != t.size() {
                    return Err(format!(
                        "{key}: shape {:?}, the model has {:?}",
                        s.size(),
                        t.size()
                    ));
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

pub fn bool_tensor(values: &[bool], shape: [i64; 2], device: Device) -> Tensor {
    let bytes: Vec<u8> = values.iter().map(|&v| v as u8).collect();
    Tensor::from_slice(&bytes)
        .view(shape)
        .to_kind(Kind::Bool)
        .to_device(device)
}
