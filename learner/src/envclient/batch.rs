//! The K envs after a reset or a step, decoded from a StepResult and checked against the
//! worker's spec.

use crate::envclient::codec::{as_f32s, bools, check_tensor, f32s, f64s};
use crate::envclient::spec::WorkerSpec;
use crate::error::{LearnerError, Result};
use crate::proto;

/// The K envs after a reset or a step, decoded.
#[derive(Clone, Debug, Default)]
pub struct Batch {
    /// K x H x W x C bytes (none for an env without an image).
    pub images: Vec<u8>,
    /// K x the vector observation's entries.
    pub vector: Vec<f32>,
    pub rewards: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// Per Spec.info_keys, K values (NaN where absent).
    pub info: Vec<(String, Vec<f64>)>,
    /// The envs whose episode ended (and which were reset in the same step).
    pub finals: Vec<Final>,
    /// (env index, message) of envs that raised.
    pub failures: Vec<(usize, String)>,
    /// K x du in the env's bounds: the actions the envs executed, where an env played
    /// others than it was sent (StepResult.executed_actions); None when all played theirs.
    pub executed: Option<Vec<f32>>,
}

/// An ended episode's last observation, and the info of the reset that followed it.
#[derive(Clone, Debug, Default)]
pub struct Final {
    pub env: usize,
    pub image: Vec<u8>,
    pub vector: Vec<f32>,
    /// Per Spec.info_keys, the value the reset reported (NaN where absent; empty from a
    /// server that sends none).
    pub reset_info: Vec<(String, f64)>,
}

impl Final {
    pub fn reset_info(&self, key: &str) -> Option<f64> {
        self.reset_info
            .iter()
            .find(|(k, _)| k == key)
            .map(|&(_, v)| v)
    }
}

impl Batch {
    /// The last observation of env `env`'s ended episode, if it ended.
    pub fn final_of(&self, env: usize) -> Option<&Final> {
        self.finals.iter().find(|f| f.env == env)
    }
    /// The envs this batch holds observations of, for `vector` entries and `image_bytes`
    /// a frame (at least one of them non-zero).
    pub fn num_envs(&self, vector: usize, image_bytes: usize) -> usize {
        self.vector
            .len()
            .checked_div(vector)
            .unwrap_or_else(|| self.images.len() / image_bytes.max(1))
    }

    /// Env `env`'s observation alone, as a batch of one (of `envs`): images and vector,
    /// nothing else.
    pub fn one_env(&self, env: usize, envs: usize) -> Batch {
        let slice = |len: usize| {
            let each = len / envs.max(1);
            env * each..(env + 1) * each
        };
        Batch {
            images: self.images[slice(self.images.len())].to_vec(),
            vector: self.vector[slice(self.vector.len())].to_vec(),
            ..Default::default()
        }
    }

    pub fn info(&self, key: &str) -> Option<&[f64]> {
        self.info
            .iter()
            .find(|(k, _)| k == key)
            .map(|(_, v)| v.as_slice())
    }

    pub(super) fn from_proto(result: proto::StepResult, spec: &WorkerSpec) -> Result<Self> {
        let k = spec.num_envs;
        let (images, vector) = observation_of(&result.observation, spec, k, "observation")?;
        let mut batch = Batch {
            images,
            vector,
            ..Default::default()
        };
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
            let (image, vector) =
                observation_of(&final_obs.observation, spec, 1, "final observation")?;
            let mut reset_info = Vec::with_capacity(final_obs.reset_info.len());
            for entry in &final_obs.reset_info {
                let t = entry.tensor.as_ref().ok_or_else(|| missing(&entry.name))?;
                let values = f64s(t, &entry.name)?;
                let value = *values.first().ok_or_else(|| missing(&entry.name))?;
                reset_info.push((entry.name.clone(), value));
            }
            batch.finals.push(Final {
                env: final_obs.env_index as usize,
                image,
                vector,
                reset_info,
            });
        }
        if let Some(t) = &result.executed_actions {
            let executed = f32s(t, "executed_actions")?;
            if executed.len() != k * spec.action_dim {
                return Err(LearnerError::Protocol(format!(
                    "executed_actions has {} values, expected {k} envs x {} action dimensions",
                    executed.len(),
                    spec.action_dim
                )));
            }
            batch.executed = Some(executed);
        }
        batch.failures = result
            .failures
            .into_iter()
            .map(|f| (f.env_index as usize, f.message))
            .collect();
        Ok(batch)
    }
}

/// The image bytes and the vector of `n` envs' observation `entries`, read as `spec` says
/// (the image entry's bytes; the vector entries flattened in the spec's order).
fn observation_of(
    entries: &[proto::NamedTensor],
    spec: &WorkerSpec,
    n: usize,
    what: &str,
) -> Result<(Vec<u8>, Vec<f32>)> {
    let tensor = |name: &str| {
        entries
            .iter()
            .find(|e| e.name == name)
            .and_then(|e| e.tensor.as_ref())
            .ok_or_else(|| missing(&format!("{what} entry {name:?}")))
    };
    let images = match &spec.image {
        Some((name, _)) => {
            let t = tensor(name)?;
            check_tensor(t, proto::DType::DtypeUint8, name)?;
            t.data.clone()
        }
        None => vec![],
    };
    let parts = spec
        .vector_entries
        .iter()
        .map(|entry| {
            let values = as_f32s(tensor(&entry.name)?, entry.dtype, &entry.name)?;
            if values.len() != n * entry.size {
                return Err(LearnerError::Protocol(format!(
                    "{what} entry {:?}: {} values do not fit {n} envs of {}",
                    entry.name,
                    values.len(),
                    entry.size
                )));
            }
            Ok(values)
        })
        .collect::<Result<Vec<_>>>()?;
    if images.len() != n * spec.image_bytes() {
        return Err(LearnerError::Protocol(format!(
            "{what}: image of {} bytes does not fit {n} envs",
            images.len()
        )));
    }
    // Env by env: each env's entries side by side, in the spec's order.
    let mut vector = Vec::with_capacity(n * spec.vector());
    for env in 0..n {
        for (part, entry) in parts.iter().zip(&spec.vector_entries) {
            vector.extend_from_slice(&part[env * entry.size..(env + 1) * entry.size]);
        }
    }
    Ok((images, vector))
}

pub(super) fn missing(what: &str) -> LearnerError {
    LearnerError::Protocol(format!("response lacks {what}"))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envclient::codec::f32_tensor;

    fn entry(name: &str, tensor: proto::Tensor) -> proto::NamedTensor {
        proto::NamedTensor {
            name: name.into(),
            tensor: Some(tensor),
        }
    }

    #[test]
    fn a_result_that_does_not_fit_k_envs_is_refused() {
        let spec = WorkerSpec::for_tests(2, Some([2, 2, 3]), 1);
        let image = proto::Tensor {
            dtype: proto::DType::DtypeUint8 as i32,
            shape: vec![1, 2, 2, 3],
            data: vec![0; 12],
        };
        let result = proto::StepResult {
            observation: vec![
                entry("image", image),
                entry("joints", f32_tensor(&[0.0, 0.0], &[2, 1])),
            ],
            ..Default::default()
        };
        let error = Batch::from_proto(result, &spec).unwrap_err().to_string();
        assert!(error.contains("does not fit 2 envs"), "{error}");
    }

    #[test]
    fn vector_entries_are_concatenated_env_by_env_in_spec_order() {
        let mut spec = WorkerSpec::for_tests(2, None, 2);
        spec.vector_entries
            .push(crate::envclient::spec::VectorEntry {
                name: "velocity".into(),
                dtype: proto::DType::DtypeFloat64,
                size: 1,
            });
        let velocity = proto::Tensor {
            dtype: proto::DType::DtypeFloat64 as i32,
            shape: vec![2, 1],
            data: [10.0f64, 20.0]
                .iter()
                .flat_map(|v| v.to_le_bytes())
                .collect(),
        };
        let result = proto::StepResult {
            // The response's order need not be the spec's: entries are found by name.
            observation: vec![
                entry("velocity", velocity),
                entry("joints", f32_tensor(&[1.0, 2.0, 3.0, 4.0], &[2, 2])),
            ],
            reward: Some(f32_tensor(&[0.0, 0.0], &[2])),
            terminated: Some(bool_tensor(&[false, false])),
            truncated: Some(bool_tensor(&[false, false])),
            ..Default::default()
        };
        let batch = Batch::from_proto(result, &spec).unwrap();
        assert_eq!(batch.vector, [1.0, 2.0, 10.0, 3.0, 4.0, 20.0]);
        assert!(batch.images.is_empty());
        let lacking = proto::StepResult {
            observation: vec![entry("joints", f32_tensor(&[1.0; 4], &[2, 2]))],
            ..Default::default()
        };
        let error = Batch::from_proto(lacking, &spec).unwrap_err().to_string();
        assert!(error.contains("\"velocity\""), "{error}");
    }

    fn bool_tensor(values: &[bool]) -> proto::Tensor {
        proto::Tensor {
            dtype: proto::DType::DtypeBool as i32,
            shape: vec![values.len() as i64],
            data: values.iter().map(|&v| v as u8).collect(),
        }
    }
}
