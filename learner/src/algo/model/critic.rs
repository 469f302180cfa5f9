//! Twin Q critics over the features (and, optionally, privileged state) and the action.
//!
//! The two critics keep their own parameters (`critic.q1.fc0.weight`, ...), but run as one
//! network: the first layer's weights side by side in one matmul (both read the same
//! input), every later layer as a batched matmul over a leading dimension of two. Fewer,
//! larger operations: the update calls the critics three times.

use tch::nn;
use tch::{Kind, Tensor};

use super::{Mlp, Precision};

#[derive(Debug)]
pub struct TwinCritic {
    q1: Mlp,
    q2: Mlp,
    precision: Precision,
}

impl TwinCritic {
    pub fn new(
        path: &nn::Path,
        input: i64,
        action_dim: i64,
        hidden: i64,
        layers: usize,
        precision: Precision,
    ) -> Self {
        Self {
            q1: Mlp::new(&(path / "q1"), input + action_dim, hidden, layers, 1),
            q2: Mlp::new(&(path / "q2"), input + action_dim, hidden, layers, 1),
            precision,
        }
    }

    /// (Q1, Q2), each (...): `features` (..., input), `action` (..., du) in [-1, 1].
    pub fn forward(&self, features: &Tensor, action: &Tensor) -> (Tensor, Tensor) {
        let p = self.precision;
        let x = Tensor::cat(&[features.shallow_clone(), action.shallow_clone()], -1);
        let leading = &x.size()[..x.dim() - 1];
        let x = p.cast(&x.flatten(0, -2)); // (N, in)
        let (first, second) = (self.q1.layers(), self.q2.layers());
        let bias = |l: &nn::Linear| p.cast(l.bs.as_ref().expect("critic layers have biases"));
        // The first layer: (N, in) x (in, 2 hidden) -> (2, N, hidden).
        let w0 = Tensor::cat(&[p.cast(&first[0].ws), p.cast(&second[0].ws)], 0);
        let b0 = Tensor::cat(&[bias(&first[0]), bias(&second[0])], 0);
        let n = x.size()[0];
        let mut h = x
            .linear(&w0, Some(&b0))
            .view([n, 2, -1])
            .transpose(0, 1)
            .relu();
        let last = first.len() - 1;
        for i in 1..=last {
            // (2, N, in) x (2, in, out) + (2, 1, out)
            let w = Tensor::stack(&[p.cast(&first[i].ws), p.cast(&second[i].ws)], 0);
            let b = Tensor::stack(&[bias(&first[i]), bias(&second[i])], 0).unsqueeze(1);
            h = b.baddbmm(&h, &w.transpose(1, 2), 1.0, 1.0);
            if i < last {
                h = h.relu();
            }
        }
        let mut shape = leading.to_vec();
        shape.insert(0, 2);
        let q = h.to_kind(Kind::Float).view(shape.as_slice());
        (q.get(0), q.get(1))
    }

    /// Each critic's hidden layers' outputs (inspection only): Q1's, then Q2's.
    pub fn hidden(&self, features: &Tensor, action: &Tensor) -> (Vec<Tensor>, Vec<Tensor>) {
        let x = Tensor::cat(&[features.shallow_clone(), action.shallow_clone()], -1);
        (self.q1.hidden(&x), self.q2.hidden(&x))
    }

    /// The two critics one after the other, each as its own network: the reference the
    /// batched forward is tested against.
    pub fn forward_separately(&self, features: &Tensor, action: &Tensor) -> (Tensor, Tensor) {
        let x = Tensor::cat(&[features.shallow_clone(), action.shallow_clone()], -1);
        (
            self.q1.forward(&x, self.precision).squeeze_dim(-1),
            self.q2.forward(&x, self.precision).squeeze_dim(-1),
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn batched_twins_compute_what_two_networks_compute() {
        let vs = nn::VarStore::new(Device::Cpu);
        let critic = TwinCritic::new(&(vs.root() / "critic"), 20, 6, 64, 2, Precision::Float32);
        let features = Tensor::randn([4, 3, 20], (Kind::Float, Device::Cpu));
        let action = Tensor::rand([4, 3, 6], (Kind::Float, Device::Cpu));
        let (q1, q2) = critic.forward(&features, &action);
        assert_eq!(q1.size(), [4, 3]);
        assert_eq!(q2.size(), [4, 3]);
        let (r1, r2) = critic.forward_separately(&features, &action);
        assert!(q1.allclose(&r1, 1e-5, 1e-5, false));
        assert!(q2.allclose(&r2, 1e-5, 1e-5, false));
        // The twins differ (independent initialisations), so a mix-up would show.
        assert!((&q1 - &q2).abs().max().double_value(&[]) > 1e-3);
        // Gradients reach each critic's own parameters, as with separate networks.
        (q1.sum(Kind::Float) + q2.sum(Kind::Float) * 2.0).backward();
        let batched: Vec<(String, Tensor)> = grads(&vs);
        for (_, t) in vs.variables() {
            let _ = t.grad().zero_();
        }
        (r1.sum(Kind::Float) + r2.sum(Kind::Float) * 2.0).backward();
        for ((name, a), (_, b)) in batched.iter().zip(grads(&vs)) {
            assert!(a.allclose(&b, 1e-4, 1e-5, false), "{name}");
        }
        assert!(vs.variables().contains_key("critic.q2.out.weight"));
    }

    fn grads(vs: &nn::VarStore) -> Vec<(String, Tensor)> {
        let mut all: Vec<(String, Tensor)> = vs
            .variables()
            .into_iter()
            .map(|(n, t)| (n, t.grad().copy()))
            .collect();
        all.sort_by(|a, b| a.0.cmp(&b.0));
        all
    }
}
