//! `vacm bench`: prints figures, asserts nothing; `--json FILE` writes them too.
//!
//! 0. The machine's own rates: a 2048 x 2048 float32 matmul, and a bfloat16 one where the
//!    CPU has AMX (`amx_bf16` in /proc/cpuinfo), in GFLOP/s.
//! 1. ms per 256-sample update of each model on valve-sized data (the batch drawn from the
//!    replay and randomly shifted, as the learner does), and, for the memory
//!    models, the same update with the naive re-encoding of 256 x 20 frames (each sample
//!    its own window), side by side; the update's FLOPs (`flops.rs`), the achieved GFLOP/s,
//!    and its cost in matmul-equivalent GFLOP (update seconds x the fp32 matmul rate: a
//!    machine-independent size of the work); where the time goes, as shares of the update
//!    (sampling, encoder, memory, critics, actor, targets, optimizer, other).
//! 2. The levers of the update's cost, for SAC and VACM: each update timed with every lever
//!    off (float32, the encoder's gradient through the context frames, an actor update per
//!    critic update), then with them turned on one after the other, and with the defaults.
//! 3. The VACM update with 1 and 2 torch threads.
//! 4. Batch scaling, for SAC and VACM: one update at k x 256 samples (k = 1, 2, 4) and
//!    its samples per second over k = 1, the most that stacking k seeds in one process
//!    could gain (the same arithmetic in fewer, larger operations, with shared weights).
//! 5. End to end: a short training run of `--e2e-model` on W local workers x K envs, with
//!    env steps/s, the shares of wall time the learner waited for envs and the envs for the
//!    learner, and the learner process's CPU time per update, the kernel's share of it and
//!    its minor page faults per update (getrusage over the run; the workers are other
//!    processes). How freed memory is kept (`VACM_MALLOC`, `platform::FreedMemory`) moves
//!    the last two: run the section under each setting, alternately
//!    (`scripts/bench_allocator.sh`), for their ratio.
//! 6. The stored replay (`RUN/replay/`), for each `--replay-transitions` N: a VACM-sized
//!    replay filled to N transitions of 80-step episodes, each appended to the store as the
//!    learner does (ms per episode, on the update thread); then a checkpoint's share of the
//!    work after a default checkpoint interval (10k more transitions appended, then `sync`:
//!    the segments made durable and the coverage taken), and a restore of the N (what
//!    `--resume` does), with the bytes on disk. The frames are random bytes, which do not
//!    compress: disk and times are the worst case (real frames: README).
//!
//! JSON keys (stable): `update_ms.MODEL`, `naive_ms.MODEL` (null without memory),
//! `gflop.MODEL`, `gflops.MODEL`, `cost_matmul_gflop.MODEL`, `shares.MODEL.PART`,
//! `matmul_gflops_f32`, `matmul_gflops_bf16` (null without AMX), `threads`, `cpu`,
//! `env_steps_per_s` and `updates_per_s` (null when the end-to-end run is skipped),
//! `levers.MODEL.LEVER.{update_ms,cost_matmul_gflop}` (LEVER: all_off, burn_in (memory
//! models), delayed_actor, bfloat16, defaults), `precision` (the defaults' one on
//! this machine), `batch_scaling.MODEL.xK.{update_ms,samples_per_s_gain}`,
//! `replay_store.N.{append_ms_per_episode,sync_s,restore_s,disk_bytes,raw_bytes}`,
//! `freed_memory` (`retain` or `system`), `e2e.{model,env_steps,updates,wall_s,cpu_ms_per_update,
//! sys_share,minor_faults_per_update,max_rss_mb}` (null when the end-to-end run is
//! skipped; `max_rss_mb` is the process's peak so far, every earlier section included).

use std::collections::BTreeMap;
use std::path::PathBuf;
use std::time::Instant;

use clap::Args;
use serde::Serialize;
use serde_json::Value;
use tch::{Kind, Tensor};

use crate::algo::networks::VALVE;
use crate::algo::replay::fixtures::filled_replay;
use crate::algo::replay::Replay;
use crate::algo::sac::Sac;
use crate::config::{Config, ModelKind};
use crate::error::{LearnerError, Result};
use crate::platform::{cpu_name, has_amx_bf16, FreedMemory, Precision, FREED_MEMORY_VAR};
use crate::rng::{stream, Purpose, Rng};
use crate::runtime::replay_store::ReplayStore;
use crate::runtime::run_dir::RunDir;
use crate::runtime::train::{self, TrainOptions};

/// Which sections `vacm bench --only` runs.
#[derive(Clone, Copy, Debug, PartialEq, Eq, clap::ValueEnum)]
pub enum Sections {
    All,
    /// Section 5 alone (`--e2e-steps` must be above 0).
    EndToEnd,
    /// Section 6 alone.
    ReplayStore,
}

#[derive(Args, Debug)]
pub struct BenchArgs {
    /// Timed updates per measurement.
    #[arg(long, default_value_t = 10)]
    pub iterations: usize,
    /// Env steps of the end-to-end run (0: skip it).
    #[arg(long, default_value_t = 3000)]
    pub e2e_steps: u64,
    /// The model the end-to-end run trains.
    #[arg(long, value_enum, default_value_t = ModelKind::Vacm)]
    pub e2e_model: ModelKind,
    /// Workers and envs per worker of the end-to-end run.
    #[arg(long, default_value_t = 2)]
    pub workers: usize,
    #[arg(long, default_value_t = 4)]
    pub envs_per_worker: usize,
    /// gymnasium id of the end-to-end run.
    #[arg(long, default_value = "vacm/ValveScrew-v0")]
    pub env: String,
    /// Also write every figure to this JSON file.
    #[arg(long)]
    pub json: Option<PathBuf>,
    /// Replay sizes of the stored-replay section, in transitions.
    #[arg(long, value_delimiter = ',', default_value = "70000")]
    pub replay_transitions: Vec<usize>,
    /// Run every section, or one.
    #[arg(long, value_enum, default_value_t = Sections::All)]
    pub only: Sections,
}

/// GFLOP/s of a 2048 x 2048 matmul in `kind` (median of `iterations`).
pub fn matmul_gflops(kind: Kind, iterations: usize) -> f64 {
    let n = 2048;
    let a = Tensor::randn([n, n], (Kind::Float, tch::Device::Cpu)).to_kind(kind);
    let b = Tensor::randn([n, n], (Kind::Float, tch::Device::Cpu)).to_kind(kind);
    let _ = a.matmul(&b); // warm-up
    let seconds = median(
        (0..iterations.max(3))
            .map(|_| {
                let started = Instant::now();
                let _ = a.matmul(&b);
                started.elapsed().as_secs_f64()
            })
            .collect(),
    );
    2.0 * (n as f64).powi(3) / seconds / 1e9
}

fn median(mut values: Vec<f64>) -> f64 {
    values.sort_by(|a, b| a.total_cmp(b));
    values[values.len() / 2]
}

/// Median ms of `work` over `iterations` runs (after two warm-ups).
fn time_ms(iterations: usize, mut work: impl FnMut()) -> f64 {
    work();
    work();
    median(
        (0..iterations.max(1))
            .map(|_| {
                let started = Instant::now();
                work();
                started.elapsed().as_secs_f64() * 1000.0
            })
            .collect(),
    )
}

/// Where an update's time goes: each part timed on its own, on the update's shapes (ms).
/// `other` is the update's time the parts do not account for (dispatch, copies, sampling
/// into tensors, losses); a part timed alone may run a little faster or slower than inside
/// the update, so the shares are estimates.
fn time_parts(config: &Config, update_ms: f64, iterations: usize) -> BTreeMap<String, f64> {
    let dims = VALVE;
    let mut sac = Sac::new(config, &dims, &[0.0; 6], &[1.0; 6], tch::Device::Cpu);
    let mut rng = stream(1, Purpose::Learner, 0);
    let replay = filled_replay(sac.nets.replay_layout(), 40, &mut rng);
    let (sequences, steps) = config.sequence_shape();
    let batch = replay.sample(
        &mut rng,
        sequences as usize,
        steps as usize,
        config.prefix() as usize,
    );
    let nets = &sac.nets;
    let frames = (batch.sequences * batch.length) as i64;
    let images = nets
        .images_of(&batch.images, frames)
        .expect("the valve env's frames");
    let vector = Tensor::from_slice(&batch.vector).view([frames, dims.vector]);
    let mut parts = BTreeMap::new();
    let sampling = time_ms(iterations, || {
        let _ = sampled(
            &replay,
            config,
            &mut rng,
            sequences as usize,
            steps as usize,
            config.prefix() as usize,
        );
    });
    parts.insert("sampling".into(), sampling);
    // As the update encodes: the context frames without gradient (burn-in), unless
    // `sac.context_encoder_gradient`.
    let context = if config.model.kind.memory() && !config.sac.context_encoder_gradient {
        sequences * config.prefix()
    } else {
        0
    };
    let encoder = time_ms(iterations, || {
        if context > 0 {
            let _ = tch::no_grad(|| {
                nets.observation_features(
                    Some(&images.narrow(0, 0, context)),
                    &vector.narrow(0, 0, context),
                )
            });
        }
        let trained = frames - context;
        let (y, _) = nets.observation_features(
            Some(&images.narrow(0, context, trained)),
            &vector.narrow(0, context, trained),
        );
        y.sum(Kind::Float).backward();
    });
    parts.insert("encoder".into(), encoder);
    let features = || nets.sequence_features(&batch);
    let memory = if nets.memory.is_some() {
        let both = time_ms(iterations, || features().z.sum(Kind::Float).backward());
        (both - encoder).max(0.0)
    } else {
        0.0
    };
    parts.insert("memory".into(), memory);
    let samples = sequences * steps;
    let width = crate::algo::networks::feature_width(&config.model, &dims) + dims.privileged;
    let z = Tensor::randn([samples, width], (Kind::Float, tch::Device::Cpu));
    let actions = Tensor::rand([samples, dims.action], (Kind::Float, tch::Device::Cpu));
    let critics = time_ms(iterations, || {
        let (q1, q2) = nets.critic.forward(&z, &actions);
        (q1 + q2).sum(Kind::Float).backward();
    });
    parts.insert("critics".into(), critics);
    let actor_input = z.narrow(1, 0, width - dims.privileged);
    let actor = time_ms(iterations, || {
        let sample = nets.actor.sample(&actor_input, 0.0);
        let (q1, q2) = nets.critic.forward(&z, &sample.squashed);
        (sample.log_prob - q1.minimum(&q2))
            .sum(Kind::Float)
            .backward();
    });
    parts.insert("actor".into(), actor);
    let targets = time_ms(iterations, || {
        tch::no_grad(|| {
            let next = nets.actor.sample(&actor_input, 0.0);
            let _ = nets.critic.forward(&z, &next.squashed);
        })
    });
    parts.insert("targets".into(), targets);
    let optimizer = time_ms(iterations, || {
        for adam in [&mut sac.critic_optimizer, &mut sac.actor_optimizer] {
            adam.clip(10.0);
            adam.step();
        }
        crate::algo::sac::polyak(sac.target_store(), &sac.nets.representation, 0.005);
    });
    parts.insert("optimizer".into(), optimizer);
    let accounted = sampling + encoder + memory + critics + actor + targets + optimizer;
    parts.insert("other".into(), (update_ms - accounted).max(0.0));
    parts
}

/// A batch as the learner draws it: sampled, then randomly shifted.
fn sampled(
    replay: &Replay,
    config: &Config,
    rng: &mut Rng,
    sequences: usize,
    steps: usize,
    prefix: usize,
) -> crate::algo::replay::Sampled {
    crate::algo::augment::sample_shifted(
        replay,
        rng,
        [sequences, steps, prefix],
        VALVE.image.map(|s| s.map(|d| d as usize)),
        config.sac.random_shift,
    )
}

/// Median ms of an update with `sequences` x `steps` samples and `prefix` context frames,
/// drawing and shifting its batch as the learner does.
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
        let batch = sampled(&replay, config, &mut rng, sequences, steps, prefix);
        sac.update(&batch);
        if i >= 2 {
            times.push(started.elapsed().as_secs_f64() * 1000.0);
        }
    }
    times.sort_by(|a, b| a.total_cmp(b));
    times[times.len() / 2]
}

/// Median ms of an update of `config`'s own batch shape (sequences, steps and context).
fn time_config_update(config: &Config, iterations: usize) -> f64 {
    let (sequences, steps) = config.sequence_shape();
    time_update(
        config,
        sequences as usize,
        steps as usize,
        config.prefix() as usize,
        iterations,
    )
}

/// Every figure the bench prints, under the JSON keys the module's docs list.
#[derive(Debug, Default, Serialize)]
struct Figures {
    code_version: &'static str,
    threads: i32,
    cpu: String,
    matmul_gflops_f32: f64,
    matmul_gflops_bf16: Option<f64>,
    update_ms: BTreeMap<&'static str, f64>,
    naive_ms: BTreeMap<&'static str, Option<f64>>,
    gflop: BTreeMap<&'static str, f64>,
    gflops: BTreeMap<&'static str, f64>,
    cost_matmul_gflop: BTreeMap<&'static str, f64>,
    shares: BTreeMap<&'static str, BTreeMap<String, f64>>,
    levers: BTreeMap<&'static str, BTreeMap<&'static str, LeverFigures>>,
    precision: &'static str,
    batch_scaling: BTreeMap<&'static str, BTreeMap<String, ScalingFigures>>,
    env_steps_per_s: Option<f64>,
    updates_per_s: Option<f64>,
    replay_store: BTreeMap<usize, StoreFigures>,
    freed_memory: &'static str,
    e2e: Option<EndToEndFigures>,
}

#[derive(Debug, Serialize)]
struct EndToEndFigures {
    model: &'static str,
    env_steps: u64,
    updates: u64,
    wall_s: f64,
    cpu_ms_per_update: f64,
    sys_share: f64,
    minor_faults_per_update: f64,
    max_rss_mb: f64,
}

/// This process's CPU seconds (user, kernel), minor page faults and peak resident size
/// (MB) so far, every thread included.
fn process_usage() -> (f64, f64, f64, f64) {
    // SAFETY: getrusage writes only into the struct it is given.
    let usage = unsafe {
        let mut usage: libc::rusage = std::mem::zeroed();
        libc::getrusage(libc::RUSAGE_SELF, &mut usage);
        usage
    };
    let seconds = |t: libc::timeval| t.tv_sec as f64 + t.tv_usec as f64 * 1e-6;
    (
        seconds(usage.ru_utime),
        seconds(usage.ru_stime),
        usage.ru_minflt as f64,
        usage.ru_maxrss as f64 / 1024.0,
    )
}

#[derive(Debug, Serialize)]
struct StoreFigures {
    append_ms_per_episode: f64,
    sync_s: f64,
    restore_s: f64,
    disk_bytes: u64,
    raw_bytes: u64,
}

#[derive(Debug, Serialize)]
struct LeverFigures {
    update_ms: f64,
    cost_matmul_gflop: f64,
}

#[derive(Debug, Serialize)]
struct ScalingFigures {
    update_ms: f64,
    samples_per_s_gain: f64,
}

const MODELS: [ModelKind; 4] = [
    ModelKind::Sac,
    ModelKind::Vision,
    ModelKind::Cognition,
    ModelKind::Vacm,
];

pub async fn run(args: BenchArgs) -> Result<()> {
    let mut figures = Figures {
        code_version: crate::CODE_VERSION,
        threads: tch::get_num_threads(),
        cpu: cpu_name(),
        precision: Precision::Auto.resolve(tch::Device::Cpu).name(),
        freed_memory: FreedMemory::apply_from_env()?.name(),
        ..Default::default()
    };
    println!(
        "vacm bench ({}), torch threads {}, {}, freed memory: {} ({FREED_MEMORY_VAR})",
        figures.code_version, figures.threads, figures.cpu, figures.freed_memory
    );
    match args.only {
        Sections::All => {
            matmul_rates(&args, &mut figures);
            update_costs(&args, &mut figures);
            levers(&args, &mut figures);
            threads(&args);
            batch_scaling(&args, &mut figures);
            if args.e2e_steps > 0 {
                end_to_end(&args, &mut figures).await?;
            }
            replay_store_costs(&args, &mut figures)?;
        }
        Sections::EndToEnd if args.e2e_steps == 0 => {
            return Err(LearnerError::Config(
                "--only end-to-end needs --e2e-steps above 0".into(),
            ));
        }
        Sections::EndToEnd => end_to_end(&args, &mut figures).await?,
        Sections::ReplayStore => replay_store_costs(&args, &mut figures)?,
    }
    if let Some(path) = &args.json {
        std::fs::write(
            path,
            serde_json::to_string_pretty(&figures).unwrap_or_default(),
        )?;
        println!("figures written to {}", path.display());
    }
    Ok(())
}

/// Section 6: the stored replay's costs.
fn replay_store_costs(args: &BenchArgs, figures: &mut Figures) -> Result<()> {
    let config = Config::default(); // VACM: the LSTM state is stored with every frame
    let layout =
        crate::algo::networks::Networks::new(&config, &VALVE, tch::Device::Cpu).replay_layout();
    let mut rng = stream(0, Purpose::Learner, 7);
    let episodes: Vec<_> = (0..8)
        .map(|_| crate::algo::replay::fixtures::random_episode(layout, &mut rng))
        .collect();
    println!("\n6. the stored replay (VACM-sized frames of random bytes: the worst case)");
    for &transitions in &args.replay_transitions {
        let dir = std::env::temp_dir().join(format!(
            "vacm-bench-replay-{}-{transitions}",
            std::process::id()
        ));
        let mut store = ReplayStore::create(&dir, layout)?;
        // A ring that holds N transitions of 80-step episodes (81 frames each).
        let capacity = transitions.div_ceil(80) * 81;
        let mut replay = Replay::new(layout, capacity);
        let (mut append_s, mut appended) = (0.0, 0usize);
        while replay.transitions() < transitions {
            let episode = &episodes[appended % episodes.len()];
            let placed = replay.push(episode);
            let started = Instant::now();
            store.append(placed.id, placed.first_frame, episode)?;
            append_s += started.elapsed().as_secs_f64();
            appended += 1;
        }
        let timed_appends = appended;
        store.sync(&replay)?; // the previous checkpoint
        let interval = Config::default().run.checkpoint_every as usize;
        let mut more = 0; // the ring is full: these evict the oldest
        while more < interval {
            let episode = &episodes[appended % episodes.len()];
            let placed = replay.push(episode);
            store.append(placed.id, placed.first_frame, episode)?;
            appended += 1;
            more += episode.transitions();
        }
        let started = Instant::now();
        let coverage = store.sync(&replay)?;
        let sync_s = started.elapsed().as_secs_f64();
        let started = Instant::now();
        store.forget_before(&coverage)?;
        let (_, restored, _) = ReplayStore::restore(&dir, layout, capacity, &coverage)?;
        let restore_s = started.elapsed().as_secs_f64();
        assert_eq!(restored.transitions(), replay.transitions());
        let found = StoreFigures {
            append_ms_per_episode: 1000.0 * append_s / timed_appends as f64,
            sync_s,
            restore_s,
            disk_bytes: store.disk_bytes(),
            raw_bytes: store.sizes().raw,
        };
        println!(
            "  {transitions} transitions: append {:.2} ms/episode, a checkpoint's sync {:.3} s, restore {:.1} s ({} transitions), {:.0} MB on disk ({:.0} MB raw appended)",
            found.append_ms_per_episode,
            found.sync_s,
            found.restore_s,
            restored.transitions(),
            found.disk_bytes as f64 / 1e6,
            found.raw_bytes as f64 / 1e6,
        );
        figures.replay_store.insert(transitions, found);
        drop((replay, restored));
        std::fs::remove_dir_all(&dir)?;
    }
    Ok(())
}

/// Section 0: The machine's matmul rates.
fn matmul_rates(args: &BenchArgs, figures: &mut Figures) {
    let f32_rate = matmul_gflops(Kind::Float, args.iterations);
    let bf16_rate = has_amx_bf16().then(|| matmul_gflops(Kind::BFloat16, args.iterations));
    println!(
        "0. 2048x2048 matmul: {f32_rate:.0} GFLOP/s float32, {}",
        bf16_rate.map_or("no AMX: bfloat16 not measured".into(), |r| format!(
            "{r:.0} GFLOP/s bfloat16 (AMX)"
        ))
    );
    figures.matmul_gflops_f32 = f32_rate;
    figures.matmul_gflops_bf16 = bf16_rate;
}

/// Section 1: Each model's update: time, the naive re-encoding, FLOPs and time shares.
fn update_costs(args: &BenchArgs, figures: &mut Figures) {
    println!("1. ms per 256-sample update on 32x32 valve-sized data");
    println!(
        "{:<10} {:>10} {:>12} {:>8} {:>7} {:>8} {:>10}   time shares",
        "model", "update ms", "naive ms", "speedup", "GFLOP", "GFLOP/s", "cost GFLOP"
    );
    for kind in MODELS {
        let name = kind.name();
        let mut config = Config::default();
        config.model.kind = kind;
        let prefix = config.prefix() as usize;
        let ms = time_config_update(&config, args.iterations);
        // Naive: every one of the 256 samples encodes its own 20-frame window.
        let naive = kind
            .memory()
            .then(|| time_update(&config, 256, 1, prefix, args.iterations.min(5)));
        let gflop = crate::algo::flops::update(&config, &VALVE).total / 1e9;
        let achieved = gflop / (ms / 1000.0);
        let cost = ms / 1000.0 * figures.matmul_gflops_f32;
        let shares: BTreeMap<String, f64> = time_parts(&config, ms, args.iterations)
            .into_iter()
            .map(|(part, t)| (part, t / ms))
            .collect();
        let shown: Vec<String> = shares
            .iter()
            .map(|(part, share)| format!("{part} {:.0}%", 100.0 * share))
            .collect();
        println!(
            "{name:<10} {ms:>10.1} {:>12} {:>8} {gflop:>7.2} {achieved:>8.1} {cost:>10.1}   {}",
            naive.map_or("-".into(), |n| format!("{n:.1}")),
            naive.map_or("-".into(), |n| format!("{:.1}x", n / ms)),
            shown.join(", ")
        );
        figures.update_ms.insert(name, ms);
        figures.naive_ms.insert(name, naive);
        figures.gflop.insert(name, gflop);
        figures.gflops.insert(name, achieved);
        figures.cost_matmul_gflop.insert(name, cost);
        figures.shares.insert(name, shares);
    }
}

/// Section 2: The update's cost levers, turned on one after the other.
fn levers(args: &BenchArgs, figures: &mut Figures) {
    println!(
        "2. levers of the update's cost (cumulative, top to bottom), ms and matmul-equivalent GFLOP"
    );
    for kind in [ModelKind::Sac, ModelKind::Vacm] {
        let mut config = Config::default();
        config.model.kind = kind;
        config.run.precision = Precision::Float32;
        config.sac.context_encoder_gradient = true;
        config.sac.actor_every = 1;
        let mut steps: Vec<(&str, &str, Config)> =
            vec![("all_off", "all off (float32)", config.clone())];
        if kind.memory() {
            config.sac.context_encoder_gradient = false;
            steps.push((
                "burn_in",
                "+ burn-in: no encoder gradient in context",
                config.clone(),
            ));
        }
        config.sac.actor_every = 2;
        steps.push(("delayed_actor", "+ actor every 2nd update", config.clone()));
        config.run.precision = Precision::Bfloat16;
        steps.push(("bfloat16", "+ bfloat16 matmuls", config.clone()));
        let mut defaults = Config::default();
        defaults.model.kind = kind;
        steps.push(("defaults", "the defaults on this machine", defaults));
        let mut baseline = None;
        let by_lever = figures.levers.entry(kind.name()).or_default();
        for (key, lever, config) in steps {
            let ms = time_config_update(&config, args.iterations);
            let base = *baseline.get_or_insert(ms);
            let cost = ms / 1000.0 * figures.matmul_gflops_f32;
            println!(
                "   {:<10} {lever:<44} {ms:>7.1} ms {cost:>6.2} GFLOP  {:>5.2}x",
                kind.name(),
                base / ms
            );
            by_lever.insert(
                key,
                LeverFigures {
                    update_ms: ms,
                    cost_matmul_gflop: cost,
                },
            );
        }
    }
}

/// Section 3: The VACM update on 1 and 2 torch threads (printed only).
fn threads(args: &BenchArgs) {
    println!("3. VACM update by torch threads");
    let default_threads = tch::get_num_threads();
    for threads in [1, 2] {
        tch::set_num_threads(threads);
        let ms = time_config_update(&Config::default(), args.iterations);
        println!("   {threads} thread(s): {ms:.1} ms");
    }
    tch::set_num_threads(default_threads);
}

/// Section 4: One update at k x 256 samples. Several seeds in one process would stack their
/// members along a leading dimension; one network at k times the batch does the same
/// arithmetic with fewer, larger ops and shares its weights, so its gain bounds what
/// stacking k seeds could gain.
fn batch_scaling(args: &BenchArgs, figures: &mut Figures) {
    println!(
        "4. batch scaling: one update at k x 256 samples, and its samples/s over k = 1 (bounds stacking k seeds)"
    );
    for kind in [ModelKind::Sac, ModelKind::Vacm] {
        let by_k = figures.batch_scaling.entry(kind.name()).or_default();
        let mut single = None;
        for k in [1, 2, 4] {
            let mut config = Config::default();
            config.model.kind = kind;
            config.sac.batch *= k;
            let ms = time_config_update(&config, args.iterations);
            let base = *single.get_or_insert(ms);
            let gain = k as f64 * base / ms;
            println!("   {:<10} k = {k}: {ms:>7.1} ms  {gain:>5.2}x", kind.name());
            by_k.insert(
                format!("x{k}"),
                ScalingFigures {
                    update_ms: ms,
                    samples_per_s_gain: gain,
                },
            );
        }
    }
}

/// Section 5: A short training run on local workers: env steps and updates per second.
async fn end_to_end(args: &BenchArgs, figures: &mut Figures) -> Result<()> {
    println!(
        "5. end to end: {} on {} x {} envs of {}, {} env steps",
        args.e2e_model.name(),
        args.workers,
        args.envs_per_worker,
        args.env,
        args.e2e_steps
    );
    let out = std::env::temp_dir().join(format!("vacm-bench-{}", std::process::id()));
    let mut config = Config::default();
    config.model.kind = args.e2e_model;
    config.run.env = args.env.clone();
    config.run.workers = args.workers;
    config.run.envs_per_worker = args.envs_per_worker;
    config.run.steps = args.e2e_steps;
    config.run.eval_every = 0;
    config.run.eval_episodes = 0;
    config.sac.warmup_steps = args.e2e_steps / 3;
    let started = Instant::now();
    let (user_before, sys_before, faults_before, _) = process_usage();
    let run = RunDir::new(&out);
    let summary = train::train(
        config,
        TrainOptions {
            run: run.clone(),
            resume: false,
            progress: false,
        },
        std::future::pending(),
    )
    .await?;
    let wall = started.elapsed().as_secs_f64();
    let (user_after, sys_after, faults_after, max_rss_mb) = process_usage();
    let last_train = std::fs::read_to_string(run.metrics())?
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .rfind(|v| v["kind"] == "train");
    let (env_rate, update_rate) = (
        summary.env_steps as f64 / wall,
        summary.updates as f64 / wall,
    );
    println!(
        "   {env_rate:.1} env steps/s, {update_rate:.1} updates/s over {wall:.0} s (start-up included)"
    );
    figures.env_steps_per_s = Some(env_rate);
    figures.updates_per_s = Some(update_rate);
    let (user, sys) = (user_after - user_before, sys_after - sys_before);
    let updates = summary.updates.max(1) as f64;
    let e2e = EndToEndFigures {
        model: args.e2e_model.name(),
        env_steps: summary.env_steps,
        updates: summary.updates,
        wall_s: wall,
        cpu_ms_per_update: 1000.0 * (user + sys) / updates,
        sys_share: sys / (user + sys).max(f64::MIN_POSITIVE),
        minor_faults_per_update: (faults_after - faults_before) / updates,
        max_rss_mb,
    };
    println!(
        "   learner process: {:.1} CPU ms per update ({:.0}% in the kernel), {:.0} minor page faults per update, peak resident {:.0} MB",
        e2e.cpu_ms_per_update,
        100.0 * e2e.sys_share,
        e2e.minor_faults_per_update,
        e2e.max_rss_mb
    );
    figures.e2e = Some(e2e);
    if let Some(t) = last_train {
        println!(
            "   learner waited for envs {:.0}% of wall time; envs waited for the learner {:.0}% of acting time",
            100.0 * t["learner_wait_share"].as_f64().unwrap_or(f64::NAN),
            100.0 * t["env_wait_share"].as_f64().unwrap_or(f64::NAN)
        );
    }
    let _ = std::fs::remove_dir_all(out);
    Ok(())
}
