"""The peer baseline: Stable-Baselines3's SAC from pixels on the valve task, beside
``vacm train --model sac`` with the same budget, on the same machine, in one run.

    .venv/bin/python scripts/sb3_baseline.py --steps 50000 --out runs/peer   # both, ~1-2 h
    .venv/bin/python scripts/sb3_baseline.py --steps 2000 --no-vacm          # SB3 alone

Writes ``OUT/sb3-sac/metrics.jsonl`` in the learner's format (``episode`` and ``eval``
records, so ``python -m vacm_analysis curves`` draws both), its config as JSON, the
learner's run in ``OUT/vacm-sac/``, and ``OUT/curves.png`` (success against env steps
and against wall time).

Both get the same env (paper action mode), env steps, seed, warm-up (5,000 random steps),
batch (256), discount (0.95), one update per env step, and the same deterministic
evaluation (4 base-scene episodes every 5,000 env steps). SB3 gets the extras it has:
its own entropy tuning and target networks; it has no n-step returns, asymmetric critic,
auxiliary head, correlated noise or image augmentation, so those stay the learner's own.
SB3 runs 1 env in this process, the learner 1 worker x 4 envs; each gets 1 torch thread.
"""

from __future__ import annotations

import argparse
import json
import subprocess
import sys
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent


def parse() -> argparse.Namespace:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--steps", type=int, default=50_000)
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--out", type=Path, default=Path("runs/peer"))
    parser.add_argument("--eval-every", type=int, default=5_000)
    parser.add_argument("--eval-episodes", type=int, default=4)
    parser.add_argument("--warmup", type=int, default=5_000)
    parser.add_argument("--no-vacm", action="store_true", help="train SB3 only")
    return parser.parse_args()


def start_vacm(args: argparse.Namespace) -> subprocess.Popen:
    out = args.out / "vacm-sac"
    command = [
        str(ROOT / "target/release/vacm"),
        "train",
        "--model", "sac",
        "--seed", str(args.seed),
        "--steps", str(args.steps),
        "--workers", "1",
        "--envs-per-worker", "4",
        "--out", str(out),
        "--env-option", "action_mode=paper",
        "--set", "run.torch_threads=1",
        "--set", f"run.eval_every={args.eval_every}",
        "--set", f"run.eval_episodes={args.eval_episodes}",
        "--set", f"sac.warmup_steps={args.warmup}",
        "--no-progress",
    ]  # fmt: skip
    args.out.mkdir(parents=True, exist_ok=True)
    log = open(args.out / "vacm-sac.log", "w")  # noqa: SIM115 (open for the child's life)
    return subprocess.Popen(command, stdout=log, stderr=log)


def train_sb3(args: argparse.Namespace) -> Path:
    import gymnasium as gym
    import numpy as np
    import torch
    from envserver.registration import VALVE_SCREW_ID
    from envserver.sb3 import small_image_policy
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    import envserver  # noqa: F401 (registers the env, loads the renderer's libraries in order)

    torch.set_num_threads(1)
    out = args.out / "sb3-sac"
    out.mkdir(parents=True, exist_ok=True)
    metrics = open(out / "metrics.jsonl", "w")  # noqa: SIM115 (written through training)

    def record(**fields) -> None:
        metrics.write(json.dumps(fields | {"time": time.time()}) + "\n")
        metrics.flush()

    env = gym.make(VALVE_SCREW_ID, action_mode="paper")
    evaluation_env = gym.make(VALVE_SCREW_ID, action_mode="paper")
    settings = {
        "buffer_size": min(args.steps, 1_000_000),
        "learning_starts": args.warmup,
        "batch_size": 256,
        "gamma": 0.95,
        "train_freq": 1,
        "gradient_steps": 1,
        "seed": args.seed,
    }
    (out / "config.json").write_text(
        json.dumps({"algorithm": "stable_baselines3.SAC", "steps": args.steps, **settings})
    )

    def evaluate(model, steps: int) -> None:
        successes = []
        for episode in range(args.eval_episodes):
            observation, _ = evaluation_env.reset(seed=2**61 + episode)
            episode_success, done = [], False
            while not done:
                action, _ = model.predict(observation, deterministic=True)
                observation, _, terminated, truncated, info = evaluation_env.step(action)
                episode_success.append(info["success"])
                done = terminated or truncated
            successes.append(float(np.mean(episode_success)))
        record(kind="eval", env_steps=steps, success_mean=float(np.mean(successes)))
        print(f"sb3 sac: {steps} env steps, deterministic success {np.mean(successes):.3f}")

    class Progress(BaseCallback):
        def __init__(self) -> None:
            super().__init__()
            self.episode: list[float] = []

        def _on_step(self) -> bool:
            info = self.locals["infos"][0]
            self.episode.append(float(info["success"]))
            if self.locals["dones"][0]:
                record(
                    kind="episode",
                    env_steps=self.num_timesteps,
                    success=float(np.mean(self.episode)),
                )
                self.episode = []
            if self.num_timesteps % args.eval_every == 0:
                evaluate(self.model, self.num_timesteps)
            return True

    model = SAC("MultiInputPolicy", env, policy_kwargs=small_image_policy(), **settings)
    record(kind="start", env_steps=0)
    model.learn(args.steps, callback=Progress())
    if args.steps % args.eval_every:
        evaluate(model, args.steps)
    metrics.close()
    return out


def main() -> int:
    args = parse()
    learner = None if args.no_vacm else start_vacm(args)
    try:
        sb3 = train_sb3(args)
    finally:
        if learner is not None:
            learner.wait()
    runs = [sb3] if learner is None else [sb3, args.out / "vacm-sac"]
    subprocess.run(
        [sys.executable, "-m", "vacm_analysis", "curves", *map(str, runs), "--out",
         str(args.out / "curves.png")],
        check=True,
    )  # fmt: skip
    return 0 if learner is None or learner.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
