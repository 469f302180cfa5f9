//! What the learner takes from a worker's spec: the networks' sizes, and the privileged
//! entries the asymmetric critic reads from the env's info scalars.

use crate::algo::networks::Dims;
use crate::config::Config;
use crate::envclient::{Batch, WorkerSpec};

/// The learner's sizes from a worker's spec, and the privileged entries the asymmetric
/// critic reads (none with `sac.asymmetric_critic` off).
pub fn dims_of(spec: &WorkerSpec, config: &Config) -> (Dims, Vec<(String, Feature)>) {
    let privileged = if config.sac.asymmetric_critic {
        privileged_keys(&spec.info_keys)
    } else {
        vec![]
    };
    let dims = Dims {
        image: spec.image_shape.map(|d| d as i64),
        joints: spec.joints as i64,
        action: spec.action_dim as i64,
        privileged: privileged.len() as i64,
    };
    (dims, privileged)
}

/// How a privileged entry is derived from an info scalar.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Feature {
    Raw,
    Cos,
    Sin,
    /// cos(3 x) and sin(3 x).
    Cos3,
    Sin3,
}

/// Privileged entries derived from the env's info scalars, for the asymmetric critic.
pub fn privileged_keys(info_keys: &[String]) -> Vec<(String, Feature)> {
    let has = |key: &str| info_keys.iter().any(|k| k == key);
    let mut out = vec![];
    if has("target_error") {
        out.push(("target_error".into(), Feature::Raw));
    }
    for key in ["valve_angle", "target_angle"] {
        if has(key) {
            out.push((key.into(), Feature::Cos));
            out.push((key.into(), Feature::Sin));
        }
    }
    if has("valve_angle") {
        // The 3-spoke valve looks the same every 2 pi / 3: what an image can tell.
        out.push(("valve_angle".into(), Feature::Cos3));
        out.push(("valve_angle".into(), Feature::Sin3));
    }
    out
}

/// Env `env`'s privileged entries in `batch` (0 for an absent or NaN value).
pub fn privileged_of(batch: &Batch, keys: &[(String, Feature)], env: usize) -> Vec<f32> {
    keys.iter()
        .map(|(key, feature)| {
            let value = batch.info(key).map_or(0.0, |v| v[env]);
            let value = if value.is_nan() { 0.0 } else { value };
            (match feature {
                Feature::Raw => value,
                Feature::Cos => value.cos(),
                Feature::Sin => value.sin(),
                Feature::Cos3 => (3.0 * value).cos(),
                Feature::Sin3 => (3.0 * value).sin(),
            }) as f32
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn privileged_entries_follow_the_info_keys() {
        let keys = privileged_keys(&["valve_angle".into(), "success".into()]);
        assert_eq!(keys.len(), 4);
        let batch = Batch {
            info: vec![(
                "valve_angle".into(),
                vec![std::f64::consts::PI / 3.0, f64::NAN],
            )],
            ..Default::default()
        };
        let first = privileged_of(&batch, &keys, 0);
        assert!((first[0] - 0.5).abs() < 1e-6); // cos(pi/3)
        assert!((first[2] + 1.0).abs() < 1e-6); // cos(3 pi/3)
        assert_eq!(privileged_of(&batch, &keys, 1), [1.0, 0.0, 1.0, 0.0]); // NaN -> 0
    }
}
