//! The K envs after a reset or a step, decoded from a StepResult and checked against the
//! worker's spec.

use crate::envclient::codec::{bools, check_tensor, f32s, f64s};
use crate::envclient::spec::WorkerSpec;
use crate::error::{LearnerError, Result};
use crate::proto;

/// The K envs after a reset or a step, decoded.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// K x H x W x C bytes.
    pub images: Vec<u8>,
    /// K x joints.
    pub joints: Vec<f32>,
    pub rewards: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// Per Spec.info_keys, K values (NaN where absent).
    pub info: Vec<(String, Vec<f64>)>,
    /// (env index, image bytes, joints) of envs whose episode ended.
    pub finals: Vec<(usize, Vec<u8>, Vec<f32>)>,
    /// (env index, message) of envs that raised.
    pub failures: Vec<(usize, String)>,
}

impl Batch {
    pub fn info(&self, key: &str) -> Option<&[f64]> {
        self.info
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_slice())
    }

    pub(super) fn from_proto(result: proto::StepResult, spec: &WorkerSpec) -> Result<Self> {
        let mut batch = Batch::default();
        let k = spec.num_envs;
        for entry in &result.observation {
            let t = entry.tensor.as_ref().ok_or_else(|| missing(&entry.name))?;
            match entry.name.as_str() {
                "image" => {
                    check_tensor(t, proto::DType::DtypeUint8, "image")?;
                    batch.images = t.data.clone();
                }
                "joints" => batch.joints = f32s(t, "joints")?,
                _ => {}
            }
        }
        let frame = spec.image_shape.iter().product::<usize>();
        if batch.images.len() != k * frame || batch.joints.len() != k * spec.joints {
            return Err(LearnerError::Protocol(format!(
                "observation sizes {} and {} do not fit {k} envs",
                batch.images.len(),
                batch.joints.len()
            )));
        }
        batch.rewards = f32s(
            result.reward.as_ref().ok_or_else(|| missing("reward"))?,
            "reward",
        )?;
        batch.terminated = bools(
            result
                .terminated
                .as_ref()
                .ok_or_else(|| missing("terminated"))?,
            "terminated",
        )?;
        batch.truncated = bools(
            result
                .truncated
                .as_ref()
                .ok_or_else(|| missing("truncated"))?,
            "truncated",
        )?;
        for entry in &result.info {
            let t = entry.tensor.as_ref().ok_or_else(|| missing(&entry.name))?;
            batch.info.push((entry.name.clone(), f64s(t, &entry.name)?));
        }
        for final_obs in result.final_observations {
            let mut image = vec![];
            let mut joints = vec![];
            for entry in final_obs.observation {
                let t = entry.tensor.ok_or_else(|| missing("final observation"))?;
                match entry.name.as_str() {
                    "image" => image = t.data,
                    "joints" => joints = f32s(&t, "final joints")?,
                    _ => {}
                }
            }
            batch
                .finals
                .push((final_obs.env_index as usize, image, joints));
        }
        batch.failures = result
            .failures
            .into_iter()
            .map(|f| (f.env_index as usize, f.message))
            .collect();
        Ok(batch)
    }
}

pub(super) fn missing(what: &str) -> LearnerError {
    LearnerError::Protocol(format!("response lacks {what}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envclient::codec::f32_tensor;

    #[test]
    fn a_result_that_does_not_fit_k_envs_is_refused() {
        let spec = WorkerSpec {
            env_id: "test".into(),
            num_envs: 2,
            image_shape: [2, 2, 3],
            joints: 1,
            action_dim: 1,
            action_low: vec![0.0],
            action_high: vec![1.0],
            scenarios: vec![],
            info_keys: vec![],
        };
        let entry = |name: &str, tensor: proto::Tensor| proto::NamedTensor {
            name: name.into(),
            tensor: Some(tensor),
        };
        let image = proto::Tensor {
            dtype: proto::DType::DtypeUint8 as i32,
            shape: vec![1, 2, 2, 3],
            data: vec![0; 12],
        };
        let result = proto::StepResult {
            observation: vec![
                entry("image", image),
                entry("joints", f32_tensor(&[0.0], &[1, 1])),
            ],
            ..Default::default()
        };
        let error = Batch::from_proto(result, &spec).unwrap_err().to_string();
        assert!(error.contains("do not fit 2 envs"), "{error}");
    }
}
