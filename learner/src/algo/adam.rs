//! Adam, our own (plain tensors, so its state goes into a checkpoint by name), tested
//! against `torch.optim.Adam`; and the named-tensor lookup that state is restored from.

use tch::nn::VarStore;
use tch::{Kind, Tensor};

use crate::error::{LearnerError, Result};

/// Adam over a set of named parameters, with its state in plain tensors (checkpointable).
pub struct Adam {
    pub lr: f64,
    beta1: f64,
    beta2: f64,
    eps: f64,
    pub steps: i64,
    params: Vec<(String, Tensor)>,
    m: Vec<Tensor>,
    v: Vec<Tensor>,
}

impl Adam {
    pub fn new(params: Vec<(String, Tensor)>, lr: f64) -> Self {
        let m = params.iter().map(|(_, p)| p.zeros_like()).collect();
        let v = params.iter().map(|(_, p)| p.zeros_like()).collect();
        Self {
            lr,
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-8,
            steps: 0,
            params,
            m,
            v,
        }
    }

    pub fn of_store(store: &VarStore, lr: f64) -> Self {
        let mut params: Vec<(String, Tensor)> = store
            .variables()
            .into_iter()
            .filter(|(_, t)| t.requires_grad())
            .collect();
        params.sort_by(|a, b| a.0.cmp(&b.0));
        Self::new(params, lr)
    }

    pub fn zero_grad(&mut self) {
        for (_, p) in &mut self.params {
            p.zero_grad();
        }
    }

    /// Scales gradients to a total norm of at most `max_norm`; returns the norm before.
    pub fn clip(&self, max_norm: f64) -> f64 {
        tch::no_grad(|| {
            let norms: Vec<Tensor> = self
                .params
                .iter()
                .filter_map(|(_, p)| {
                    let g = p.grad();
                    g.defined().then(|| g.square().sum(Kind::Float))
                })
                .collect();
            if norms.is_empty() {
                return 0.0;
            }
            let total = Tensor::stack(&norms, 0)
                .sum(Kind::Float)
                .sqrt()
                .double_value(&[]);
            if total > max_norm {
                let scale = max_norm / (total + 1e-6);
                for (_, p) in &self.params {
                    let mut g = p.grad();
                    if g.defined() {
                        let _ = g.g_mul_scalar_(scale);
                    }
                }
            }
            total
        })
    }

    pub fn step(&mut self) {
        self.steps += 1;
        let (b1, b2) = (self.beta1, self.beta2);
        let correction1 = 1.0 - b1.powi(self.steps as i32);
        let correction2 = 1.0 - b2.powi(self.steps as i32);
        tch::no_grad(|| {
            for (((_, p), m), v) in self.params.iter_mut().zip(&mut self.m).zip(&mut self.v) {
                let g = p.grad();
                if !g.defined() {
                    continue;
                }
                // torch.optim.Adam's arithmetic in fused in-place ops (fewer dispatches: the
                // optimiser steps over every small tensor of the networks each update).
                let _ = m.lerp_(&g, 1.0 - b1);
                let _ = v.g_mul_scalar_(b2).addcmul_(&(&g * (1.0 - b2)), &g);
                let denominator = v
                    .sqrt()
                    .g_div_scalar_(correction2.sqrt())
                    .g_add_scalar_(self.eps);
                let _ = p.addcdiv_(&(&*m * (-self.lr / correction1)), &denominator);
            }
        });
    }

    /// Forgets the moments of the parameters `which` names (they were re-initialised); when
    /// that is all of them, the step count too, so the bias correction starts anew.
    pub fn reset(&mut self, which: impl Fn(&str) -> bool) {
        let mut all = true;
        tch::no_grad(|| {
            for (((name, _), m), v) in self.params.iter().zip(&mut self.m).zip(&mut self.v) {
                if which(name) {
                    let _ = m.zero_();
                    let _ = v.zero_();
                } else {
                    all = false;
                }
            }
        });
        if all {
            self.steps = 0;
        }
    }

    /// State tensors by name, under `prefix`.
    pub fn state(&self, prefix: &str) -> Vec<(String, Tensor)> {
        let mut out = vec![(format!("{prefix}.steps"), Tensor::from_slice(&[self.steps]))];
        for (((name, _), m), v) in self.params.iter().zip(&self.m).zip(&self.v) {
            out.push((format!("{prefix}.m.{name}"), m.shallow_clone()));
            out.push((format!("{prefix}.v.{name}"), v.shallow_clone()));
        }
        out
    }

    pub fn load_state(&mut self, prefix: &str, saved: &NamedTensors) -> Result<()> {
        self.steps = saved.get(&format!("{prefix}.steps"))?.int64_value(&[0]);
        tch::no_grad(|| {
            for (((name, _), m), v) in self.params.iter().zip(&mut self.m).zip(&mut self.v) {
                m.copy_(saved.get(&format!("{prefix}.m.{name}"))?);
                v.copy_(saved.get(&format!("{prefix}.v.{name}"))?);
            }
            Ok(())
        })
    }
}

/// Tensors by the stable names the algorithm gives its state (`online.*`, `target.*`,
/// `optim.*`): what a checkpoint stores and reads back (the files are the checkpoint's).
pub struct NamedTensors(pub std::collections::HashMap<String, Tensor>);

impl NamedTensors {
    pub fn get(&self, name: &str) -> Result<&Tensor> {
        self.0.get(name).ok_or_else(|| LearnerError::MissingTensor {
            name: name.to_string(),
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn adam_follows_torchs_adam() {
        // torch.optim.Adam's trajectory on the same problem, written by
        // scripts/adam_fixture.py with the .venv's torch.
        let fixture: serde_json::Value =
            serde_json::from_str(include_str!("../../fixtures/adam_torch.json")).unwrap();
        let floats = |v: &serde_json::Value| -> Vec<f32> {
            v.as_array()
                .unwrap()
                .iter()
                .map(|x| x.as_f64().unwrap() as f32)
                .collect()
        };
        let store = VarStore::new(Device::Cpu);
        let x = store.root().var("x", &[3], tch::nn::Init::Const(0.0));
        let w = store.root().var("w", &[2, 2], tch::nn::Init::Const(0.0));
        tch::no_grad(|| {
            x.shallow_clone()
                .copy_(&Tensor::from_slice(&floats(&fixture["x0"])));
            w.shallow_clone()
                .copy_(&Tensor::from_slice(&floats(&fixture["w0"])).view([2, 2]));
        });
        let c = Tensor::from_slice(&floats(&fixture["c"]));
        let t = Tensor::from_slice(&floats(&fixture["t"])).view([2, 2]);
        let mut adam = Adam::of_store(&store, fixture["lr"].as_f64().unwrap());
        for (step, expected) in fixture["trajectory"].as_array().unwrap().iter().enumerate() {
            adam.zero_grad();
            let loss = (&c * x.square()).sum(Kind::Float)
                + (&w - &t).pow_tensor_scalar(4).sum(Kind::Float);
            loss.backward();
            adam.step();
            for (name, ours, theirs) in [
                ("x", &x, floats(&expected["x"])),
                ("w", &w, floats(&expected["w"])),
            ] {
                let ours: Vec<f32> = ours.flatten(0, -1).try_into().unwrap();
                for (a, b) in ours.iter().zip(&theirs) {
                    assert!(
                        (a - b).abs() < 1e-5,
                        "step {step}, {name}: ours {ours:?}, torch {theirs:?}"
                    );
                }
            }
        }
    }
}
