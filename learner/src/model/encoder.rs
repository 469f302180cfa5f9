//! The CNN over the image (r_t), with the optional spatial attention, down to the image
//! feature of da entries; concatenated with the joints it is y_t (dy = da + 9).

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use super::spatial_attention::SpatialAttention;

#[derive(Clone, Debug)]
pub struct EncoderConfig {
    pub image_hw: [i64; 2],
    pub channels: [i64; 2],
    pub feature: i64,
    pub spatial_attention: bool,
}

#[derive(Debug)]
pub struct Encoder {
    conv1: nn::Conv2D,
    conv2: nn::Conv2D,
    attention: Option<SpatialAttention>,
    fc: nn::Linear,
    norm: nn::LayerNorm,
    pub map_hw: [i64; 2],
}

/// The encoder's outputs for N images.
pub struct Encoded {
    /// (N, da).
    pub features: Tensor,
    /// (N, 1, h, w) attention mask, for the vision models.
    pub mask: Option<Tensor>,
}

impl Encoder {
    pub fn new(path: &nn::Path, config: &EncoderConfig) -> Self {
        let strided = nn::ConvConfig {
            stride: 2,
            padding: 1,
            ..Default::default()
        };
        let [c1, c2] = config.channels;
        let map_hw = config.image_hw.map(|d| (d + 3) / 4);
        Self {
            conv1: nn::conv2d(path / "conv1", 3, c1, 3, strided),
            conv2: nn::conv2d(path / "conv2", c1, c2, 3, strided),
            attention: config
                .spatial_attention
                .then(|| SpatialAttention::new(&(path / "attention"), c2)),
            fc: nn::linear(
                path / "fc",
                c2 * map_hw[0] * map_hw[1],
                config.feature,
                Default::default(),
            ),
            norm: nn::layer_norm(path / "norm", vec![config.feature], Default::default()),
            map_hw,
        }
    }

    /// `images`: (N, H, W, 3) uint8, as the env sends them.
    pub fn forward(&self, images: &Tensor) -> Encoded {
        let x = images.permute([0, 3, 1, 2]).to_kind(Kind::Float) / 255.0 - 0.5;
        let map = self.conv2.forward(&self.conv1.forward(&x).relu()).relu();
        let (map, mask) = match &self.attention {
            Some(attention) => {
                let (masked, mask) = attention.forward(&map);
                (masked, Some(mask))
            }
            None => (map, None),
        };
        let features = self
            .norm
            .forward(&self.fc.forward(&map.flatten(1, -1)))
            .tanh();
        Encoded { features, mask }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use tch::Device;

    #[test]
    fn shapes() {
        let vs = nn::VarStore::new(Device::Cpu);
        let config = EncoderConfig {
            image_hw: [32, 32],
            channels: [16, 32],
            feature: 8,
            spatial_attention: true,
        };
        let encoder = Encoder::new(&(vs.root() / "encoder"), &config);
        let images = Tensor::randint(255, [5, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        let out = encoder.forward(&images);
        assert_eq!(out.features.size(), [5, 8]);
        assert_eq!(out.mask.unwrap().size(), [5, 1, 8, 8]);
        assert!(vs.variables().contains_key("encoder.attention.conv.weight"));
    }
}
