//! The vision model's spatial attention, eq. (4): F(r_t) = r_t * sigmoid(conv(r_t)).

use tch::nn;
use tch::Tensor;

use super::{conv2d, Precision};

#[derive(Debug)]
pub struct SpatialAttention {
    conv: nn::Conv2D,
    precision: Precision,
}

impl SpatialAttention {
    /// A 3x3 convolution from the feature map's `channels` to one mask channel.
    pub fn new(path: &nn::Path, channels: i64, precision: Precision) -> Self {
        let config = nn::ConvConfig {
            padding: 1,
            ..Default::default()
        };
        Self {
            conv: nn::conv2d(path / "conv", channels, 1, 3, config),
            precision,
        }
    }

    /// The mask W(r_t) in [0, 1], (N, 1, h, w), float32: the model's own saliency.
    pub fn mask(&self, features: &Tensor) -> Tensor {
        conv2d(&self.conv, features, 1, 1, self.precision)
            .to_kind(tch::Kind::Float)
            .sigmoid()
    }

    /// (masked features, mask).
    pub fn forward(&self, features: &Tensor) -> (Tensor, Tensor) {
        let mask = self.mask(features);
        (features * &mask, mask)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::{Device, Kind};

    #[test]
    fn mask_lies_in_unit_interval_and_scales_features() {
        let vs = nn::VarStore::new(Device::Cpu);
        let attention = SpatialAttention::new(&vs.root(), 4, Precision::Float32);
        let features = Tensor::randn([3, 4, 8, 8], (Kind::Float, Device::Cpu)) * 10.0;
        let (masked, mask) = attention.forward(&features);
        assert_eq!(mask.size(), [3, 1, 8, 8]);
        assert!(mask.min().double_value(&[]) >= 0.0 && mask.max().double_value(&[]) <= 1.0);
        let ratio =
            (&masked.abs().sum(Kind::Float) / features.abs().sum(Kind::Float)).double_value(&[]);
        assert!(ratio < 1.0);
    }
}
