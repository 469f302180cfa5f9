//! The paper's networks, one file each; parameters are named by path (`encoder.conv1.weight`,
//! `memory.lstm.weight_ih_l0`, ...) so checkpoint keys stay stable.

pub mod critic;
pub mod encoder;
pub mod memory;
pub mod policy;
pub mod spatial_attention;

use tch::nn::{self, Module};
use tch::Tensor;

/// An MLP: `layers` hidden layers of `hidden` units with ReLU, then a linear output.
#[derive(Debug)]
pub struct Mlp {
    layers: Vec<nn::Linear>,
}

impl Mlp {
    pub fn new(path: &nn::Path, input: i64, hidden: i64, layers: usize, output: i64) -> Self {
        let mut dims = vec![input];
        dims.extend(std::iter::repeat_n(hidden, layers));
        let mut linears: Vec<nn::Linear> = dims
            .windows(2)
            .enumerate()
            .map(|(i, d)| nn::linear(path / format!("fc{i}"), d[0], d[1], Default::default()))
            .collect();
        linears.push(nn::linear(
            path / "out",
            *dims.last().unwrap(),
            output,
            Default::default(),
        ));
        Self { layers: linears }
    }

    pub fn forward(&self, x: &Tensor) -> Tensor {
        let last = self.layers.len() - 1;
        self.layers
            .iter()
            .enumerate()
            .fold(x.shallow_clone(), |x, (i, layer)| {
                let y = layer.forward(&x);
                if i < last {
                    y.relu()
                } else {
                    y
                }
            })
    }
}
