//! What a worker hosts: its Spec, decoded and checked once at connection.

use crate::envclient::codec::f32s;
use crate::error::{LearnerError, Result};
use crate::proto;

/// One non-image observation entry: flattened, it is part of the vector observation.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct VectorEntry {
    pub name: String,
    pub dtype: proto::DType,
    /// Elements (the product of its shape).
    pub size: usize,
}

/// What a worker hosts, decoded from its Spec.
///
/// The learner reads an observation as an image and a vector: the image is the one uint8
/// entry of rank 3 (H, W, C), if there is one; the vector is every other entry flattened to
/// float32 and concatenated in the spec's order, whatever their names (the valve env's
/// `joints`; a plain Box's one entry named ""). Either may be absent, not both.
#[derive(Clone, Debug)]
pub struct WorkerSpec {
    pub env_id: String,
    pub num_envs: usize,
    /// The image entry's name and (height, width, channels).
    pub image: Option<(String, [usize; 3])>,
    /// The vector's entries, in the spec's order.
    pub vector_entries: Vec<VectorEntry>,
    pub action_dim: usize,
    pub action_low: Vec<f32>,
    pub action_high: Vec<f32>,
    /// The scenarios a reset may ask for.
    pub scenarios: Vec<String>,
    pub info_keys: Vec<String>,
    /// The info scalars that form the env's privileged state, in the critic's order.
    pub critic_info_keys: Vec<String>,
    /// The reset options the env asks training resets to carry (`run.train_reset_options`).
    pub training_reset_options: serde_json::Map<String, serde_json::Value>,
}

impl WorkerSpec {
    pub(super) fn from_proto(spec: proto::Spec, address: &str) -> Result<Self> {
        let bad = |message: String| LearnerError::Worker {
            address: address.into(),
            message,
        };
        let mut image = None;
        let mut vector_entries = vec![];
        for entry in &spec.observation {
            let space = entry
                .space
                .as_ref()
                .ok_or_else(|| bad(format!("observation entry {:?} has no space", entry.name)))?;
            let dtype = proto::DType::try_from(space.dtype)
                .ok()
                .filter(|d| *d != proto::DType::DtypeUnspecified)
                .ok_or_else(|| {
                    bad(format!(
                        "observation entry {:?} has no known dtype",
                        entry.name
                    ))
                })?;
            if dtype == proto::DType::DtypeUint8 && space.shape.len() == 3 {
                if let Some((first, _)) = &image {
                    return Err(bad(format!(
                        "the learner reads one image; the observation has two, {first:?} and {:?}",
                        entry.name
                    )));
                }
                let shape = [0, 1, 2].map(|i| space.shape[i] as usize);
                if shape.contains(&0) {
                    return Err(bad(format!("image {:?} is empty: {shape:?}", entry.name)));
                }
                image = Some((entry.name.clone(), shape));
            } else {
                vector_entries.push(VectorEntry {
                    name: entry.name.clone(),
                    dtype,
                    size: space.shape.iter().product::<i64>() as usize,
                });
            }
        }
        if image.is_none() && vector_entries.iter().all(|e| e.size == 0) {
            return Err(bad(
                "the observation has no entries the learner can read".into()
            ));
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
        if let Some(key) = spec
            .critic_info_keys
            .iter()
            .find(|k| !spec.info_keys.contains(k))
        {
            return Err(bad(format!(
                "critic info key {key:?} is not among the info keys {:?}",
                spec.info_keys
            )));
        }
        let training_reset_options = match spec.training_reset_options_json.as_str() {
            "" => serde_json::Map::new(),
            text => match serde_json::from_str(text) {
                Ok(serde_json::Value::Object(options)) => options,
                _ => {
                    return Err(bad(format!(
                        "training reset options {text:?} are not a JSON object"
                    )))
                }
            },
        };
        Ok(Self {
            env_id: spec.env_id,
            num_envs: spec.num_envs as usize,
            image,
            vector_entries,
            action_dim: action.shape[0] as usize,
            action_low: low,
            action_high: high,
            scenarios: spec.scenarios,
            info_keys: spec.info_keys,
            critic_info_keys: spec.critic_info_keys,
            training_reset_options,
        })
    }

    /// (height, width, channels) of the image, if there is one.
    pub fn image_shape(&self) -> Option<[usize; 3]> {
        self.image.as_ref().map(|(_, shape)| *shape)
    }

    /// Bytes of one env's image (0 without one).
    pub fn image_bytes(&self) -> usize {
        self.image_shape().map_or(0, |s| s.iter().product())
    }

    /// Whether the env reports a `success` info scalar (else it is scored by return).
    pub fn reports_success(&self) -> bool {
        self.info_keys.iter().any(|k| k == "success")
    }

    /// Entries of one env's vector observation.
    pub fn vector(&self) -> usize {
        self.vector_entries.iter().map(|e| e.size).sum()
    }

    /// A spec of `num_envs` envs with an image and a vector (for tests).
    #[cfg(test)]
    pub fn for_tests(num_envs: usize, image: Option<[usize; 3]>, vector: usize) -> Self {
        Self {
            env_id: "test".into(),
            num_envs,
            image: image.map(|shape| ("image".into(), shape)),
            vector_entries: vec![VectorEntry {
                name: "joints".into(),
                dtype: proto::DType::DtypeFloat32,
                size: vector,
            }],
            action_dim: 1,
            action_low: vec![0.0],
            action_high: vec![1.0],
            scenarios: vec![],
            info_keys: vec![],
            critic_info_keys: vec![],
            training_reset_options: serde_json::Map::new(),
        }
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

#[cfg(test)]
mod tests {
    use super::*;
    use crate::envclient::codec::f32_tensor;

    fn entry(name: &str, dtype: proto::DType, shape: &[i64]) -> proto::NamedBoxSpace {
        proto::NamedBoxSpace {
            name: name.into(),
            space: Some(proto::BoxSpace {
                shape: shape.to_vec(),
                dtype: dtype as i32,
                low: None,
                high: None,
            }),
        }
    }

    fn spec(observation: Vec<proto::NamedBoxSpace>) -> proto::Spec {
        proto::Spec {
            env_id: "test".into(),
            num_envs: 2,
            observation,
            action: Some(proto::BoxSpace {
                shape: vec![1],
                dtype: proto::DType::DtypeFloat32 as i32,
                low: Some(f32_tensor(&[-2.0], &[1])),
                high: Some(f32_tensor(&[2.0], &[1])),
            }),
            ..Default::default()
        }
    }

    #[test]
    fn any_dict_of_boxes_reads_as_one_image_and_a_vector() {
        use proto::DType::*;
        // A plain Box (Pendulum's): one entry named "", a vector of 3.
        let plain = WorkerSpec::from_proto(spec(vec![entry("", DtypeFloat32, &[3])]), "w").unwrap();
        assert_eq!((plain.image.clone(), plain.vector()), (None, 3));
        // A 3-frame stack of RGB (C = 9) and two vectors of other dtypes, in spec order.
        let dict = spec(vec![
            entry("position", DtypeFloat64, &[2, 2]),
            entry("pixels", DtypeUint8, &[84, 84, 9]),
            entry("velocity", DtypeInt32, &[3]),
        ]);
        let dict = WorkerSpec::from_proto(dict, "w").unwrap();
        assert_eq!(dict.image, Some(("pixels".into(), [84, 84, 9])));
        let names: Vec<_> = dict
            .vector_entries
            .iter()
            .map(|e| e.name.as_str())
            .collect();
        assert_eq!((names, dict.vector()), (vec!["position", "velocity"], 7));
    }

    #[test]
    fn unreadable_observations_are_refused_by_name() {
        use proto::DType::*;
        let two = spec(vec![
            entry("left", DtypeUint8, &[8, 8, 3]),
            entry("right", DtypeUint8, &[8, 8, 3]),
        ]);
        let error = WorkerSpec::from_proto(two, "w").unwrap_err().to_string();
        assert!(
            error.contains("\"left\"") && error.contains("\"right\""),
            "{error}"
        );
        let error = WorkerSpec::from_proto(spec(vec![]), "w")
            .unwrap_err()
            .to_string();
        assert!(error.contains("no entries"), "{error}");
        let mut undeclared = spec(vec![entry("", DtypeFloat32, &[3])]);
        undeclared.critic_info_keys = vec!["angle".into()];
        let error = WorkerSpec::from_proto(undeclared, "w")
            .unwrap_err()
            .to_string();
        assert!(error.contains("angle"), "{error}");
        let mut not_an_object = spec(vec![entry("", DtypeFloat32, &[3])]);
        not_an_object.training_reset_options_json = "[1]".into();
        let error = WorkerSpec::from_proto(not_an_object, "w")
            .unwrap_err()
            .to_string();
        assert!(error.contains("training reset options"), "{error}");
    }

    #[test]
    fn declared_training_reset_options_are_read() {
        use proto::DType::*;
        let mut declared = spec(vec![entry("", DtypeFloat32, &[3])]);
        declared.training_reset_options_json = r#"{"scripted_episodes": 1}"#.into();
        let declared = WorkerSpec::from_proto(declared, "w").unwrap();
        assert_eq!(
            serde_json::Value::Object(declared.training_reset_options),
            serde_json::json!({"scripted_episodes": 1})
        );
    }
}
