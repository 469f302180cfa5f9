//! Twin Q critics over the features (and, optionally, privileged state) and the action.

use tch::nn;
use tch::Tensor;

use super::Mlp;

#[derive(Debug)]
pub struct TwinCritic {
    q1: Mlp,
    q2: Mlp,
}

impl TwinCritic {
    pub fn new(path: &nn::Path, input: i64, action_dim: i64, hidden: i64, layers: usize) -> Self {
        Self {
            q1: Mlp::new(&(path / "q1"), input + action_dim, hidden, layers, 1),
            q2: Mlp::new(&(path / "q2"), input + action_dim, hidden, layers, 1),
        }
    }

    /// (Q1, Q2), each (...): `features` (..., input), `action` (..., du) in [-1, 1].
    pub fn forward(&self, features: &Tensor, action: &Tensor) -> (Tensor, Tensor) {
        let x = Tensor::cat(&[features.shallow_clone(), action.shallow_clone()], -1);
        (
            self.q1.forward(&x).squeeze_dim(-1),
            self.q2.forward(&x).squeeze_dim(-1),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn shapes() {
        let vs = nn::VarStore::new(Device::Cpu);
        let critic = TwinCritic::new(&(vs.root() / "critic"), 20, 6, 64, 2);
        let (q1, q2) = critic.forward(
            &Tensor::randn([4, 3, 20], (Kind::Float, Device::Cpu)),
            &Tensor::zeros([4, 3, 6], (Kind::Float, Device::Cpu)),
        );
        assert_eq!(q1.size(), [4, 3]);
        assert_eq!(q2.size(), [4, 3]);
        assert!(vs.variables().contains_key("critic.q2.out.weight"));
    }
}
