//! The learner against the mock env service (`vacm/Mock-v0`) over real gRPC on loopback:
//! each model learns, a killed worker is reconnected, a run resumes from its checkpoint.
//!
//! The mock's reward is only earned by reading the image: a random policy scores a
//! success of 11/30 on it, the best policy that ignores the image 0.5 (`BLIND_OPTIMUM`, in
//! `envserver/envserver/mock_env.py`), one that reads the square up to 1.0. A model that
//! clears the blind optimum by a margin has learnt to read pixels.

use std::ffi::OsStr;
use std::io::{BufRead, BufReader, Read};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use serde_json::Value;

/// The best success of a policy that ignores the image (a = 0.5 everywhere).
const BLIND_OPTIMUM: f64 = 0.5;
/// How far above the blind optimum a model must score to count as reading its pixels: the
/// final evaluation's 8 episodes x 80 steps put a blind policy's mean within about 0.01 of
/// 0.5 (the per-step success has a standard deviation of about 0.2), so 0.05 is over five
/// standard errors. (Seed 1 measured 0.63-0.69 for the four models.)
const SEEING_MARGIN: f64 = 0.05;
/// vacm/Mock-v0's episode length by default (envserver.valve_env.EPISODE_STEPS).
const MOCK_EPISODE_STEPS: u64 = 80;

fn python() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../.venv/bin/python")
}

fn scratch(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("vacm-it-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// Settings that make the mock learnable in a couple of thousand steps.
const FAST: &[&str] = &[
    // One torch thread: tests run two at a time beside their workers, and more threads
    // than cores only wait on each other.
    "--set",
    "run.torch_threads=1",
    "--set",
    "sac.warmup_steps=300",
    "--set",
    "sac.batch=64",
    "--set",
    "sac.sequence=16",
    "--set",
    "run.max_lead_steps=100",
    "--set",
    "sac.gamma=0.5",
    "--set",
    "sac.critic_lr=0.001",
    "--set",
    "sac.actor_lr=0.001",
    "--set",
    "run.eval_every=0",
    "--no-progress",
];

/// For tests of the flow rather than of learning (workers lost and back, `vacm
/// reproduce`'s bookkeeping): a tenth of FAST's updates, which are most of a run's time.
const FEW_UPDATES: &[&str] = &["--set", "sac.updates_per_step=0.1"];

fn vacm(args: &[&str]) -> std::process::Output {
    Command::new(env!("CARGO_BIN_EXE_vacm"))
        .args(args)
        .env("VACM_PYTHON", python())
        .env("RUST_LOG", "info")
        .output()
        .expect("vacm runs")
}

fn records(run: &Path, kind: &str) -> Vec<Value> {
    std::fs::read_to_string(run.join("metrics.jsonl"))
        .unwrap_or_default()
        .lines()
        .filter_map(|l| serde_json::from_str::<Value>(l).ok())
        .filter(|v| v["kind"] == kind)
        .collect()
}

/// The stderr of a command that must have failed.
fn refusal(output: &std::process::Output) -> String {
    assert!(
        !output.status.success(),
        "succeeded where it should have been refused: {}",
        String::from_utf8_lossy(&output.stdout)
    );
    String::from_utf8_lossy(&output.stderr).into_owned()
}

fn summary(output: &std::process::Output) -> Value {
    let stdout = String::from_utf8_lossy(&output.stdout);
    assert!(
        output.status.success(),
        "vacm failed: {}\n{stdout}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(&stdout).expect("a JSON summary on stdout")
}

/// `vacm train` of `model` on one local mock worker of 4 envs, with the FAST settings.
fn train_on_mock(model: &str, steps: u64, out: &Path, extra: &[&str]) -> std::process::Output {
    let steps = steps.to_string();
    let common = [
        "train",
        "--model",
        model,
        "--env",
        "vacm/Mock-v0",
        "--steps",
        &steps,
        "--workers",
        "1",
        "--envs-per-worker",
        "4",
        "--out",
        out.to_str().unwrap(),
    ];
    vacm(&[&common[..], FAST, extra].concat())
}

fn trains_and_reads_pixels(model: &str) {
    let out = scratch(model);
    // SAC's run also keeps an average of its policy and its checkpoints (neither changes
    // training), for `vacm eval --averaged` and `--snapshot`.
    let kept: &[&str] = if model == "sac" {
        &[
            "--set",
            "sac.policy_average=0.01",
            "--set",
            "run.keep_checkpoints=true",
            "--set",
            "run.checkpoint_every=1000",
            // The mock's own scene, asked for explicitly: an option the env accepts, for
            // the evaluation's resets and the training's (both checked in one session).
            "--eval-reset-option",
            "scenario=base",
            "--train-reset-option",
            "scenario=base",
        ]
    } else if model == "vision" {
        // The env declares its training resets' options; the learner sends them unasked.
        &[
            "--env-option",
            r#"training_reset_options={"scenario": "base"}"#,
        ]
    } else {
        &[]
    };
    let output = train_on_mock(model, 2500, &out, &[&["--seed", "1"], kept].concat());
    // Logs to a pipe carry no terminal colour codes.
    assert!(!output.stderr.contains(&0x1b), "colour codes in piped logs");
    let summary = summary(&output);
    let success = summary["eval_success"]
        .as_f64()
        .expect("a final evaluation");
    eprintln!("{model}: deterministic success {success:.3} on the mock");
    assert!(
        success > BLIND_OPTIMUM + SEEING_MARGIN,
        "{model}: deterministic success {success:.3} does not clear the blind optimum \
         ({BLIND_OPTIMUM}) by {SEEING_MARGIN}: it has not learnt to read the image"
    );
    assert!(summary["updates"].as_u64().unwrap() > 1000);
    // The final evaluation played run.eval_episodes (default 8) episodes: 2 batches of K = 4.
    let evals = records(&out, "eval");
    assert_eq!(evals.last().expect("an eval record")["episodes"], 8.0);
    // Its weights are the run's best policy (the only evaluation of the run), kept in best/.
    let best: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("best/best.json")).unwrap())
            .unwrap();
    assert_eq!(best["success"].as_f64(), Some(success));
    assert_eq!(summary["best_eval"]["success"].as_f64(), Some(success));
    assert!(out.join("best/model.safetensors").exists());
    // The run recorded what it needs to be reproduced.
    let config = std::fs::read_to_string(out.join("config.toml")).unwrap();
    assert!(config.contains(&format!("kind = \"{model}\"")) && config.contains("seed = 1"));
    // The options the training resets carried: the run's own (SAC's), which win over the
    // env's for their key, else the env's declared ones, joined under them.
    let recorded: toml::Value = toml::from_str(&config).unwrap();
    let train_options = recorded["run"]["train_reset_options"].as_array().unwrap();
    let train_options: Vec<&str> = train_options.iter().map(|o| o.as_str().unwrap()).collect();
    match model {
        "sac" => {
            assert!(config.contains(r#"eval_reset_options = ["scenario=base"]"#));
            assert_eq!(train_options, ["scenario=base"]);
        }
        "vision" => assert_eq!(train_options, [r#"scenario="base""#]),
        _ => assert!(train_options.is_empty(), "{train_options:?}"),
    }
    let run: Value = serde_json::from_str(
        std::fs::read_to_string(out.join("runs.jsonl"))
            .unwrap()
            .lines()
            .next()
            .unwrap(),
    )
    .unwrap();
    assert!(run["code_version"].as_str().unwrap().starts_with("0.1.0"));
    assert!(!records(&out, "train").is_empty() && !records(&out, "episode").is_empty());
    assert!(std::fs::read_dir(out.join("tensorboard")).unwrap().count() == 1);
    evaluates_on_held_out_seeds(model, &out);
    if model == "sac" {
        scores_an_average_and_a_shorter_budget(&out);
        chooses_a_policy_on_validation_episodes(&out);
        diagnoses_several_episodes_under_other_env_options(&out);
    }
    explains_an_episode(model, &out);
    let _ = std::fs::remove_dir_all(out);
}

/// `vacm saliency` of the kept policy: a strip, a GIF and the maps of one episode, the
/// kind of map the model calls for, and the same maps twice.
fn explains_an_episode(model: &str, out: &Path) {
    let run = out.to_str().unwrap();
    let explain = || {
        let output = vacm(&[
            "saliency",
            "--run",
            run,
            "--scenario",
            "object_change",
            "--episode-seed",
            "7",
            // A coarser perturbation grid than the default (stride 2): a quarter of the
            // perturbed frames, the same code.
            "--stride",
            "4",
        ]);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        let stem = out.join("saliency/saliency-object_change-seed7");
        assert!(std::fs::metadata(stem.with_extension("png")).unwrap().len() > 1000);
        assert!(std::fs::metadata(stem.with_extension("gif")).unwrap().len() > 1000);
        serde_json::from_str::<Value>(
            &std::fs::read_to_string(stem.with_extension("json")).unwrap(),
        )
        .unwrap()
    };
    let first = explain();
    let episode = &first["runs"][0];
    assert_eq!(episode["model"], model);
    let spatial = model == "vision" || model == "vacm";
    assert_eq!(
        episode["kind"],
        if spatial {
            "spatial_attention"
        } else {
            "perturbation"
        }
    );
    let steps = episode["steps"].as_array().unwrap();
    assert!(!steps.is_empty());
    // The maps' own resolutions: the 8 x 8 mask, or the perturbation grid of --stride 4
    // over the 32 x 32 frame (8 x 8 as well, but from the stride).
    let side = 8;
    assert_eq!(steps[0]["map_hw"], serde_json::json!([side, side]));
    assert_eq!(steps[0]["map"].as_array().unwrap().len(), side * side);
    let memory = model == "cognition" || model == "vacm";
    assert_eq!(steps[0]["context"].is_array(), memory);
    // What a replay needs (envserver.segmentation): the env, its options, the seed, and a
    // checksum of every frame (frames change as the square moves).
    assert_eq!(episode["episode_seed"], 7);
    assert!(episode["env"].as_str().unwrap().contains("Mock"));
    assert!(episode["env_options"].is_array());
    let checksums: std::collections::HashSet<u64> = steps
        .iter()
        .map(|s| s["frame_crc32c"].as_u64().unwrap())
        .collect();
    assert!(checksums.len() > 1, "{model}: one checksum for every frame");
    // A policy that reads the square looks at the image: its map is not flat.
    let values: Vec<f64> = steps
        .iter()
        .flat_map(|s| {
            s["map"]
                .as_array()
                .unwrap()
                .iter()
                .map(|v| v.as_f64().unwrap())
        })
        .collect();
    let (lo, hi) = values
        .iter()
        .fold((f64::MAX, f64::MIN), |(a, b), &v| (a.min(v), b.max(v)));
    assert!(hi > lo, "{model}: a flat map");
    // Same run, same episode: the same maps. Not bit for bit: on AMX machines bfloat16
    // kernels may round differently from one process to the next, which shows in the
    // perturbation maps' near-zero cells (~1e-15); anything else must agree closely.
    let again = explain();
    let gap = largest_gap(&again["runs"], &first["runs"]);
    assert!(
        gap <= 1e-6,
        "{model}: the same episode's maps differ by {gap}"
    );
}

/// The largest difference between the numbers of two JSON values of the same shape
/// (infinite where the shapes or any non-number differ).
fn largest_gap(a: &Value, b: &Value) -> f64 {
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => (x.as_f64().unwrap() - y.as_f64().unwrap()).abs(),
        (Value::Array(x), Value::Array(y)) if x.len() == y.len() => x
            .iter()
            .zip(y)
            .map(|(x, y)| largest_gap(x, y))
            .fold(0.0, f64::max),
        (Value::Object(x), Value::Object(y)) if x.len() == y.len() => x
            .iter()
            .map(|(k, v)| y.get(k).map_or(f64::INFINITY, |w| largest_gap(v, w)))
            .fold(0.0, f64::max),
        _ if a == b => 0.0,
        _ => f64::INFINITY,
    }
}

/// `vacm eval` of the kept policy: every scenario, the same numbers twice, still reading
/// pixels on seeds training never used, and an unknown scenario refused by name.
fn evaluates_on_held_out_seeds(model: &str, out: &Path) {
    let run = out.to_str().unwrap();
    let eval = |extra: &[&str]| {
        let mut args = vec!["eval", "--run", run, "--episodes", "8"];
        args.extend_from_slice(extra);
        vacm(&args)
    };
    let output = eval(&[]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let read = || -> Value {
        serde_json::from_str(&std::fs::read_to_string(out.join("eval/best.json")).unwrap()).unwrap()
    };
    let first = read();
    // The machine's part in the numbers is recorded with them.
    assert!(
        matches!(first["precision"].as_str(), Some("float32" | "bfloat16"))
            && !first["cpu"].as_str().unwrap_or_default().is_empty(),
        "{first}"
    );
    let scenarios = first["scenarios"].as_object().unwrap();
    assert_eq!(scenarios.len(), 4, "{first}"); // base and the three changes
    for (scenario, result) in scenarios {
        let success = result["success_mean"].as_f64().unwrap();
        assert_eq!(result["episodes"], 8);
        assert!(
            (0.0..=1.0).contains(&success),
            "{model} on {scenario}: {success}"
        );
    }
    // On the scene it was trained on, the policy still reads the square on new seeds (the
    // visual changes may well break it: training never saw them).
    let base = scenarios["base"]["success_mean"].as_f64().unwrap();
    assert!(
        base > BLIND_OPTIMUM,
        "{model} on held-out base seeds: {base:.3}"
    );
    let csv = std::fs::read_to_string(out.join("eval/best.csv")).unwrap();
    assert_eq!(csv.lines().count(), 1 + 4 * 8);
    let seed: i64 = csv
        .lines()
        .nth(1)
        .unwrap()
        .split(',')
        .nth(2)
        .unwrap()
        .parse()
        .unwrap();
    assert!(
        seed >= 1 << 62,
        "held-out seeds lie in [2^62, 2^62 + 2^61): {seed}"
    );
    // Spread over two workers, batch by batch: the same episodes, the same numbers.
    let spread = eval(&["--workers", "2"]);
    assert!(
        spread.status.success(),
        "{}",
        String::from_utf8_lossy(&spread.stderr)
    );
    assert_eq!(
        read()["scenarios"],
        first["scenarios"],
        "same run, same seed: same numbers"
    );
    assert_eq!(
        std::fs::read_to_string(out.join("eval/best.csv")).unwrap(),
        csv,
        "two workers played other episodes, or scored them otherwise"
    );
    let refused = eval(&["--scenarios", "fog"]);
    assert!(refusal(&refused).contains("unknown scenario \"fog\""));
    // On workers of 2 envs instead of 4: the same base episodes, scored alike (each env's
    // actions are its own, whatever its batch).
    let base_csv = |name: &str| -> Vec<String> {
        std::fs::read_to_string(out.join(format!("eval/{name}.csv")))
            .unwrap()
            .lines()
            .filter(|line| line.starts_with("base,"))
            .map(String::from)
            .collect()
    };
    let on_four = base_csv("best");
    let halves = eval(&["--envs", "2", "--scenarios", "base"]);
    assert!(
        halves.status.success(),
        "{}",
        String::from_utf8_lossy(&halves.stderr)
    );
    assert_eq!(
        base_csv("best"),
        on_four,
        "{model}: a batch of 2 envs scored otherwise"
    );
    // With --action-noise: its own file, the noise recorded, and a bad one refused by name.
    let noisy = eval(&["--scenarios", "base", "--action-noise", "0.001"]);
    assert!(
        noisy.status.success(),
        "{}",
        String::from_utf8_lossy(&noisy.stderr)
    );
    let noise: Value = serde_json::from_str(
        &std::fs::read_to_string(out.join("eval/best-noise1e-3.json")).unwrap(),
    )
    .unwrap();
    assert_eq!(noise["action_noise"].as_f64(), Some(0.001));
    assert_eq!(base_csv("best-noise1e-3").len(), 8);
    let refused = eval(&["--action-noise", "1.5"]);
    assert!(refusal(&refused).contains("--action-noise 1.5"));
}

/// `vacm eval --averaged` and `--snapshot STEPS`: the policy's average and an earlier
/// budget's policy, each filed under its own name; a snapshot not kept is refused by name.
/// `vacm diagnose --episodes 2 --env-option ...`: one diagnosis per episode, each with its
/// own reset seed, played by a worker with the extra option (here a shorter episode).
fn diagnoses_several_episodes_under_other_env_options(out: &Path) {
    let json = out.join("diagnose-two.json");
    let worker_logs = || -> Vec<(std::ffi::OsString, u64)> {
        let mut logs: Vec<_> = std::fs::read_dir(out.join("eval/workers"))
            .map(|dir| {
                dir.filter_map(|e| e.ok())
                    .map(|e| (e.file_name(), e.metadata().unwrap().len()))
                    .collect()
            })
            .unwrap_or_default();
        logs.sort();
        logs
    };
    let logs_before = worker_logs();
    let document = diagnose_two_short_episodes(out, &json, &[]);
    assert!(
        document["env_options"]
            .as_array()
            .unwrap()
            .contains(&Value::from("episode_steps=12")),
        "{document}"
    );
    let diagnoses = document["diagnoses"].as_array().unwrap();
    let labels: Vec<&str> = diagnoses
        .iter()
        .map(|d| d["label"].as_str().unwrap())
        .collect();
    assert_eq!(labels, ["last#0", "last#1"]);
    assert_ne!(diagnoses[0]["reset_seed"], diagnoses[1]["reset_seed"]);
    for diagnosis in diagnoses {
        assert_eq!(diagnosis["steps"].as_array().unwrap().len(), 12);
    }
    // With --out the worker's log goes beside the JSON, and the run's own logs (of the
    // `vacm eval`s before) are as they were.
    assert!(out.join("diagnose-two.workers").is_dir());
    assert_eq!(worker_logs(), logs_before);
    let refused = vacm(&[
        "diagnose",
        "--run",
        out.to_str().unwrap(),
        "--episodes",
        "0",
    ]);
    assert!(refusal(&refused).contains("--episodes must be at least 1"));
    diagnoses_explored_episodes(out);
}

/// `vacm diagnose --run OUT --episodes 2 --env-option episode_steps=12 --out JSON EXTRA...`,
/// which must succeed: its JSON.
fn diagnose_two_short_episodes(out: &Path, json: &Path, extra: &[&str]) -> Value {
    let mut args = vec![
        "diagnose",
        "--run",
        out.to_str().unwrap(),
        "--episodes",
        "2",
        "--env-option",
        "episode_steps=12",
        "--out",
        json.to_str().unwrap(),
    ];
    args.extend_from_slice(extra);
    let output = vacm(&args);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    serde_json::from_str(&std::fs::read_to_string(json).unwrap()).unwrap()
}

/// `vacm diagnose --explore color=1 --explore-scale 2`: the policy's Gaussian with pink
/// noise, a stream per episode, so the actions taken are not the squashed means and two
/// episodes differ.
fn diagnoses_explored_episodes(out: &Path) {
    let json = out.join("diagnose-explored.json");
    let extra = ["--explore", "color=1", "--explore-scale", "2"];
    let document = diagnose_two_short_episodes(out, &json, &extra);
    assert!(
        document["explore"]
            .as_str()
            .unwrap()
            .starts_with("Colored { beta: 1.0"),
        "{}",
        document["explore"]
    );
    assert_eq!(document["explore_scale"], 2.0);
    // The noise each step drew, recovered from the action taken (squashed) and the
    // policy's Gaussian at that observation: action = tanh(mean + std * eps).
    let noise = |episode: usize| -> Vec<f64> {
        let mut drawn = vec![];
        for step in document["diagnoses"][episode]["steps"].as_array().unwrap() {
            let floats = |key: &str| -> Vec<f64> {
                step[key]
                    .as_array()
                    .unwrap()
                    .iter()
                    .map(|v| v.as_f64().unwrap())
                    .collect()
            };
            let (action, mean, log_std) = (floats("action"), floats("mean"), floats("log_std"));
            for ((a, m), s) in action.iter().zip(&mean).zip(&log_std) {
                if a.abs() < 0.999 {
                    drawn.push((a.atanh() - m) / s.exp());
                }
            }
        }
        drawn
    };
    let (first, second) = (noise(0), noise(1));
    assert!(
        first.len() > 12 * 6 / 2,
        "most actions unsaturated: {}",
        first.len()
    );
    // --explore-scale 2: draws of standard deviation 2, so a mean |eps| near 1.6 (pink
    // noise over 12 steps is correlated, hence the wide band); without the noise it is 0.
    let mean_abs = first.iter().map(|e| e.abs()).sum::<f64>() / first.len() as f64;
    assert!((0.5..4.0).contains(&mean_abs), "mean |eps| {mean_abs}");
    let apart = first
        .iter()
        .zip(&second)
        .map(|(a, b)| (a - b).abs())
        .sum::<f64>()
        / first.len().min(second.len()) as f64;
    assert!(apart > 0.2, "two episodes, one noise stream: {apart}");
    let refused = vacm(&[
        "diagnose",
        "--run",
        out.to_str().unwrap(),
        "--explore",
        "pink",
    ]);
    assert!(refusal(&refused).contains("expected white, ar1=RHO, color=BETA or run"));
}

/// `vacm select`: every candidate played on the validation stream, the best chosen, and
/// only the choice scored on the held-out one.
fn chooses_a_policy_on_validation_episodes(out: &Path) {
    let run = out.to_str().unwrap();
    let output = vacm(&[
        "select",
        "--run",
        run,
        "--before",
        "1500,500",
        "--episodes",
        "4",
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    let read = |name: &str| -> Value {
        let path = out.join(format!("eval/{name}.json"));
        serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap()
    };
    let selection = read("selection");
    let candidates = selection["candidates"].as_array().unwrap();
    // The first checkpoints at or past 1000 and 2000 env steps, then the final policy.
    assert_eq!(candidates.len(), 3, "{selection}");
    let steps: Vec<u64> = candidates
        .iter()
        .map(|c| c["env_steps"].as_u64().unwrap())
        .collect();
    assert!(
        steps[0] >= 1000 && steps[1] >= 2000 && steps[1] < steps[2],
        "{steps:?}"
    );
    assert_eq!(candidates[2]["policy"], "last");
    let best = candidates
        .iter()
        .map(|c| c["validation_success"].as_f64().unwrap())
        .fold(f64::MIN, f64::max);
    let chosen = candidates
        .iter()
        .find(|c| c["env_steps"] == selection["chosen_env_steps"])
        .unwrap();
    assert_eq!(chosen["validation_success"].as_f64(), Some(best));
    // Each candidate's episodes came from the validation stream, under the noise.
    let validation = read(&format!(
        "validation-{}",
        candidates[0]["policy"].as_str().unwrap()
    ));
    assert_eq!(validation["seed_range"], "5000000 onwards (--first-seed)");
    assert_eq!(validation["action_noise"], 1e-4);
    // The choice's weights are the run's `selected/`, which names the checkpoint.
    let kept: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("selected/selected.json")).unwrap())
            .unwrap();
    assert_eq!(kept["source"], chosen["policy"], "{kept}");
    assert_eq!(kept["env_steps"], selection["chosen_env_steps"], "{kept}");
    // The choice alone is scored on the held-out stream: one deterministic episode (a
    // batch of K = 4) and the noisy ones, filed as `selected`, played from `selected/`.
    for (scored, noise) in [("selected", 0.0), ("selected-noise1e-4", 1e-4)] {
        let result = read(scored);
        assert!(result["seed_range"]
            .as_str()
            .unwrap()
            .starts_with("held-out"));
        assert_eq!(result["policy"], "selected", "{result}");
        assert_eq!(result["action_noise"], noise, "{result}");
        assert_eq!(result["scenarios"]["base"]["episodes"], 4);
    }
}

fn scores_an_average_and_a_shorter_budget(out: &Path) {
    let run = out.to_str().unwrap();
    let mut kept: Vec<u64> = std::fs::read_dir(out.join("snapshots"))
        .expect("run.keep_checkpoints kept copies")
        .filter_map(|e| e.ok()?.file_name().to_str()?.parse().ok())
        .collect();
    kept.sort_unstable();
    assert!(
        kept.len() >= 2,
        "checkpoints every 1000 env steps: {kept:?}"
    );
    let first = kept[0].to_string();
    let base = |name: &str| -> f64 {
        let path = out.join(format!("eval/{name}.json"));
        let json: Value = serde_json::from_str(&std::fs::read_to_string(&path).unwrap()).unwrap();
        assert_eq!(json["policy"], name, "{json}");
        json["scenarios"]["base"]["success_mean"].as_f64().unwrap()
    };
    for (extra, name) in [
        (vec!["--averaged"], "averaged".to_string()),
        (vec!["--snapshot", &first], format!("snapshot-{first}")),
        (
            vec!["--snapshot", &first, "--averaged"],
            format!("snapshot-{first}-averaged"),
        ),
    ] {
        let mut args = vec![
            "eval",
            "--run",
            run,
            "--scenarios",
            "base",
            "--episodes",
            "4",
        ];
        args.extend(extra);
        let output = vacm(&args);
        assert!(
            output.status.success(),
            "{}",
            String::from_utf8_lossy(&output.stderr)
        );
        assert!((0.0..=1.0).contains(&base(&name)), "{name}");
    }
    // The average over the last ~100 updates reads the square as the final weights do.
    assert!(
        base("averaged") > BLIND_OPTIMUM,
        "averaged: {}",
        base("averaged")
    );
    let refused = vacm(&[
        "eval",
        "--run",
        run,
        "--snapshot",
        "7",
        "--scenarios",
        "base",
    ]);
    let stderr = refusal(&refused);
    assert!(
        stderr.contains("no snapshot at 7 env steps") && stderr.contains(&first),
        "{stderr}"
    );
}

#[test]
fn sac_learns_the_mock() {
    trains_and_reads_pixels("sac");
}

#[test]
fn vision_model_learns_the_mock() {
    trains_and_reads_pixels("vision");
}

#[test]
fn cognition_model_learns_the_mock() {
    trains_and_reads_pixels("cognition");
}

#[test]
fn vacm_learns_the_mock() {
    trains_and_reads_pixels("vacm");
}

/// The learner reads whatever shape the env serves: the mock's square as a plain image Box
/// (no vector) and as a plain vector Box (no image, its position in the first two
/// entries), each learnt from only that input (the blind optimum holds for every shape);
/// rendered and stacked frames (C = 9); an env without scenarios or success; and a model
/// that needs an image is refused on an env without one.
#[test]
fn the_learner_trains_every_shape_the_server_serves() {
    for (observation, steps, model) in [("image", 2500, "sac"), ("vector", 2000, "cognition")] {
        let out = scratch(&format!("shape-{observation}"));
        let option = format!("observation={observation}");
        let output = train_on_mock(
            model,
            steps,
            &out,
            &["--seed", "1", "--env-option", option.as_str()],
        );
        let success = summary(&output)["eval_success"]
            .as_f64()
            .expect("a final evaluation");
        eprintln!("{model} on the {observation}-only mock: deterministic success {success:.3}");
        assert!(
            success > BLIND_OPTIMUM + SEEING_MARGIN,
            "{model} on the {observation}-only mock: success {success:.3} does not clear the \
             blind optimum ({BLIND_OPTIMUM}) by {SEEING_MARGIN}"
        );
        let _ = std::fs::remove_dir_all(out);
    }
    // The server renders, stacks and repeats by env options: the vector mock served from
    // its rendered frames, three stacked (C = 9), trains and evaluates end to end.
    let out = scratch("shape-stacked");
    let stacked = train_on_mock(
        "vision",
        600,
        &out,
        &[
            "--env-option",
            "observation=vector",
            "--env-option",
            "pixels=32",
            "--env-option",
            "frame_stack=3",
        ],
    );
    let success = summary(&stacked)["eval_success"].as_f64();
    assert!(
        success.is_some_and(|s| (0.0..=1.0).contains(&s)),
        "{success:?}"
    );
    let stderr = String::from_utf8_lossy(&stacked.stderr);
    assert!(
        stderr.contains("[32, 32, 9]"),
        "the learner saw another image: {stderr}"
    );
    let _ = std::fs::remove_dir_all(out);
    // An env with neither scenarios nor success (Pendulum-v1, from states): trained, then
    // scored by episode return on its one scene.
    let out = scratch("shape-pendulum");
    let run = out.to_str().unwrap();
    let trained = vacm(&[
        "train",
        "--env",
        "Pendulum-v1",
        "--model",
        "sac",
        "--steps",
        "400",
        "--workers",
        "1",
        "--envs-per-worker",
        "2",
        "--out",
        run,
        "--set",
        "sac.warmup_steps=200",
        "--set",
        "run.eval_every=0",
        "--set",
        "run.eval_episodes=2",
        "--no-progress",
    ]);
    let final_return = summary(&trained)["eval_success"].as_f64().unwrap();
    assert!((-2000.0..0.0).contains(&final_return), "{final_return}");
    let scored = vacm(&["eval", "--run", run, "--policy", "last", "--episodes", "2"]);
    assert!(
        scored.status.success(),
        "{}",
        String::from_utf8_lossy(&scored.stderr)
    );
    let table = String::from_utf8_lossy(&scored.stdout);
    assert!(
        table.contains("default") && table.contains("return"),
        "{table}"
    );
    let last: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("eval/last.json")).unwrap())
            .unwrap();
    assert_eq!(last["measure"], "return");
    assert!(
        last["scenarios"]["default"]["success_mean"]
            .as_f64()
            .unwrap()
            < 0.0
    );
    // Another tool's episodes: the reset seeds asked for, in order.
    std::fs::remove_dir_all(out.join("eval/workers")).unwrap(); // the first eval's log
    let named = out.join("named");
    let scored = vacm(&[
        "eval",
        "--run",
        run,
        "--policy",
        "last",
        "--episodes",
        "2",
        "--first-seed",
        "1000000",
        "--out",
        named.to_str().unwrap(),
    ]);
    assert!(
        scored.status.success(),
        "{}",
        String::from_utf8_lossy(&scored.stderr)
    );
    let csv = std::fs::read_to_string(named.with_extension("csv")).unwrap();
    let seeds: Vec<&str> = csv
        .lines()
        .skip(1)
        .map(|l| l.split(',').nth(2).unwrap())
        .collect();
    assert_eq!(seeds, ["1000000", "1000001"]);
    // With --out, the run folder is only read: the worker's log goes beside the output.
    assert!(named.with_extension("workers").is_dir());
    assert!(!out.join("eval/workers").exists());
    let _ = std::fs::remove_dir_all(out);
    // A model that attends over an image is refused clearly on an env that has none.
    let out = scratch("shape-vision-refused");
    let refused = train_on_mock("vision", 100, &out, &["--env-option", "observation=vector"]);
    let stderr = refusal(&refused);
    assert!(stderr.contains("observes none"), "{stderr}");
    let _ = std::fs::remove_dir_all(out);
    // Reset options the env refuses, of the evaluation's episodes or the training's, end
    // the run at its start, with the env's reason, not at every reset.
    for (which, option, key) in [("eval", "fog=1", "fog"), ("train", "mist=2", "mist")] {
        let out = scratch(&format!("{which}-reset-option-refused"));
        let flag = format!("--{which}-reset-option");
        let refused = train_on_mock("sac", 100, &out, &[flag.as_str(), option]);
        let stderr = refusal(&refused);
        assert!(
            stderr.contains(&format!("run.{which}_reset_options")) && stderr.contains(key),
            "{stderr}"
        );
        assert!(!out.join("checkpoint").exists());
        let _ = std::fs::remove_dir_all(out);
    }
}

/// A child process killed and reaped when dropped, so a failing assertion leaves no
/// worker or learner behind to compete with the next test for the cores.
struct Reaped(Child);

impl Reaped {
    /// Kills the process as a step of a test: it must still be there to kill.
    fn stop(&mut self) {
        self.0.kill().expect("the process is there to kill");
        self.0.wait().unwrap();
    }

    /// Waits for the process to end by itself and returns its status and stdout.
    fn output(mut self) -> std::process::Output {
        let mut stdout = Vec::new();
        if let Some(mut pipe) = self.0.stdout.take() {
            pipe.read_to_end(&mut stdout).unwrap();
        }
        let status = self.0.wait().unwrap();
        std::process::Output {
            status,
            stdout,
            stderr: Vec::new(),
        }
    }
}

impl Drop for Reaped {
    fn drop(&mut self) {
        // Already ended or reaped is fine here: this only makes sure it is gone.
        let _ = self.0.kill();
        let _ = self.0.wait();
    }
}

/// A worker process of our own, on a fixed port.
fn start_worker(port: u16) -> Reaped {
    start_mock_worker(port, 4, &[])
}

/// A mock worker of `num_envs` envs on `port`, with extra environment variables.
fn start_mock_worker(port: u16, num_envs: usize, env: &[(&str, &OsStr)]) -> Reaped {
    let mut child = Command::new(python())
        .args(["-m", "envserver", "serve", "--env", "vacm/Mock-v0"])
        .args([
            "--num-envs",
            &num_envs.to_string(),
            "--port",
            &port.to_string(),
        ])
        .envs(env.iter().copied())
        .stdout(Stdio::piped())
        .stderr(Stdio::null())
        .spawn()
        .expect("worker starts");
    let mut line = String::new();
    BufReader::new(child.stdout.as_mut().unwrap())
        .read_line(&mut line)
        .unwrap();
    assert!(line.starts_with("listening on"), "{line}");
    Reaped(child)
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .unwrap()
        .local_addr()
        .unwrap()
        .port()
}

#[test]
fn a_killed_worker_is_reconnected_and_training_goes_on() {
    // Kill the worker once training is under way, and bring it back.
    training_goes_on_through("reconnect", &[], |worker, port| {
        worker.stop();
        std::thread::sleep(Duration::from_secs(2));
        *worker = start_worker(port);
    });
}

#[test]
fn a_frozen_worker_is_dropped_after_the_deadline_and_used_again() {
    // SIGSTOP: the worker keeps its socket but answers nothing; the learner drops it after
    // run.worker_deadline_s and reconnects once it runs again (SIGCONT).
    training_goes_on_through(
        "frozen",
        &["--set", "run.worker_deadline_s=3"],
        |worker, _| {
            let pid = worker.0.id().to_string();
            let signal = |name: &str| {
                let status = Command::new("kill").args([name, &pid]).status().unwrap();
                assert!(status.success(), "kill {name} {pid}");
            };
            signal("-STOP");
            std::thread::sleep(Duration::from_secs(6));
            signal("-CONT");
        },
    );
}

/// A SAC run of 3000 env steps on one worker process, disrupted by `disrupt` once
/// training is under way: the run must finish, record a worker drop, and go on receiving
/// whole episodes afterwards.
fn training_goes_on_through(name: &str, extra: &[&str], disrupt: impl FnOnce(&mut Reaped, u16)) {
    let out = scratch(name);
    let port = free_port();
    let mut worker = start_worker(port);
    let address = format!("127.0.0.1:{port}");
    let learner = Reaped(
        Command::new(env!("CARGO_BIN_EXE_vacm"))
            .args([
                "train",
                "--model",
                "sac",
                "--env-addr",
                &address,
                "--steps",
                "3000",
                "--out",
                out.to_str().unwrap(),
            ])
            .args(FAST)
            .args(FEW_UPDATES)
            .args(extra)
            .env("VACM_PYTHON", python())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .unwrap(),
    );
    let deadline = Instant::now() + Duration::from_secs(600);
    while records(&out, "episode").len() < 10 {
        assert!(Instant::now() < deadline, "training did not start");
        std::thread::sleep(Duration::from_millis(200));
    }
    let disrupted_at = records(&out, "episode").last().unwrap()["env_steps"]
        .as_u64()
        .unwrap();
    assert!(
        disrupted_at < 2500,
        "the worker was disrupted too late ({disrupted_at} env steps) to test anything"
    );
    disrupt(&mut worker, port);
    let output = learner.output();
    worker.stop();
    let summary = summary(&output);
    assert!(summary["env_steps"].as_u64().unwrap() >= 3000, "{summary}");
    let events = records(&out, "worker");
    let dropped: Vec<&Value> = events.iter().filter(|e| e["event"] == "dropped").collect();
    assert!(
        !dropped.is_empty(),
        "no worker drop was recorded: {events:?}"
    );
    // Training went on in a later Session of the worker, with whole episodes only.
    let cut = dropped[0]["session"].as_u64().unwrap();
    let episodes = records(&out, "episode");
    assert!(episodes.iter().any(|e| e["session"].as_u64() > Some(cut)));
    assert!(episodes
        .iter()
        .all(|e| e["steps"].as_u64() == Some(MOCK_EPISODE_STEPS)));
    // Whole episodes kept arriving after the worker came back.
    let after: Vec<u64> = records(&out, "episode")
        .iter()
        .map(|e| e["env_steps"].as_u64().unwrap())
        .filter(|&s| s > disrupted_at + 400)
        .collect();
    assert!(
        after.len() >= 4,
        "only {} episodes after the reconnect",
        after.len()
    );
    let _ = std::fs::remove_dir_all(out);
}

#[test]
fn resume_continues_from_the_saved_step() {
    let out = scratch("resume");
    let first = train_on_mock("cognition", 1200, &out, &[]);
    let first = summary(&first);
    let saved: Value =
        serde_json::from_str(&std::fs::read_to_string(out.join("checkpoint/state.json")).unwrap())
            .unwrap();
    let saved_steps = saved["counters"]["env_steps"].as_u64().unwrap();
    let saved_updates = saved["counters"]["updates"].as_u64().unwrap();
    assert!(saved_steps >= 1200 && saved_updates > 0);
    assert_eq!(first["updates"].as_u64().unwrap(), saved_updates);
    // Without --resume the folder is refused: nothing stored is lost.
    let refused = vacm(&[
        "train",
        "--env",
        "vacm/Mock-v0",
        "--out",
        out.to_str().unwrap(),
        "--steps",
        "10",
    ]);
    assert!(refusal(&refused).contains("--resume"));
    let second = vacm(
        &[
            &[
                "train",
                "--resume",
                out.to_str().unwrap(),
                "--steps",
                "2000",
            ][..],
            &["--no-progress"],
        ]
        .concat(),
    );
    let second = summary(&second);
    let second_steps = second["env_steps"].as_u64().unwrap();
    let second_updates = second["updates"].as_u64().unwrap();
    assert!(second_steps >= 2000);
    assert!(second_updates > saved_updates);
    // The replay came back with the checkpoint (`RUN/replay/`): exactly the transitions it
    // covered. So no new warm-up: one update per env step from the start, less the actors'
    // lead (FAST: 100 steps), where a warm-up would have cost FAST's 300 env steps.
    let covered = saved["replay"]["transitions"].as_u64().unwrap();
    let restored = records(&out, "replay");
    assert_eq!(restored.len(), 1, "{restored:?}");
    assert!(covered > 0 && restored[0]["transitions"].as_u64() == Some(covered));
    assert!(
        second_updates > saved_updates + (second_steps - saved_steps - 300),
        "{second_updates} updates after resuming at {saved_steps} steps with {saved_updates}: \
         the resumed run warmed up again"
    );
    // Nor does it forgive what the stopped run was behind at its checkpoint (the learner
    // trails the actors by up to FAST's 100 steps): both end within that lead of the
    // budget, one update per env step past the warm-up, where a forgiven debt would add it.
    let behind = |steps: u64, updates: u64| steps as i64 - 300 - updates as i64;
    for (steps, updates) in [(saved_steps, saved_updates), (second_steps, second_updates)] {
        assert!(
            behind(steps, updates) <= 100 + 16,
            "{updates} updates at {steps} env steps (resumed at {saved_steps} with \
             {saved_updates}): more than the lead behind the budget"
        );
    }
    let runs = std::fs::read_to_string(out.join("runs.jsonl")).unwrap();
    assert_eq!(runs.lines().count(), 2);
    assert!(runs.lines().nth(1).unwrap().contains("\"resumed\":true"));
    // Episodes after the resume carry on from the saved step count.
    let steps: Vec<u64> = records(&out, "episode")
        .iter()
        .map(|e| e["env_steps"].as_u64().unwrap())
        .collect();
    let resumed_at = steps
        .iter()
        .position(|&s| s > saved_steps + 400)
        .expect("episodes after the resume");
    assert!(steps[resumed_at..].iter().all(|&s| s > saved_steps));
    let _ = std::fs::remove_dir_all(out);
}

/// `--train-arg`s for `vacm reproduce`: one mock worker of 4 envs, the FAST settings and
/// `extra` (without --no-progress, which reproduce adds itself).
fn reproduce_train_args(extra: &[&str]) -> Vec<String> {
    [
        "--env",
        "vacm/Mock-v0",
        "--workers",
        "1",
        "--envs-per-worker",
        "4",
    ]
    .iter()
    .chain(extra)
    .chain(FAST)
    .chain(FEW_UPDATES)
    .filter(|a| **a != "--no-progress")
    .map(|a| format!("--train-arg={a}"))
    .collect()
}

#[test]
fn reproduce_trains_evaluates_and_tabulates_then_skips_what_is_done() {
    let root = scratch("reproduce");
    let (runs, table, kept) = (root.join("runs"), root.join("table"), root.join("kept"));
    let train = reproduce_train_args(&[]);
    let reproduce = || {
        let mut args: Vec<&str> = vec![
            "reproduce",
            "--models",
            "sac,vacm",
            "--seeds",
            "0-1",
            "--steps",
            "600",
            "--parallel",
            "2",
            "--episodes",
            "4",
            "--runs",
            runs.to_str().unwrap(),
            "--out",
            table.to_str().unwrap(),
            "--keep",
            kept.to_str().unwrap(),
        ];
        args.extend(train.iter().map(String::as_str));
        let output = vacm(&args);
        assert!(
            output.status.success(),
            "{}\n{}",
            String::from_utf8_lossy(&output.stdout),
            String::from_utf8_lossy(&output.stderr)
        );
        String::from_utf8_lossy(&output.stdout).into_owned()
    };
    let first = reproduce();
    assert!(first.contains("4 runs, 0 kept in"), "{first}");
    assert!(first.contains("0 finished, 4 to train"), "{first}");
    let markdown = std::fs::read_to_string(table.join("table1.md")).unwrap();
    assert!(
        markdown.contains("| SAC |") && markdown.contains("| VACM |"),
        "{markdown}"
    );
    assert!(markdown.contains("SAC 2 (0, 1)"), "{markdown}");
    // Base: every run's final policy on 16 noisy base episodes, not its one episode.
    assert!(
        markdown.contains("mean of 16 episodes at action noise 1e-4"),
        "{markdown}"
    );
    assert!(table.join("table1.csv").exists() && table.join("table1.png").exists());
    assert!(table.join("curves.png").exists() && table.join("curves.csv").exists());
    // Scored: the policy `vacm select` chose in every run, on every scenario.
    assert!(markdown.contains("selected/ of each run"), "{markdown}");
    for run in ["sac-seed0", "sac-seed1", "vacm-seed0", "vacm-seed1"] {
        assert!(runs.join(run).join("eval/best.json").exists(), "{run}");
        for file in ["selected/model.safetensors", "eval/selection.json"] {
            assert!(kept.join(run).join(file).is_file(), "{run}: {file}");
        }
        let selected: Value = serde_json::from_str(
            &std::fs::read_to_string(kept.join(run).join("eval/selected.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(selected["policy"].as_str(), Some("selected"), "{run}");
        assert!(
            selected["scenarios"]["object_change"]["episodes"].as_u64() == Some(4),
            "{run}: {selected}"
        );
        // Kept: the small outputs, the policy's weights, not the checkpoint.
        assert!(kept.join(run).join("eval/best.json").exists(), "{run}");
        let noisy: Value = serde_json::from_str(
            &std::fs::read_to_string(kept.join(run).join("eval/last-noise1e-4.json")).unwrap(),
        )
        .unwrap();
        assert_eq!(
            noisy["scenarios"]["base"]["episodes"].as_u64(),
            Some(16),
            "{run}"
        );
        assert_eq!(noisy["action_noise"].as_f64(), Some(1e-4), "{run}");
        let weights = std::fs::metadata(kept.join(run).join("best/model.safetensors")).unwrap();
        assert!(weights.len() < 1_500_000, "{run}: {} bytes", weights.len());
        assert!(!kept.join(run).join("checkpoint").exists());
        // The record names the torch threads the run was given (reproduce splits the cores).
        let config: toml::Value =
            toml::from_str(&std::fs::read_to_string(runs.join(run).join("config.toml")).unwrap())
                .unwrap();
        let record: Value = serde_json::from_str(
            std::fs::read_to_string(runs.join(run).join("runs.jsonl"))
                .unwrap()
                .lines()
                .next()
                .unwrap(),
        )
        .unwrap();
        assert_eq!(
            record["torch_threads"].as_i64(),
            config["run"]["torch_threads"].as_integer(),
            "{run}"
        );
    }
    // A kept run is read as a run: `vacm eval` on the copy.
    let copy = kept.join("sac-seed0");
    let output = vacm(&[
        "eval",
        "--run",
        copy.to_str().unwrap(),
        "--episodes",
        "4",
        "--out",
        root.join("copy-eval").to_str().unwrap(),
    ]);
    assert!(
        output.status.success(),
        "{}",
        String::from_utf8_lossy(&output.stderr)
    );
    // Again, one kept copy lost and one without its noisy base score (as runs kept before
    // it existed): nothing is trained anew (each run started once), only the run without
    // its copy is evaluated again, and the other kept copy is scored where it lies.
    std::fs::remove_dir_all(kept.join("vacm-seed1")).unwrap();
    for ext in ["json", "csv"] {
        std::fs::remove_file(kept.join(format!("sac-seed1/eval/last-noise1e-4.{ext}"))).unwrap();
    }
    let second = reproduce();
    assert!(
        second.contains("4 runs, 3 kept in")
            && second.contains("(1 of them to score on noisy base)")
            && second.contains("1 finished, 0 to train"),
        "{second}"
    );
    assert_eq!(second.matches("evaluated, kept in").count(), 1, "{second}");
    assert_eq!(
        second.matches("scored on noisy base").count(),
        1,
        "{second}"
    );
    assert!(kept.join("vacm-seed1/eval/best.json").exists());
    assert!(kept.join("sac-seed1/eval/last-noise1e-4.json").exists());
    let starts = std::fs::read_to_string(runs.join("vacm-seed1/runs.jsonl")).unwrap();
    assert_eq!(starts.lines().count(), 1);
    let _ = std::fs::remove_dir_all(root);
}

/// A run that ends before its env steps (here a wall-time limit) exits 0, yet it is not
/// done: the reproduction says so, keeps nothing of it, and resumes it next time.
#[test]
fn reproduce_keeps_no_run_that_stopped_early() {
    let root = scratch("reproduce-early");
    let (runs, kept) = (root.join("runs"), root.join("kept"));
    let mut args: Vec<String> = [
        "reproduce",
        "--models",
        "sac",
        "--seeds",
        "0",
        "--steps",
        "1000000",
        "--episodes",
        "4",
        "--runs",
        runs.to_str().unwrap(),
        "--out",
        root.join("table").to_str().unwrap(),
        "--keep",
        kept.to_str().unwrap(),
    ]
    .map(String::from)
    .to_vec();
    args.extend(reproduce_train_args(&["--set", "run.wall_time_limit_s=3"]));
    let output = vacm(&args.iter().map(String::as_str).collect::<Vec<_>>());
    let stderr = String::from_utf8_lossy(&output.stderr);
    assert!(!output.status.success(), "{stderr}");
    assert!(
        stderr.contains("sac-seed0 stopped before its configured env steps"),
        "{stderr}"
    );
    assert!(!kept.join("sac-seed0").exists());
    assert!(runs.join("sac-seed0/checkpoint/state.json").exists());
    let _ = std::fs::remove_dir_all(root);
}

/// A worker that requires a token and serves TLS only (`VACM_ENV_TOKEN`, `VACM_TLS_CERT`,
/// `VACM_TLS_KEY`): a learner without the token is refused with a message that names it, a
/// learner without the CA finds no healthy worker, and one with both trains.
#[test]
fn a_worker_with_a_token_and_tls_trains_only_a_learner_that_has_both() {
    let dir = scratch("secure");
    std::fs::create_dir_all(&dir).unwrap();
    // A CA and a worker certificate it signs (rustls takes no self-signed CA as a leaf).
    let (ca, cert, key) = (
        dir.join("ca.pem"),
        dir.join("worker.pem"),
        dir.join("worker.key"),
    );
    let extensions = dir.join("worker.ext");
    std::fs::write(
        &extensions,
        "subjectAltName=DNS:vacm-worker,IP:127.0.0.1\nbasicConstraints=CA:FALSE\n",
    )
    .unwrap();
    let in_dir = |name: &str| dir.join(name).to_string_lossy().into_owned();
    for args in [
        "req -x509 -newkey rsa:2048 -nodes -days 2 -subj /CN=vacm-test-ca -keyout ca.key -out ca.pem",
        "req -newkey rsa:2048 -nodes -subj /CN=vacm-worker -keyout worker.key -out worker.csr",
        "x509 -req -in worker.csr -CA ca.pem -CAkey ca.key -CAcreateserial -days 2 -extfile worker.ext -out worker.pem",
    ] {
        let made = Command::new("openssl")
            .args(args.split(' '))
            .current_dir(&dir)
            .output()
            .expect("openssl runs");
        assert!(made.status.success(), "openssl {args}: {made:?}");
    }
    assert!(Path::new(&in_dir("worker.pem")).is_file());
    let port = free_port();
    let _worker = start_mock_worker(
        port,
        2,
        &[
            ("VACM_ENV_TOKEN", "s3cret".as_ref()),
            ("VACM_TLS_CERT", cert.as_os_str()),
            ("VACM_TLS_KEY", key.as_os_str()),
        ],
    );
    let address = format!("127.0.0.1:{port}");
    let train = |name: &str, env: &[(&str, &OsStr)]| {
        let out = dir.join(name);
        let mut command = Command::new(env!("CARGO_BIN_EXE_vacm"));
        command
            .args([
                "train",
                "--model",
                "sac",
                "--env-addr",
                &address,
                "--steps",
                "400",
            ])
            .arg("--out")
            .arg(&out)
            .args(["--set", "run.worker_wait_s=5"])
            .args(FAST)
            .env_remove("VACM_ENV_TOKEN")
            .env_remove("VACM_ENV_TLS_CA")
            .env_remove("VACM_ENV_TLS_DOMAIN");
        for (key, value) in env {
            command.env(key, value);
        }
        command.output().expect("vacm runs")
    };
    let ca = ca.as_os_str();
    let refused = train("no-token", &[("VACM_ENV_TLS_CA", ca)]);
    let stderr = refusal(&refused);
    assert!(stderr.contains("missing token"), "{stderr}");
    let plain = train("no-tls", &[("VACM_ENV_TOKEN", "s3cret".as_ref())]);
    let stderr = refusal(&plain);
    assert!(stderr.contains("no healthy env worker"), "{stderr}");
    let both = train(
        "both",
        &[
            ("VACM_ENV_TOKEN", "s3cret".as_ref()),
            ("VACM_ENV_TLS_CA", ca),
            // The worker is dialled by IP; its certificate names vacm-worker.
            ("VACM_ENV_TLS_DOMAIN", "vacm-worker".as_ref()),
        ],
    );
    assert!(summary(&both)["env_steps"].as_u64().unwrap() >= 400);
    let _ = std::fs::remove_dir_all(dir);
}
