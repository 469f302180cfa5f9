//! The paper's networks, one file each; parameters are named by path (`encoder.conv1.weight`,
//! `memory.lstm.weight_ih_l0`, ...) so checkpoint keys stay stable.

pub mod actor;
pub mod critic;
pub mod encoder;
pub mod memory;
pub mod spatial_attention;

use tch::nn;
use tch::{Kind, Tensor};

pub use crate::platform::Precision;

/// A linear layer in `precision`; the result is in the compute kind.
pub fn linear(layer: &nn::Linear, x: &Tensor, precision: Precision) -> Tensor {
    let bias = layer.bs.as_ref().map(|b| precision.cast(b));
    precision
        .cast(x)
        .linear(&precision.cast(&layer.ws), bias.as_ref())
}

/// A 2-D convolution of `layer`'s weights with `stride` and `padding` (those it was built
/// with: tch keeps them private) in `precision`; the result is in the compute kind.
pub fn conv2d(
    layer: &nn::Conv2D,
    x: &Tensor,
    stride: i64,
    padding: i64,
    precision: Precision,
) -> Tensor {
    let bias = layer.bs.as_ref().map(|b| precision.cast(b));
    precision.cast(x).conv2d(
        &precision.cast(&layer.ws),
        bias.as_ref(),
        [stride; 2],
        [padding; 2],
        [1; 2],
        1,
    )
}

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

    /// The output in float32, computed in `precision`.
    pub fn forward(&self, x: &Tensor, precision: Precision) -> Tensor {
        let last = self.layers.len() - 1;
        self.layers
            .iter()
            .enumerate()
            .fold(x.shallow_clone(), |x, (i, layer)| {
                let y = linear(layer, &x, precision);
                if i < last {
                    y.relu()
                } else {
                    y
                }
            })
            .to_kind(Kind::Float)
    }

    pub fn layers(&self) -> &[nn::Linear] {
        &self.layers
    }

    /// Each hidden layer's output (after its ReLU), in float32: for inspection (dormant
    /// units), not for training.
    pub fn hidden(&self, x: &Tensor) -> Vec<Tensor> {
        let hidden = &self.layers[..self.layers.len() - 1];
        let mut out = Vec::with_capacity(hidden.len());
        let mut h = x.to_kind(Kind::Float);
        for layer in hidden {
            h = h.apply(layer).relu();
            out.push(h.shallow_clone());
        }
        out
    }
}
