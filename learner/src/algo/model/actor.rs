//! The actor: a tanh-squashed Gaussian over the features, mapped to the action bounds.

use tch::nn;
use tch::{Kind, Tensor};

use super::{Mlp, Precision};

pub const LOG_STD_MIN: f64 = -5.0;
pub const LOG_STD_MAX: f64 = 2.0;

#[derive(Debug)]
pub struct Actor {
    net: Mlp,
    pub action_dim: i64,
    precision: Precision,
}

/// An action in the squashed space u = tanh(x) in (-1, 1), with its log-probability.
pub struct Sample {
    pub squashed: Tensor,
    pub log_prob: Tensor,
}

impl Actor {
    pub fn new(
        path: &nn::Path,
        input: i64,
        hidden: i64,
        layers: usize,
        action_dim: i64,
        precision: Precision,
    ) -> Self {
        Self {
            net: Mlp::new(&(path / "net"), input, hidden, layers, 2 * action_dim),
            action_dim,
            precision,
        }
    }

    /// (mean, log_std) of the pre-squash Gaussian.
    pub fn distribution(&self, z: &Tensor) -> (Tensor, Tensor) {
        let out = self.net.forward(z, self.precision);
        let parts = out.chunk(2, -1);
        (
            parts[0].shallow_clone(),
            parts[1].clamp(LOG_STD_MIN, LOG_STD_MAX),
        )
    }

    /// Samples with the reparameterisation trick from noise `eps` (standard normal).
    /// `log_scale` is sum(log((high - low) / 2)): the Jacobian of the map to the bounds.
    pub fn sample_with(&self, z: &Tensor, eps: &Tensor, log_scale: f64) -> Sample {
        let (mean, log_std) = self.distribution(z);
        let x = &mean + log_std.exp() * eps;
        Sample {
            squashed: x.tanh(),
            log_prob: squashed_log_prob(&x, &mean, &log_std, log_scale),
        }
    }

    pub fn sample(&self, z: &Tensor, log_scale: f64) -> Sample {
        let (mean, _) = self.distribution(z);
        self.sample_with(z, &mean.randn_like(), log_scale)
    }

    /// The hidden layers' outputs (inspection only).
    pub fn hidden(&self, z: &Tensor) -> Vec<Tensor> {
        self.net.hidden(z)
    }

    pub fn deterministic(&self, z: &Tensor) -> Tensor {
        self.distribution(z).0.tanh()
    }
}

/// log pi(a) of a = low + (tanh(x) + 1) (high - low) / 2 for x ~ N(mean, std), summed over
/// the action's entries.
pub fn squashed_log_prob(x: &Tensor, mean: &Tensor, log_std: &Tensor, log_scale: f64) -> Tensor {
    let gaussian = ((x - mean) / log_std.exp()).square() * -0.5
        - log_std
        - 0.5 * (2.0 * std::f64::consts::PI).ln();
    // log(1 - tanh(x)^2), computed stably: 2 (log 2 - x - softplus(-2x)).
    let softplus = (x * -2.0).softplus();
    let jacobian = (-x - softplus + std::f64::consts::LN_2) * 2.0;
    (gaussian - jacobian).sum_dim_intlist(-1, false, Kind::Float) - log_scale
}

/// Maps u in [-1, 1] to [low, high] (per entry).
pub fn to_bounds(squashed: &Tensor, low: &Tensor, high: &Tensor) -> Tensor {
    low + (squashed + 1.0) * (high - low) / 2.0
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn log_prob_against_hand_computed_value() {
        // One entry: x = 0.5, mean = 0.2, log_std = ln 0.5, bounds [0, 1] (scale 1/2).
        let x = Tensor::from_slice(&[0.5f32]);
        let mean = Tensor::from_slice(&[0.2f32]);
        let log_std = Tensor::from_slice(&[0.5f32.ln()]);
        let log_scale = (0.5f64).ln();
        let got = squashed_log_prob(&x, &mean, &log_std, log_scale).double_value(&[]);
        let z: f64 = (0.5 - 0.2) / 0.5;
        let gaussian = -z * z / 2.0 - 0.5f64.ln() - 0.5 * (2.0 * std::f64::consts::PI).ln();
        let jacobian = (1.0 - 0.5f64.tanh().powi(2)).ln();
        let expected = gaussian - jacobian - log_scale;
        assert!((got - expected).abs() < 1e-5, "{got} vs {expected}");
    }

    #[test]
    fn samples_lie_in_bounds_and_shapes() {
        let vs = nn::VarStore::new(Device::Cpu);
        let actor = Actor::new(&(vs.root() / "actor"), 12, 32, 2, 6, Precision::Float32);
        let z = Tensor::randn([7, 12], (Kind::Float, Device::Cpu));
        let s = actor.sample(&z, 0.0);
        assert_eq!(s.squashed.size(), [7, 6]);
        assert_eq!(s.log_prob.size(), [7]);
        let a = to_bounds(
            &s.squashed,
            &Tensor::zeros([6], (Kind::Float, Device::Cpu)),
            &Tensor::ones([6], (Kind::Float, Device::Cpu)),
        );
        assert!(a.min().double_value(&[]) >= 0.0 && a.max().double_value(&[]) <= 1.0);
    }
}
