//! The CNN over the image (r_t), with the optional spatial attention, down to the image
//! feature of da entries; concatenated with the vector observation it is y_t (dy = da + 9
//! on the valve env, whose vector is the claw's nine joints).

use tch::nn::{self, Module};
use tch::{Kind, Tensor};

use super::spatial_attention::SpatialAttention;
use super::{conv2d, Precision};

/// The raw pixel value that normalises to 0.
const RAW_MIDPOINT: f64 = 127.5;

#[derive(Clone, Debug)]
pub struct EncoderConfig {
    pub image_hw: [i64; 2],
    /// The image's channels (3 for RGB; 9 for a stack of three RGB frames).
    pub image_channels: i64,
    pub channels: [i64; 2],
    pub feature: i64,
    pub spatial_attention: bool,
    /// The convolutions' number format (the fully connected layer and its norm stay float32).
    pub precision: Precision,
}

#[derive(Debug)]
pub struct Encoder {
    conv1: nn::Conv2D,
    conv2: nn::Conv2D,
    attention: Option<SpatialAttention>,
    fc: nn::Linear,
    norm: nn::LayerNorm,
    pub map_hw: [i64; 2],
    precision: Precision,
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
            conv1: nn::conv2d(path / "conv1", config.image_channels, c1, 3, strided),
            conv2: nn::conv2d(path / "conv2", c1, c2, 3, strided),
            attention: config
                .spatial_attention
                .then(|| SpatialAttention::new(&(path / "attention"), c2, config.precision)),
            fc: nn::linear(
                path / "fc",
                c2 * map_hw[0] * map_hw[1],
                config.feature,
                Default::default(),
            ),
            norm: nn::layer_norm(path / "norm", vec![config.feature], Default::default()),
            map_hw,
            precision: config.precision,
        }
    }

    /// The CNN's feature map (N, C, h, w) of (N, H, W, C) uint8 images, before attention,
    /// in float32.
    pub fn feature_map(&self, images: &Tensor) -> Tensor {
        self.conv_maps(images).1
    }

    /// Both convolutions' outputs (after their ReLUs), the second in float32: the feature
    /// map, and the first layer's for inspection (dormant units).
    pub fn conv_maps(&self, images: &Tensor) -> (Tensor, Tensor) {
        // The env sends rows first (H, W, C); convolutions want (C, H, W).
        let p = self.precision;
        // The first layer sees x / 255 - 0.5. That normalisation folds into its weights:
        // W (x / 255 - 0.5) + b = (W / 255) x + (b - 0.5 sum W), so the raw pixels enter in
        // one cast (integers up to 255 are exact in bfloat16) instead of four passes over the
        // update's frames. The normalised image's zero padding is the raw value 127.5.
        let x = images.permute([0, 3, 1, 2]).to_kind(p.kind()).pad(
            [1, 1, 1, 1],
            "constant",
            RAW_MIDPOINT,
        );
        let w = &self.conv1.ws;
        let weight = w / 255.0;
        let bias = self.conv1.bs.as_ref().map(|b| {
            b - w.sum_dim_intlist([1, 2, 3].as_slice(), false, Kind::Float) * (RAW_MIDPOINT / 255.0)
        });
        let first = x
            .conv2d(
                &p.cast(&weight),
                bias.as_ref().map(|b| p.cast(b)).as_ref(),
                [2; 2],
                [0; 2],
                [1; 2],
                1,
            )
            .relu();
        let second = conv2d(&self.conv2, &first, 2, 1, p)
            .relu()
            .to_kind(Kind::Float);
        (first, second)
    }

    /// `images`: (N, H, W, C) uint8, as the env sends them.
    pub fn forward(&self, images: &Tensor) -> Encoded {
        let map = self.feature_map(images);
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

    /// A small encoder (16 and 32 channels, a feature of 8) in float32.
    fn small_config(
        image_hw: [i64; 2],
        image_channels: i64,
        spatial_attention: bool,
    ) -> EncoderConfig {
        EncoderConfig {
            image_hw,
            image_channels,
            channels: [16, 32],
            feature: 8,
            spatial_attention,
            precision: Precision::Float32,
        }
    }

    #[test]
    fn shapes() {
        let vs = nn::VarStore::new(Device::Cpu);
        let config = small_config([32, 32], 3, true);
        let encoder = Encoder::new(&(vs.root() / "encoder"), &config);
        let images = Tensor::randint(255, [5, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        let out = encoder.forward(&images);
        assert_eq!(out.features.size(), [5, 8]);
        assert_eq!(out.mask.unwrap().size(), [5, 1, 8, 8]);
        assert!(vs.variables().contains_key("encoder.attention.conv.weight"));
    }

    #[test]
    fn the_folded_normalisation_computes_the_unfolded_layer() {
        let vs = nn::VarStore::new(Device::Cpu);
        let config = small_config([32, 32], 3, false);
        let encoder = Encoder::new(&(vs.root() / "encoder"), &config);
        let images = Tensor::randint(256, [3, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        // The first layer as written: normalise, zero-pad, convolve.
        let x = images.permute([0, 3, 1, 2]).to_kind(Kind::Float) / 255.0 - 0.5;
        let first = x
            .conv2d(
                &encoder.conv1.ws,
                encoder.conv1.bs.as_ref(),
                [2; 2],
                [1; 2],
                [1; 2],
                1,
            )
            .relu();
        let expected = first
            .conv2d(
                &encoder.conv2.ws,
                encoder.conv2.bs.as_ref(),
                [2; 2],
                [1; 2],
                [1; 2],
                1,
            )
            .relu();
        let gap = (encoder.feature_map(&images) - &expected)
            .abs()
            .max()
            .double_value(&[]);
        assert!(gap < 1e-5, "largest difference {gap}");
        // The border is where a wrong padding value would show.
        assert!(expected.abs().sum(Kind::Float).double_value(&[]) > 1.0);
    }

    #[test]
    fn a_stack_of_frames_is_one_image_of_more_channels() {
        // DrQ's three stacked RGB frames at DMC's 84 x 84: C = 9, the map follows the size.
        let vs = nn::VarStore::new(Device::Cpu);
        let config = small_config([84, 84], 9, true);
        let encoder = Encoder::new(&(vs.root() / "encoder"), &config);
        assert_eq!(encoder.map_hw, [21, 21]);
        let images = Tensor::randint(255, [2, 84, 84, 9], (Kind::Uint8, Device::Cpu));
        let out = encoder.forward(&images);
        assert_eq!(out.features.size(), [2, 8]);
        assert_eq!(vs.variables()["encoder.conv1.weight"].size(), [16, 9, 3, 3]);
    }

    #[test]
    fn a_non_square_image_keeps_its_orientation() {
        let vs = nn::VarStore::new(Device::Cpu);
        let config = small_config([24, 40], 3, true);
        let encoder = Encoder::new(&(vs.root() / "encoder"), &config);
        assert_eq!(encoder.map_hw, [6, 10]);
        let dark = Tensor::zeros([1, 24, 40, 3], (Kind::Uint8, Device::Cpu));
        let out = encoder.forward(&dark);
        assert_eq!(out.features.size(), [1, 8]);
        assert_eq!(out.mask.unwrap().size(), [1, 1, 6, 10]);
        // One bright pixel at row 2, column 37 reaches only the map cells whose receptive
        // field (two 3x3 stride-2 convolutions: input rows 4i-3..4i+3) covers it: rows 0-1,
        // column 9. A transposed layout would put the change elsewhere or fail the shapes.
        let lit = dark.copy();
        let _ = lit.narrow(1, 2, 1).narrow(2, 37, 1).fill_(255);
        let change = (encoder.feature_map(&lit) - encoder.feature_map(&dark))
            .abs()
            .sum_dim_intlist(1, false, Kind::Float)
            .get(0);
        assert!(change.double_value(&[0, 9]) + change.double_value(&[1, 9]) > 0.0);
        let total = change.sum(Kind::Float).double_value(&[]);
        let inside = change.narrow(0, 0, 2).narrow(1, 9, 1).sum(Kind::Float);
        assert!((total - inside.double_value(&[])).abs() < 1e-9, "{change}");
    }
}
