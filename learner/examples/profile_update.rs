//! Where an update's time goes (a development aid; prints figures, asserts nothing).
use std::time::Instant;
use tch::{Device, Kind, Tensor};
use vacm::config::{Config, ModelKind};
use vacm::model::memory::State;
use vacm::nets::{Networks, VALVE};

fn time<F: FnMut()>(label: &str, n: usize, mut f: F) {
    f();
    let t = Instant::now();
    for _ in 0..n {
        f();
    }
    println!(
        "{label:<44} {:8.2} ms",
        t.elapsed().as_secs_f64() * 1000.0 / n as f64
    );
}

fn main() {
    tch::set_num_threads(
        std::env::var("THREADS")
            .ok()
            .and_then(|v| v.parse().ok())
            .unwrap_or(2),
    );
    let dims = VALVE;
    for kind in [ModelKind::Sac, ModelKind::Vacm] {
        let mut config = Config::default();
        config.model.kind = kind;
        let nets = Networks::new(&config, &dims, Device::Cpu);
        let (b, t) = config.sequence_shape();
        let l = config.prefix() + t + 1;
        println!("{} : {b} sequences x {l} frames", kind.name());
        let images = Tensor::randint(255, [b * l, 32, 32, 3], (Kind::Uint8, Device::Cpu));
        let joints = Tensor::randn([b * l, 9], (Kind::Float, Device::Cpu));
        time("encoder forward+backward", 10, || {
            let (y, _) = nets.observation_features(&images, &joints);
            y.sum(Kind::Float).backward();
        });
        if let Some(memory) = &nets.memory {
            let dy = config.model.image_feature + dims.joints;
            let y = Tensor::randn([b, l, dy], (Kind::Float, Device::Cpu)).set_requires_grad(true);
            let first = Tensor::zeros([b, l], (Kind::Bool, Device::Cpu));
            let _ = first.narrow(1, 0, 1).fill_(1);
            let valid = Tensor::ones([b, l], (Kind::Bool, Device::Cpu));
            let initial = State::zeros(b, memory.hidden, Device::Cpu);
            time("memory unroll forward+backward", 10, || {
                let (z, _) = memory.unroll(&y, &first, &valid, &initial, t + 1);
                z.sum(Kind::Float).backward();
            });
        }
        let mut sac = vacm::sac::Sac::new(&config, &dims, &[0.0; 6], &[1.0; 6], Device::Cpu);
        let mut rng = vacm::rng::stream(0, vacm::rng::Purpose::Learner, 0);
        let replay = vacm::replay::fixtures::filled_replay(sac.nets.replay_layout(), 40, &mut rng);
        let prefix = config.prefix() as usize;
        time("replay sample", 10, || {
            let _ = replay.sample(&mut rng, b as usize, t as usize, prefix);
        });
        let batch = replay.sample(&mut rng, b as usize, t as usize, prefix);
        time("sequence features forward+backward", 10, || {
            let f = sac.nets.sequence_features(&batch);
            f.z.sum(Kind::Float).backward();
        });
        time("whole update (sampled once)", 10, || {
            sac.update(&batch);
        });
        time("critic adam: clip + step", 10, || {
            sac.critic_optimizer.clip(10.0);
            sac.critic_optimizer.step();
        });
        time("actor adam: clip + step", 10, || {
            sac.actor_optimizer.clip(10.0);
            sac.actor_optimizer.step();
        });
        time("polyak", 10, || {
            vacm::sac::polyak(sac.target_store(), &sac.nets.representation, 0.005);
        });
        let dz = if kind.memory() {
            2 * config.model.lstm_hidden
        } else {
            config.model.image_feature + dims.joints
        };
        let z = Tensor::randn([b * t, dz + dims.privileged], (Kind::Float, Device::Cpu));
        let a = Tensor::rand([b * t, dims.action], (Kind::Float, Device::Cpu));
        time("twin critic forward+backward", 10, || {
            let (q1, q2) = nets.critic.forward(&z, &a);
            (q1 + q2).sum(Kind::Float).backward();
        });
    }
}
