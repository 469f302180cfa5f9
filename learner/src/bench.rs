//! `vacm bench`: prints figures, asserts nothing.
//!
//! 1. ms per 256-sample update of each model on valve-sized data, and, for the memory
//!    models, the same update with the naive re-encoding of 256 x 20 frames (each sample
//!    its own window), side by side.
//! 2. The VACM update with 1 and 2 torch threads.
//! 3. End to end: a short training run on W local workers x K envs, with env steps/s and
//!    the shares of wall time the learner waited for envs and the envs for the learner.

use std::time::Instant;

use clap::Args;
use serde_json::Value;

use crate::config::{Config, ModelKind};
use crate::error::Result;
use crate::nets::VALVE;
use crate::replay::{Episode, Layout, Replay};
use crate::rng::{normals, stream, uniforms, Purpose, Rng};
use crate::sac::Sac;
use crate::train::{self, TrainOptions};

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Timed updates per measurement.
    #[arg(long, default_value_t = 10)]
    pub iterations: usize,
    /// Env steps of the end-to-end run (0: skip it).
    #[arg(long, default_value_t = 3000)]
    pub e2e_steps: u64,
    /// Workers and envs per worker of the end-to-end run.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    #[arg(long, default_value_t = 4)]
    pub envs_per_worker: usize,
    /// gymnasium id of the end-to-end run.
    #[arg(long, default_value = "vacm/ValveScrew-v0")]
    pub env: String,
}

/// An 80-step episode of random valve-sized data in `layout`.
pub fn random_episode(layout: Layout, rng: &mut Rng) -> Episode {
    let n = 80;
    let frames = n + 1;
    let mut images = vec![0u8; frames * layout.image];
    rand::RngCore::fill_bytes(rng, &mut images);
    Episode {
        images,
        joints: normals(rng, frames * layout.joints),
        privileged: normals(rng, frames * layout.privileged),
        states: normals(rng, frames * layout.state)
            .iter()
            .map(|v| v * 0.1)
            .collect(),
        actions: uniforms(rng, n * layout.action, -1.0, 1.0),
        rewards: normals(rng, n),
        terminal: vec![false; n],
    }
}

pub fn filled_replay(layout: Layout, episodes: usize, rng: &mut Rng) -> Replay {
    let mut replay = Replay::new(layout, 100_000);
    for _ in 0..episodes {
        replay.push(&random_episode(layout, rng));
    }
    replay
}

/// Median ms of an update with `sequences` x `steps` samples and `prefix` context frames.
fn time_update(
    config: &Config,
    sequences: usize,
    steps: usize,
    prefix: usize,
    iterations: usize,
) -> f64 {
    let mut sac = Sac::new(config, &VALVE, &[0.0; 6], &[1.0; 6], tch::Device::Cpu);
    let mut rng = stream(0, Purpose::Learner, 0);
    let replay = filled_replay(sac.nets.replay_layout(), 40, &mut rng);
    let mut times = vec![];
    for i in 0..iterations + 2 {
        let started = Instant::now();
        let batch = replay.sample(&mut rng, sequences, steps, prefix);
        sac.update(&batch);
        if i >= 2 {
            times.push(started.elapsed().as_secs_f64() * 1000.0);
        }
    }
    times.sort_by(|a, b| a.total_cmp(b));
    times[times.len() / 2]
}

pub async fn run(args: BenchArgs) -> Result<()> {
    println!(
        "vacm bench ({}), torch threads {}",
        crate::CODE_VERSION,
        tch::get_num_threads()
    );
    println!("1. ms per 256-sample update on 32x32 valve-sized data");
    println!(
        "{:<10} {:>12} {:>16} {:>8}",
        "model", "update ms", "naive 256x20 ms", "speedup"
    );
    for kind in [
        ModelKind::Sac,
        ModelKind::Vision,
        ModelKind::Cognition,
        ModelKind::Vacm,
    ] {
        let mut config = Config::default();
        config.model.kind = kind;
        let (sequences, steps) = config.sequence_shape();
        let prefix = config.prefix() as usize;
        let ms = time_update(
            &config,
            sequences as usize,
            steps as usize,
            prefix,
            args.iterations,
        );
        if kind.memory() {
            // Naive: every one of the 256 samples encodes its own 20-frame window.
            let naive = time_update(&config, 256, 1, prefix, args.iterations.min(5));
            println!(
                "{:<10} {:>12.1} {:>16.1} {:>7.1}x",
                kind.name(),
                ms,
                naive,
                naive / ms
            );
        } else {
            println!("{:<10} {:>12.1} {:>16} {:>8}", kind.name(), ms, "-", "-");
        }
    }
    println!("2. VACM update by torch threads");
    let default_threads = tch::get_num_threads();
    for threads in [1, 2] {
        tch::set_num_threads(threads);
        let config = Config::default();
        let (sequences, steps) = config.sequence_shape();
        let ms = time_update(
            &config,
            sequences as usize,
            steps as usize,
            config.prefix() as usize,
            args.iterations,
        );
        println!("   {threads} thread(s): {ms:.1} ms");
    }
    tch::set_num_threads(default_threads);
    if args.e2e_steps > 0 {
        println!(
            "3. end to end: {} x {} envs of {}, {} env steps",
            args.workers, args.envs_per_worker, args.env, args.e2e_steps
        );
        let out = std::env::temp_dir().join(format!("vacm-bench-{}", std::process::id()));
        let mut config = Config::default();
        config.run.env = args.env.clone();
        config.run.workers = args.workers;
        config.run.envs_per_worker = args.envs_per_worker;
        config.run.steps = args.e2e_steps;
        config.run.eval_every = 0;
        config.run.eval_episodes = 0;
        config.sac.warmup_steps = args.e2e_steps / 3;
        let started = Instant::now();
        let summary = train::train(
            config,
            TrainOptions {
                out: out.clone(),
                resume: false,
                progress: false,
            },
            std::future::pending(),
        )
        .await?;
        let wall = started.elapsed().as_secs_f64();
        let last_train = std::fs::read_to_string(out.join("metrics.jsonl"))?
            .lines()
            .filter_map(|l| serde_json::from_str::<Value>(l).ok())
            .rfind(|v| v["kind"] == "train");
        println!(
            "   {:.1} env steps/s, {:.1} updates/s over {wall:.0} s (start-up included)",
            summary.env_steps as f64 / wall,
            summary.updates as f64 / wall
        );
        if let Some(t) = last_train {
            println!(
                "   learner waited for envs {:.0}% of wall time; envs waited for the learner {:.0}% of acting time",
                100.0 * t["learner_wait_share"].as_f64().unwrap_or(f64::NAN),
                100.0 * t["env_wait_share"].as_f64().unwrap_or(f64::NAN)
            );
        }
        let _ = std::fs::remove_dir_all(out);
    }
    Ok(())
}
