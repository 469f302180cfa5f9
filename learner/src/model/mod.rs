//! The paper's networks, one file each; parameters are named by path (`encoder.conv1.weight`,
//! `memory.lstm.weight_ih_l0`, ...) so checkpoint keys stay stable.

pub mod critic;
pub mod encoder;
pub mod memory;
pub mod policy;
pub mod spatial_attention;

use serde::{Deserialize, Serialize};
use tch::nn;
use tch::{Kind, Tensor};

/// The number format of the networks' matmuls and convolutions. The weights, their
/// gradients and the optimiser stay float32 either way ("master weights"); in bfloat16 each
/// layer casts its input and weights on the way in and the result keeps bfloat16 until the
/// layer's caller casts it back, which autograd follows in both directions.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Precision {
    /// bfloat16 where the CPU has AMX (its `amx_bf16` flag), float32 elsewhere: without
    /// AMX, bfloat16 runs emulated and several times slower than float32.
    #[default]
    Auto,
    Float32,
    Bfloat16,
}

impl Precision {
    /// `Auto` decided for this machine; the others as they are.
    pub fn resolve(self, device: tch::Device) -> Self {
        match self {
            Precision::Auto if device == tch::Device::Cpu && crate::bench::has_amx_bf16() => {
                Precision::Bfloat16
            }
            Precision::Auto => Precision::Float32,
            other => other,
        }
    }

    /// The kind the matmuls compute in (`Auto` must be resolved first: it counts as float32).
    pub fn kind(self) -> Kind {
        match self {
            Precision::Bfloat16 => Kind::BFloat16,
            _ => Kind::Float,
        }
    }

    /// `x` in the compute kind (a no-op in float32).
    pub fn cast(self, x: &Tensor) -> Tensor {
        if x.kind() == self.kind() {
            x.shallow_clone()
        } else {
            x.to_kind(self.kind())
        }
    }

    pub fn name(self) -> &'static str {
        match self {
            Precision::Auto => "auto",
            Precision::Float32 => "float32",
            Precision::Bfloat16 => "bfloat16",
        }
    }
}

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
}
