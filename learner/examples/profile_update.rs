//! Where an update's time goes (a development aid; prints figures).
use std::time::Instant;
use tch::{nn, Device, Kind, Tensor};
use vacm::model::encoder::{Encoder, EncoderConfig};

fn time<F: FnMut()>(label: &str, n: usize, mut f: F) {
    f();
    let t = Instant::now();
    for _ in 0..n {
        f();
    }
    println!(
        "{label:<40} {:8.2} ms",
        t.elapsed().as_secs_f64() * 1000.0 / n as f64
    );
}

fn main() {
    let vs = nn::VarStore::new(Device::Cpu);
    let enc = Encoder::new(
        &(vs.root() / "encoder"),
        &EncoderConfig {
            image_hw: [32, 32],
            channels: [16, 32],
            feature: 8,
            spatial_attention: false,
        },
    );
    let images = Tensor::randint(255, [512, 32, 32, 3], (Kind::Uint8, Device::Cpu));
    time("encoder forward 512", 10, || {
        let _ = tch::no_grad(|| enc.forward(&images).features);
    });
    time("encoder forward+backward 512", 10, || {
        let f = enc.forward(&images).features;
        f.sum(Kind::Float).backward();
    });
    let x = images.permute([0, 3, 1, 2]).to_kind(Kind::Float);
    time("uint8->float permute 512", 10, || {
        let _ = images.permute([0, 3, 1, 2]).to_kind(Kind::Float) / 255.0;
    });
    let conv = nn::conv2d(
        vs.root() / "c",
        3,
        16,
        3,
        nn::ConvConfig {
            stride: 2,
            padding: 1,
            ..Default::default()
        },
    );
    time("conv1 forward 512", 10, || {
        let _ = tch::no_grad(|| x.apply(&conv));
    });
    let xc = x.contiguous();
    time("conv1 forward 512 contiguous", 10, || {
        let _ = tch::no_grad(|| xc.apply(&conv));
    });
    for kind in [Kind::Float, Kind::BFloat16] {
        let w1 = Tensor::randn([16, 3, 3, 3], (kind, Device::Cpu)).set_requires_grad(true);
        let w2 = Tensor::randn([32, 16, 3, 3], (kind, Device::Cpu)).set_requires_grad(true);
        let xk = images.permute([0, 3, 1, 2]).to_kind(kind);
        time(&format!("conv1+conv2 fwd+bwd {kind:?}"), 10, || {
            let h = xk
                .conv2d(&w1, None::<Tensor>, [2, 2], [1, 1], [1, 1], 1)
                .relu();
            let y = h
                .conv2d(&w2, None::<Tensor>, [2, 2], [1, 1], [1, 1], 1)
                .relu();
            y.sum(Kind::Float).backward();
        });
    }
    let data: Vec<u8> = vec![7; 512 * 3072];
    time("from_slice 1.5 MB", 10, || {
        let _ = Tensor::from_slice(&data);
    });
}

#[allow(dead_code)]
fn unused() {}
