//! What a worker hosts: its Spec, decoded and checked once at connection.

use crate::envclient::codec::f32s;
use crate::error::{LearnerError, Result};
use crate::proto;

/// What a worker hosts, decoded from its Spec.
#[derive(Clone, Debug)]
pub struct WorkerSpec {
    pub env_id: String,
    pub num_envs: usize,
    /// (height, width, channels) of the "image" observation.
    pub image_shape: [usize; 3],
    pub joints: usize,
    pub action_dim: usize,
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
    /// The scenarios a reset may ask for.
    pub scenarios: Vec<String>,
    pub info_keys: Vec<String>,
}

impl WorkerSpec {
    pub(super) fn from_proto(spec: proto::Spec, address: &str) -> Result<Self> {
        let bad = |message: String| LearnerError::Worker {
            address: address.into(),
            message,
        };
        let entry = |name: &str| {
            spec.observation
                .iter()
                .find(|o| o.name == name)
                .and_then(|o| o.space.clone())
                .ok_or_else(|| bad(format!("observation has no {name:?} entry")))
        };
        let image = entry("image")?;
        let joints = entry("joints")?;
        if image.shape.len() != 3 || image.dtype != proto::DType::DtypeUint8 as i32 {
            return Err(bad(format!(
                "image must be (H, W, C) uint8, got {:?}",
                image.shape
            )));
        }
        let action = spec
            .action
            .ok_or_else(|| bad("spec has no action space".into()))?;
        if action.shape.len() != 1 || action.dtype != proto::DType::DtypeFloat32 as i32 {
            return Err(bad(format!(
                "action must be a float32 vector, got {:?}",
                action.shape
            )));
        }
        let low = f32s(
            action
                .low
                .as_ref()
                .ok_or_else(|| bad("no action low".into()))?,
            "low",
        )?;
        let high = f32s(
            action
                .high
                .as_ref()
                .ok_or_else(|| bad("no action high".into()))?,
            "high",
        )?;
        Ok(Self {
            env_id: spec.env_id,
            num_envs: spec.num_envs as usize,
            image_shape: [
                image.shape[0] as usize,
                image.shape[1] as usize,
                image.shape[2] as usize,
            ],
            joints: joints.shape.iter().product::<i64>() as usize,
            action_dim: action.shape[0] as usize,
            action_low: low,
            action_high: high,
            scenarios: spec.scenarios,
            info_keys: spec.info_keys,
        })
    }

    /// An error naming the first of `scenarios` this worker does not offer, and what it
    /// offers.
    pub fn check_scenarios<'a>(
        &self,
        scenarios: impl IntoIterator<Item = &'a String>,
    ) -> Result<()> {
        match scenarios.into_iter().find(|s| !self.scenarios.contains(s)) {
            Some(scenario) => Err(LearnerError::Config(format!(
                "unknown scenario {scenario:?}; {} offers {:?}",
                self.env_id, self.scenarios
            ))),
            None => Ok(()),
        }
    }
}
