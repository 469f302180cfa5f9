"""Stable-Baselines3's SAC on a gymnasium env, as a reference run for the learner.

    .venv/bin/python scripts/sb3_reference.py --env Pendulum-v1 --seed 0 --steps 20000 --out DIR

Writes ``DIR/curve.csv`` (``env_steps,return_mean,return_std,episodes``: the deterministic
policy's mean return over ``--eval-episodes`` episodes every ``--eval-every`` env steps, on
evaluation seeds that training never uses) and ``DIR/summary.json`` (the hyperparameters,
versions, seed and the final policy's score). The env runs in this process, not behind the
service: this is SB3's own SAC on the task, the number nobody here wrote.

Hyperparameters: SB3's defaults, with rl-baselines3-zoo's per-env changes (``ZOO``), as the
zoo's ``benchmark.md`` ran them.
"""

from __future__ import annotations

import argparse
import csv
import json
import sys
import time
from pathlib import Path

import gymnasium as gym
import numpy as np

# rl-baselines3-zoo's hyperparams/sac.yml changes from SB3's defaults, per env.
ZOO = {"Pendulum-v1": {"learning_rate": 1e-3}}
# Evaluation reset seeds: far from training's (which are the run's seed, then unseeded).
EVAL_SEED_BASE = 1_000_000


def evaluate(model, env_id: str, episodes: int, seed: int) -> list[float]:
    """Returns of ``episodes`` deterministic episodes, reset with seeds from ``seed``."""
    env = gym.make(env_id)
    returns = []
    for episode in range(episodes):
        observation, _ = env.reset(seed=seed + episode)
        total, done = 0.0, False
        while not done:
            action, _ = model.predict(observation, deterministic=True)
            observation, reward, terminated, truncated, _ = env.step(action)
            total += float(reward)
            done = terminated or truncated
        returns.append(total)
    env.close()
    return returns


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    parser.add_argument("--env", default="Pendulum-v1")
    parser.add_argument("--seed", type=int, default=0)
    parser.add_argument("--steps", type=int, default=20_000)
    parser.add_argument("--eval-every", type=int, default=2_000)
    parser.add_argument("--eval-episodes", type=int, default=10)
    parser.add_argument("--threads", type=int, default=1, help="torch threads")
    parser.add_argument("--out", type=Path, required=True)
    args = parser.parse_args(argv)

    import stable_baselines3
    import torch
    from stable_baselines3 import SAC
    from stable_baselines3.common.callbacks import BaseCallback

    torch.set_num_threads(args.threads)
    args.out.mkdir(parents=True, exist_ok=True)
    hyperparameters = dict(ZOO.get(args.env, {}))
    env = gym.make(args.env)
    model = SAC("MlpPolicy", env, seed=args.seed, verbose=0, **hyperparameters)
    rows: list[dict] = []
    started = time.monotonic()

    def record(env_steps: int) -> None:
        returns = evaluate(model, args.env, args.eval_episodes, EVAL_SEED_BASE)
        rows.append(
            {
                "env_steps": env_steps,
                "return_mean": float(np.mean(returns)),
                "return_std": float(np.std(returns)),
                "episodes": len(returns),
            }
        )
        elapsed = time.monotonic() - started
        rate = env_steps / elapsed if elapsed > 0 else 0.0
        eta = (args.steps - env_steps) / rate if rate > 0 else float("nan")
        print(
            f"sb3 {args.env} seed {args.seed}: {env_steps} env steps, "
            f"return {rows[-1]['return_mean']:.1f}, {rate:.0f} steps/s, eta {eta:.0f} s",
            file=sys.stderr,
            flush=True,
        )

    class Evaluations(BaseCallback):
        def _on_step(self) -> bool:
            if self.num_timesteps % args.eval_every == 0:
                record(self.num_timesteps)
            return True

    model.learn(total_timesteps=args.steps, callback=Evaluations())
    if not rows or rows[-1]["env_steps"] != args.steps:
        record(args.steps)
    with open(args.out / "curve.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    summary = {
        "algorithm": "stable_baselines3.SAC",
        "env": args.env,
        "seed": args.seed,
        "steps": args.steps,
        "hyperparameters": {**hyperparameters, "policy": "MlpPolicy"},
        "versions": {
            "stable_baselines3": stable_baselines3.__version__,
            "torch": torch.__version__,
            "gymnasium": gym.__version__,
        },
        "final_return_mean": rows[-1]["return_mean"],
        "final_return_std": rows[-1]["return_std"],
        "wall_s": time.monotonic() - started,
    }
    (args.out / "summary.json").write_text(json.dumps(summary, indent=2) + "\n")
    print(json.dumps(summary))
    return 0


if __name__ == "__main__":
    sys.exit(main())
