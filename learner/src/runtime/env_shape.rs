//! What the learner takes from a worker's spec: the networks' sizes, and the privileged
//! state the asymmetric critic reads, which the env declares (`Spec.critic_info_keys`).

use crate::algo::networks::Dims;
use crate::config::Config;
use crate::envclient::batch::Final;
use crate::envclient::{Batch, WorkerSpec};
use crate::error::{LearnerError, Result};

/// The learner's sizes from a worker's spec, and the info keys of the privileged state the
/// asymmetric critic reads (none with `sac.asymmetric_critic` off, or when the env declares
/// none). An error when the model needs an image the env does not give.
pub fn dims_of(spec: &WorkerSpec, config: &Config) -> Result<(Dims, Vec<String>)> {
    if spec.image.is_none() && config.model.kind.spatial_attention() {
        return Err(LearnerError::Config(format!(
            "model {:?} attends over an image, and {} observes none (its entries: {:?}); \
             the sac and cognition models train on vectors",
            config.model.kind,
            spec.env_id,
            spec.vector_entries
                .iter()
                .map(|e| e.name.as_str())
                .collect::<Vec<_>>()
        )));
    }
    let privileged = if config.sac.asymmetric_critic {
        spec.critic_info_keys.clone()
    } else {
        vec![]
    };
    let dims = Dims {
        image: spec.image_shape().map(|shape| shape.map(|d| d as i64)),
        vector: spec.vector() as i64,
        action: spec.action_dim as i64,
        privileged: privileged.len() as i64,
    };
    Ok((dims, privileged))
}

/// A privileged entry as the critic reads it: 0 for an absent or NaN value.
fn entry(value: Option<f64>) -> f32 {
    match value {
        Some(v) if !v.is_nan() => v as f32,
        _ => 0.0,
    }
}

/// Env `env`'s privileged state in `batch` (0 for an absent or NaN value).
pub fn privileged_of(batch: &Batch, keys: &[String], env: usize) -> Vec<f32> {
    keys.iter()
        .map(|key| entry(batch.info(key).map(|v| v[env])))
        .collect()
}

/// The privileged state the reset after an ended episode reported (the next episode's
/// first), or none from a server that sends no reset info.
pub fn reset_privileged_of(last: &Final, keys: &[String]) -> Option<Vec<f32>> {
    if last.reset_info.is_empty() {
        return None;
    }
    Some(keys.iter().map(|key| entry(last.reset_info(key))).collect())
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::config::ModelKind;

    #[test]
    fn privileged_state_is_what_the_env_declares() {
        let mut spec = WorkerSpec::for_tests(2, None, 3);
        spec.info_keys = vec!["angle".into(), "success".into()];
        spec.critic_info_keys = vec!["angle".into()];
        let mut config = Config::default();
        config.model.kind = ModelKind::Sac;
        let (dims, keys) = dims_of(&spec, &config).unwrap();
        assert_eq!((dims.image, dims.vector, dims.privileged), (None, 3, 1));
        let batch = Batch {
            info: vec![("angle".into(), vec![0.25, f64::NAN])],
            ..Default::default()
        };
        assert_eq!(privileged_of(&batch, &keys, 0), [0.25]);
        assert_eq!(privileged_of(&batch, &keys, 1), [0.0]); // NaN -> 0
        config.sac.asymmetric_critic = false;
        assert_eq!(dims_of(&spec, &config).unwrap().0.privileged, 0);
    }

    #[test]
    fn the_learner_names_no_env_s_info_keys() {
        // The privileged state and its features are the env's to declare: no source file
        // spells the valve env's info keys as a string (documentation may name them).
        let keys = ["valve", "target"].map(|k| format!("\"{k}_angle\""));
        let error = format!("\"{}\"", ["target", "error"].join("_"));
        let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("src");
        let mut stack = vec![root];
        while let Some(dir) = stack.pop() {
            for entry in std::fs::read_dir(dir).unwrap() {
                let path = entry.unwrap().path();
                if path.is_dir() {
                    stack.push(path);
                } else if path.extension().is_some_and(|e| e == "rs") {
                    let text = std::fs::read_to_string(&path).unwrap();
                    for key in keys.iter().chain([&error]) {
                        assert!(
                            !text.contains(key.as_str()),
                            "{} names {key}",
                            path.display()
                        );
                    }
                }
            }
        }
    }

    #[test]
    fn a_model_with_spatial_attention_needs_an_image() {
        let spec = WorkerSpec::for_tests(1, None, 3);
        for kind in [ModelKind::Vision, ModelKind::Vacm] {
            let mut config = Config::default();
            config.model.kind = kind;
            let error = dims_of(&spec, &config).unwrap_err().to_string();
            assert!(error.contains("observes none"), "{error}");
        }
        let mut config = Config::default();
        config.model.kind = ModelKind::Cognition;
        assert!(dims_of(&spec, &config).is_ok());
    }
}
