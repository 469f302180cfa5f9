//! `vacm saliency`: where a policy looks, step by step through one episode (the paper's
//! section IV-C-2, figs. 4 and 6).
//!
//! - SAC and the Cognition Model have no attention of their own: their maps are
//!   perturbation saliency (Greydanus et al. 2018). At each point of a grid over the frame
//!   the frame is blurred under a Gaussian mask, I' = I (1 - M) + G(I) M, and the point
//!   scores S = 0.5 ||pi(I) - pi(I')||^2 on the actor's output (the mean and log standard
//!   deviation of its Gaussian, before the squash). Greydanus's parameters on 80 x 80
//!   frames (mask sigma 5, blur sigma 3, stride 5) are scaled to 32 x 32: mask sigma 2,
//!   blur sigma 1.2, stride 2 (256 perturbed frames, one batch through the policy). A
//!   memory model sees every perturbed frame from the episode's real recurrent state and
//!   memory window of the step before; the grid's scores are upsampled (bilinear) to the
//!   frame.
//! - The Vision Model and VACM: the spatial attention mask sigmoid(conv(r_t)) the model
//!   computed in the forward pass that chose the action, upsampled (bilinear) to the frame.
//! - The memory models also show their contextual attention over the window (oldest left).
//!
//! The policy runs in float32 here whatever `run.precision` says: bfloat16 rounding would
//! put a noise floor under small perturbation scores. An episode's maps are drawn on one
//! colour scale, the episode's range (`draw`); the JSON keeps the raw values at the map's
//! own resolution, and per step the action sent and a CRC-32C of the frame seen, so that
//! the episode can be played again elsewhere (`envserver.segmentation` does, to measure
//! each map's mass on the parts of the scene the env names).

pub mod draw;
pub mod font;

use std::path::PathBuf;

use clap::Args;
use serde::Serialize;
use tch::{Kind, Tensor};

use crate::algo::model::memory::Window;
use crate::algo::model::Precision;
use crate::algo::networks::Networks;
use crate::config::Config;
use crate::envclient::EnvClient;
use crate::error::{LearnerError, Result};
use crate::rng::{EnvSeeds, Purpose};
use crate::runtime::action::{self, ActionBounds};
use crate::runtime::checkpoint::Weights;
use crate::runtime::local_worker::{LocalWorkers, WorkerCommand};
use crate::runtime::run_dir::{RunDir, WorkerLogs};

#[derive(Args, Debug)]
pub struct SaliencyArgs {
    /// The run to explain.
    #[arg(long, conflicts_with = "runs")]
    pub run: Option<PathBuf>,
    /// Several runs side by side (e.g. the four models), comma-separated: they play the
    /// same episode, each with its own policy.
    #[arg(long, value_delimiter = ',')]
    pub runs: Vec<PathBuf>,
    /// The scenario the episode is played in.
    #[arg(long, default_value = "base")]
    pub scenario: String,
    /// The episode's reset seed (default: the first held-out evaluation seed of seed 0,
    /// one that no training or in-run evaluation uses).
    #[arg(long, conflicts_with = "episodes")]
    pub episode_seed: Option<i64>,
    /// Episodes to play: the first N held-out evaluation seeds of seed 0, one JSON each;
    /// the strip and the GIF show the first.
    #[arg(long, default_value_t = 1)]
    pub episodes: usize,
    /// Steps shown in the strip, comma-separated (default: 8 spread over the episode).
    #[arg(long, value_delimiter = ',')]
    pub steps: Vec<usize>,
    #[arg(long, value_enum, default_value_t = Weights::Best)]
    pub policy: Weights,
    /// Pixels between the perturbation grid's points (1: every pixel).
    #[arg(long, default_value_t = 2)]
    pub stride: i64,
    /// Screen pixels per frame pixel in the strip.
    #[arg(long, default_value_t = 8)]
    pub scale: u32,
    /// Screen pixels per frame pixel in the GIF.
    #[arg(long, default_value_t = 4)]
    pub gif_scale: u32,
    /// gymnasium.make option for the local worker, KEY=VALUE (repeatable), after the first
    /// run's own.
    #[arg(long = "env-option")]
    pub env_option: Vec<String>,
    /// Output folder (default RUN/saliency for one run, saliency/ for several).
    #[arg(long)]
    pub out: Option<PathBuf>,
}

/// Greydanus's perturbation, scaled to the frame (module docs).
#[derive(Clone, Debug, Serialize)]
pub struct Perturbation {
    /// Standard deviation of the Gaussian mask, pixels.
    pub mask_sigma: f64,
    /// Standard deviation of the blur the mask lets through, pixels.
    pub blur_sigma: f64,
    /// Pixels between grid points.
    pub stride: i64,
}

impl Default for Perturbation {
    fn default() -> Self {
        Self {
            mask_sigma: 2.0,
            blur_sigma: 1.2,
            stride: 2,
        }
    }
}

/// What a map shows.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize)]
#[serde(rename_all = "snake_case")]
pub enum MapKind {
    Perturbation,
    SpatialAttention,
}

/// One step of the played episode, explained.
#[derive(Clone, Debug, Serialize)]
pub struct StepRecord {
    pub step: usize,
    /// The observed frame, H x W x C bytes (not in the JSON: the GIF shows it).
    #[serde(skip)]
    pub frame: Vec<u8>,
    /// CRC-32C of `frame`'s bytes: a replay of the episode checks it saw the same frame.
    pub frame_crc32c: u32,
    /// The map at its own resolution, rows first (raw values: the perturbation grid's
    /// scores, or the attention mask's values in [0, 1] over the feature map).
    pub map: Vec<f32>,
    /// Its rows and columns.
    pub map_hw: [i64; 2],
    /// The map upsampled to the frame, H x W (drawn; not in the JSON).
    #[serde(skip)]
    pub drawn: Vec<f32>,
    /// Contextual attention over the window, oldest first (the memory models).
    pub context: Option<Vec<f32>>,
    /// The action sent to the env.
    pub action: Vec<f32>,
    /// The step's success (eq. 6), as the env reports it.
    pub success: f64,
}

/// One run's explained episode.
#[derive(Clone, Debug, Serialize)]
pub struct Explained {
    pub run: PathBuf,
    pub model: String,
    /// The env it played, and the gymnasium.make options its worker had (the run's, then
    /// `--env-option`'s), KEY=VALUE.
    pub env: String,
    pub env_options: Vec<String>,
    /// The episode's reset seed.
    pub episode_seed: i64,
    pub kind: MapKind,
    /// The frames' rows and columns.
    pub frame_hw: [u32; 2],
    pub steps: Vec<StepRecord>,
}

impl Explained {
    pub fn success(&self) -> f64 {
        self.steps.iter().map(|s| s.success).sum::<f64>() / self.steps.len().max(1) as f64
    }
}

/// A 1-D Gaussian of `sigma` pixels, cut at 3 sigma and summing to 1.
fn gaussian_kernel(sigma: f64) -> Tensor {
    let radius = (3.0 * sigma).ceil() as i64;
    let x = Tensor::arange_start(-radius, radius + 1, (Kind::Float, tch::Device::Cpu));
    let k = (x.square() / (-2.0 * sigma * sigma)).exp();
    &k / k.sum(Kind::Float)
}

/// (N, H, W, C) float images blurred by a Gaussian of `sigma` pixels, edges replicated.
pub fn blur(images: &Tensor, sigma: f64) -> Tensor {
    let (n, h, w, c) = images.size4().expect("images are (N, H, W, C)");
    let k = gaussian_kernel(sigma);
    let r = (k.size()[0] - 1) / 2;
    let x =
        images
            .permute([0, 3, 1, 2])
            .reshape([n * c, 1, h, w])
            .pad([r, r, r, r], "replicate", None);
    let x = x.conv2d(&k.view([1, 1, 1, -1]), None::<Tensor>, 1, 0, 1, 1);
    let x = x.conv2d(&k.view([1, 1, -1, 1]), None::<Tensor>, 1, 0, 1, 1);
    x.reshape([n, c, h, w]).permute([0, 2, 3, 1])
}

/// Gaussian masks of `sigma` centred on a grid of `stride` over an H x W frame, each
/// scaled to a maximum of 1: (G, H, W) and the grid's (rows, columns).
pub fn masks(h: i64, w: i64, stride: i64, sigma: f64) -> (Tensor, [i64; 2]) {
    let options = (Kind::Float, tch::Device::Cpu);
    let centres = |n: i64| Tensor::arange_start_step(0, n, stride, options);
    let (rows, columns) = (centres(h), centres(w));
    let (gh, gw) = (rows.size()[0], columns.size()[0]);
    let distance = |centres: &Tensor, n: i64| {
        (Tensor::arange(n, options).unsqueeze(0) - centres.unsqueeze(1)).square()
    };
    let dy = distance(&rows, h).view([gh, 1, h, 1]);
    let dx = distance(&columns, w).view([1, gw, 1, w]);
    let m = ((dy + dx) / (-2.0 * sigma * sigma)).exp();
    (m.reshape([gh * gw, h, w]), [gh, gw])
}

/// A (1, 1, h, w) map upsampled (bilinear) to (H, W).
pub fn upsample(map: &Tensor, h: i64, w: i64) -> Tensor {
    map.upsample_bilinear2d([h, w], false, None, None)
        .view([h, w])
}

/// Perturbation saliency of one observation: the scores on the grid (gh, gw), and
/// upsampled to the frame (H, W). `image` (H, W, C) bytes, `vector` (J); `window` the
/// memory before this observation (the memory models).
pub fn perturbation_saliency(
    nets: &Networks,
    image: &Tensor,
    vector: &Tensor,
    window: Option<&Window>,
    perturbation: &Perturbation,
) -> (Tensor, Tensor) {
    tch::no_grad(|| {
        let [h, w, _] = image_shape(nets);
        let frame = image.to_kind(Kind::Float).unsqueeze(0); // 0..255, as the encoder reads
        let (m, [gh, gw]) = masks(h, w, perturbation.stride, perturbation.mask_sigma);
        let m = m.unsqueeze(-1);
        let blurred = blur(&frame, perturbation.blur_sigma);
        let perturbed = &frame * (1.0 - &m) + blurred * &m;
        let batch = Tensor::cat(&[frame, perturbed], 0);
        let n = batch.size()[0];
        let vector = vector.unsqueeze(0).expand([n, -1], false).contiguous();
        let mut copies = window.map(|window| window.repeat(0, n));
        let z = nets.step_features(Some(&batch), &vector, copies.as_mut()).z;
        let (mean, log_std) = nets.actor.distribution(&z);
        let out = Tensor::cat(&[mean, log_std], -1);
        let scores = (out.narrow(0, 1, n - 1) - out.narrow(0, 0, 1))
            .square()
            .sum_dim_intlist(-1, false, Kind::Float)
            * 0.5;
        let grid = scores.view([1, 1, gh, gw]);
        (grid.view([gh, gw]), upsample(&grid, h, w))
    })
}

fn to_vec(t: &Tensor) -> Vec<f32> {
    Vec::<f32>::try_from(t.to_kind(Kind::Float).flatten(0, -1)).expect("f32 tensor")
}

/// One observation explained, and the deterministic action chosen for it.
pub struct ExplainedStep {
    /// The map at its own resolution: the perturbation grid's scores, or the attention
    /// mask over the feature map.
    pub native: Tensor,
    /// The map upsampled (bilinear) to the frame, (H, W): what is drawn.
    pub map: Tensor,
    /// (1, W) contextual attention (the memory models).
    pub context: Option<Tensor>,
    /// (1, du) in [-1, 1].
    pub squashed: Tensor,
}

/// Explains the observation (`image` (H, W, C) bytes, `vector` (J)) and acts on it,
/// advancing `window` as acting does: the map of a vision model is the mask of the very
/// forward pass that chose the action.
pub fn explain_step(
    nets: &Networks,
    image: &Tensor,
    vector: &Tensor,
    window: Option<&mut Window>,
    perturbation: &Perturbation,
) -> ExplainedStep {
    let [h, w, _] = image_shape(nets);
    tch::no_grad(|| {
        // Perturbations see the memory before this observation, so they come first.
        let perturbed = (!nets.model.kind.spatial_attention())
            .then(|| perturbation_saliency(nets, image, vector, window.as_deref(), perturbation));
        let step = nets.step_features(Some(&image.unsqueeze(0)), &vector.unsqueeze(0), window);
        let (native, map) = match (perturbed, &step.spatial_mask) {
            (Some(maps), _) => maps,
            (None, Some(mask)) => (mask.squeeze_dim(0).squeeze_dim(0), upsample(mask, h, w)),
            (None, None) => unreachable!("the vision models compute a mask"),
        };
        ExplainedStep {
            native,
            map,
            context: step.context_weights,
            squashed: nets.actor.deterministic(&step.z),
        }
    })
}

/// Plays one deterministic episode on a 1-env worker and explains every step.
pub async fn explain_episode(
    nets: &Networks,
    client: &mut EnvClient,
    seed: i64,
    scenario: &str,
    perturbation: &Perturbation,
) -> Result<(MapKind, Vec<StepRecord>)> {
    let spec = client.spec.clone();
    if spec.num_envs != 1 {
        return Err(LearnerError::Config(format!(
            "saliency plays one env; the worker has {}",
            spec.num_envs
        )));
    }
    let bounds = ActionBounds::new(&spec.action_low, &spec.action_high);
    let kind = if nets.model.kind.spatial_attention() {
        MapKind::SpatialAttention
    } else {
        MapKind::Perturbation
    };
    let [h, w, c] = nets.dims.image.ok_or_else(|| {
        LearnerError::Config(format!(
            "saliency explains an image, and {} observes none",
            spec.env_id
        ))
    })?;
    let mut window = action::memory_window(&nets.model, 1);
    let mut batch = client.reset(&[seed], scenario).await?;
    let mut steps = vec![];
    loop {
        let image = Tensor::from_slice(&batch.images).view([h, w, c]);
        let vector = Tensor::from_slice(&batch.vector);
        let explained = explain_step(nets, &image, &vector, window.as_mut(), perturbation);
        let action = to_vec(&bounds.to_env(&explained.squashed));
        let next = client.step(&action).await?;
        if let Some((_, message)) = next.failures.first() {
            return Err(LearnerError::Config(format!("the env failed: {message}")));
        }
        steps.push(StepRecord {
            step: steps.len(),
            frame_crc32c: crc32c::crc32c(&batch.images),
            frame: batch.images.clone(),
            map: to_vec(&explained.native),
            map_hw: [explained.native.size()[0], explained.native.size()[1]],
            drawn: to_vec(&explained.map),
            context: explained.context.as_ref().map(to_vec),
            action,
            success: next.info("success").map_or(f64::NAN, |s| s[0]),
        });
        if next.terminated[0] || next.truncated[0] {
            return Ok((kind, steps));
        }
        batch = next;
    }
}

/// The steps a strip shows: those asked for (each checked), or 8 spread over the episode.
pub fn strip_steps(asked: &[usize], length: usize) -> Result<Vec<usize>> {
    if let Some(&bad) = asked.iter().find(|&&s| s >= length) {
        return Err(LearnerError::Config(format!(
            "--steps asks for step {bad}; the episode has steps 0-{}",
            length.saturating_sub(1)
        )));
    }
    if !asked.is_empty() {
        return Ok(asked.to_vec());
    }
    let shown = 8.min(length);
    Ok((0..shown)
        .map(|i| i * (length - 1) / (shown - 1).max(1))
        .collect())
}

/// Runs `vacm saliency`: explains the episode for each run, writes the strip (PNG), the
/// episode (GIF) and the maps (JSON); returns the explained episodes.
pub async fn run(args: SaliencyArgs) -> Result<Vec<Explained>> {
    let runs: Vec<PathBuf> = match (&args.run, args.runs.is_empty()) {
        (Some(run), _) => vec![run.clone()],
        (None, false) => args.runs.clone(),
        (None, true) => return Err(LearnerError::Config("give --run or --runs".into())),
    };
    if args.stride < 1 {
        return Err(LearnerError::Config(
            "--stride, --scale and --gif-scale must be at least 1".into(),
        ));
    }
    let perturbation = Perturbation {
        stride: args.stride,
        ..Default::default()
    };
    if args.episodes == 0 {
        return Err(LearnerError::Config("--episodes must be at least 1".into()));
    }
    let seeds = match args.episode_seed {
        Some(seed) => vec![seed],
        None => EnvSeeds::new(0, Purpose::HeldOutResets, 0).take(args.episodes),
    };
    // by_run[r][e]: run r's episode e.
    let mut by_run: Vec<Vec<Explained>> = vec![];
    for run in &runs {
        let run_dir = RunDir::new(run);
        let mut config = run_dir.read_config()?;
        config.run.precision = Precision::Float32;
        let command = WorkerCommand::for_run(
            &run_dir,
            &config.run,
            Some(1),
            &args.env_option,
            WorkerLogs::Saliency,
        );
        let workers = LocalWorkers::start(&command, 1).await?;
        let address = workers.addresses().remove(0);
        let (kind, frame_hw, episodes) = workers
            .run(explain_run(
                &run_dir,
                &config,
                &address,
                &args,
                &seeds,
                &perturbation,
            ))
            .await?;
        let mut explained = vec![];
        for (&seed, steps) in seeds.iter().zip(episodes) {
            let episode = Explained {
                run: run.clone(),
                model: config.model.kind.name().into(),
                env: command.env.clone(),
                env_options: command.options.clone(),
                episode_seed: seed,
                kind,
                frame_hw,
                steps,
            };
            println!(
                "{:<40} {:<9} seed {seed}: {} steps, success {:.3} ({:?} maps)",
                run.display(),
                episode.model,
                episode.steps.len(),
                episode.success(),
                kind
            );
            explained.push(episode);
        }
        by_run.push(explained);
    }
    let out = args.out.clone().unwrap_or_else(|| match &args.run {
        Some(run) => RunDir::new(run).saliency(),
        None => PathBuf::from("saliency"),
    });
    std::fs::create_dir_all(&out)?;
    let mut first = vec![];
    for (index, &seed) in seeds.iter().enumerate() {
        let explained: Vec<Explained> = by_run.iter().map(|r| r[index].clone()).collect();
        let stem = out.join(format!("saliency-{}-seed{seed}", args.scenario));
        let length = explained.iter().map(|e| e.steps.len()).min().unwrap_or(0);
        let shown = strip_steps(&args.steps, length)?;
        if index == 0 {
            draw::strip(&explained, &shown, args.scale).save(stem.with_extension("png"))?;
            draw::episode_gif(&explained, args.gif_scale, &stem.with_extension("gif"))?;
        }
        let data = serde_json::json!({
            "scenario": args.scenario,
            "episode_seed": seed,
            "policy": args.policy.name(),
            "perturbation": perturbation,
            "strip_steps": shown,
            "normalisation": draw::NORMALISATION,
            "code_version": crate::CODE_VERSION,
            "runs": explained,
        });
        std::fs::write(
            stem.with_extension("json"),
            serde_json::to_string(&data).unwrap_or_default(),
        )?;
        if index == 0 {
            println!("written to {}.{{png,gif,json}}", stem.display());
            first = explained;
        }
    }
    if seeds.len() > 1 {
        println!(
            "and {} more episodes' maps to {}",
            seeds.len() - 1,
            out.join(format!("saliency-{}-seed*.json", args.scenario))
                .display()
        );
    }
    Ok(first)
}

async fn explain_run(
    run: &RunDir,
    config: &Config,
    address: &str,
    args: &SaliencyArgs,
    seeds: &[i64],
    perturbation: &Perturbation,
) -> Result<(MapKind, [u32; 2], Vec<Vec<StepRecord>>)> {
    let (mut client, _, nets) = crate::cmd::connect_with_weights(
        address,
        run,
        config,
        crate::cmd::Policy::Kept(args.policy),
        [&args.scenario],
    )
    .await?;
    let mut kind = MapKind::Perturbation;
    let mut episodes = vec![];
    for &seed in seeds {
        let (played, steps) =
            explain_episode(&nets, &mut client, seed, &args.scenario, perturbation).await?;
        kind = played;
        episodes.push(steps);
    }
    let [h, w, _] = image_shape(&nets);
    Ok((kind, [h as u32, w as u32], episodes))
}

/// The image's (H, W, C): saliency runs only on networks with an encoder (the episode's
/// start checks that the env has an image).
fn image_shape(nets: &Networks) -> [i64; 3] {
    nets.dims
        .image
        .expect("saliency explains networks that see an image")
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::algo::networks::VALVE;
    use crate::config::ModelKind;

    fn networks(kind: ModelKind) -> Networks {
        let mut config = Config::default();
        config.model.kind = kind;
        config.run.precision = Precision::Float32;
        Networks::new(&config, &VALVE, tch::Device::Cpu)
    }

    fn observation() -> (Tensor, Tensor) {
        tch::manual_seed(5);
        (
            Tensor::randint(255, [32, 32, 3], (Kind::Uint8, tch::Device::Cpu)),
            Tensor::randn([9], (Kind::Float, tch::Device::Cpu)),
        )
    }

    /// Keeps only the encoder's fc inputs from the feature map's cells in `rows` x
    /// `columns` (8 x 8 map of 32 channels, flattened channel-major), or none at all.
    fn read_only(nets: &Networks, cells: Option<(std::ops::Range<i64>, std::ops::Range<i64>)>) {
        let fc = &nets.representation.variables()["encoder.fc.weight"];
        let keep = Tensor::zeros([32, 8, 8], (Kind::Float, tch::Device::Cpu));
        if let Some((rows, columns)) = cells {
            let _ = keep
                .narrow(1, rows.start, rows.end - rows.start)
                .narrow(2, columns.start, columns.end - columns.start)
                .fill_(1.0);
        }
        tch::no_grad(|| {
            let _ = fc.shallow_clone().g_mul_(&keep.view([1, -1]));
        });
    }

    #[test]
    fn a_policy_that_ignores_the_image_has_no_saliency() {
        let nets = networks(ModelKind::Sac);
        read_only(&nets, None);
        let (image, vector) = observation();
        let (grid, map) =
            perturbation_saliency(&nets, &image, &vector, None, &Perturbation::default());
        assert_eq!(grid.size(), [16, 16]);
        assert_eq!(map.size(), [32, 32]);
        assert_eq!(map.abs().max().double_value(&[]), 0.0);
        // The same network reading the image does see it.
        let reading = networks(ModelKind::Sac);
        let (_, map) =
            perturbation_saliency(&reading, &image, &vector, None, &Perturbation::default());
        assert!(map.max().double_value(&[]) > 0.0);
    }

    #[test]
    fn a_policy_that_reads_one_region_peaks_there() {
        for kind in [ModelKind::Sac, ModelKind::Cognition] {
            let nets = networks(kind);
            // Map cells rows 1-2, columns 5-6: input rows 1-11 and columns 17-27 (each cell
            // sees 4i-3..4i+3).
            read_only(&nets, Some((1..3, 5..7)));
            let (image, vector) = observation();
            let mut window = action::memory_window(&nets.model, 1);
            if let Some(window) = window.as_mut() {
                // A past to start from: the perturbations must use it, not an empty one.
                tch::no_grad(|| {
                    let _ = nets.step_features(
                        Some(&image.unsqueeze(0)),
                        &vector.unsqueeze(0),
                        Some(window),
                    );
                });
            }
            let (_, map) = perturbation_saliency(
                &nets,
                &image,
                &vector,
                window.as_ref(),
                &Perturbation::default(),
            );
            let peak = map.argmax(None, false).int64_value(&[]);
            let (row, column) = (peak / 32, peak % 32);
            assert!(
                (1..=11).contains(&row) && (17..=27).contains(&column),
                "{kind:?}: peak at {row}, {column}"
            );
            // Far from the region (8 pixels beyond it and more) the scores vanish.
            let far = map
                .narrow(0, 20, 12)
                .max()
                .double_value(&[])
                .max(map.narrow(1, 0, 9).max().double_value(&[]));
            assert!(far < 1e-3 * map.max().double_value(&[]), "{kind:?}: {far}");
        }
    }

    #[test]
    fn the_drawn_attention_is_the_mask_of_the_acting_forward_pass() {
        let nets = networks(ModelKind::Vacm);
        let (image, vector) = observation();
        let second = Tensor::randint(255, [32, 32, 3], (Kind::Uint8, tch::Device::Cpu));
        let mut explained_window = action::memory_window(&nets.model, 1).unwrap();
        let mut acting_window = action::memory_window(&nets.model, 1).unwrap();
        for frame in [&image, &second] {
            let explained = explain_step(
                &nets,
                frame,
                &vector,
                Some(&mut explained_window),
                &Perturbation::default(),
            );
            // Acting on the same frames from the same memory.
            let step = tch::no_grad(|| {
                nets.step_features(
                    Some(&frame.unsqueeze(0)),
                    &vector.unsqueeze(0),
                    Some(&mut acting_window),
                )
            });
            let mask = step.spatial_mask.unwrap();
            assert_eq!(explained.map.size(), [32, 32]);
            let expected = upsample(&mask, 32, 32);
            assert_eq!(
                (&explained.map - &expected).abs().max().double_value(&[]),
                0.0
            );
            // Bilinear by 4: the 2 x 2 pixels around cell (3, 5)'s centre average its 3 x 3
            // neighbourhood with weights 1/16, 7/8, 1/16 along each axis.
            let weights = Tensor::from_slice(&[0.0625f32, 0.875, 0.0625]);
            let neighbourhood = mask.get(0).get(0).narrow(0, 2, 3).narrow(1, 4, 3);
            let expected_mean = (weights.unsqueeze(1) * weights.unsqueeze(0) * neighbourhood)
                .sum(Kind::Float)
                .double_value(&[]);
            let around = explained.map.narrow(0, 13, 2).narrow(1, 21, 2);
            let mean = around.mean(Kind::Float).double_value(&[]);
            assert!(
                (mean - expected_mean).abs() < 1e-5,
                "{mean} vs {expected_mean}"
            );
            let context = explained.context.unwrap();
            assert!(context.allclose(&step.context_weights.unwrap(), 0.0, 0.0, false));
            let action = nets.actor.deterministic(&step.z);
            assert!(explained.squashed.allclose(&action, 0.0, 0.0, false));
        }
    }

    #[test]
    fn masks_peak_at_their_grid_point_and_blur_keeps_a_flat_image() {
        let (m, grid) = masks(32, 32, 2, 2.0);
        assert_eq!(grid, [16, 16]);
        assert_eq!(m.size(), [256, 32, 32]);
        // Mask 17 is grid point (1, 1): pixel (2, 2), where it is 1.
        assert!((m.double_value(&[17, 2, 2]) - 1.0).abs() < 1e-6);
        assert!(m.double_value(&[17, 2, 4]) < m.double_value(&[17, 2, 3]));
        let flat = Tensor::full([1, 32, 32, 3], 100.0, (Kind::Float, tch::Device::Cpu));
        assert!((blur(&flat, 1.2) - &flat).abs().max().double_value(&[]) < 1e-3);
        let steps = strip_steps(&[], 80).unwrap();
        assert_eq!(steps, vec![0, 11, 22, 33, 45, 56, 67, 79]);
        assert!(strip_steps(&[80], 80)
            .unwrap_err()
            .to_string()
            .contains("0-79"));
    }
}
