"""How far the valve env's scripted gait turns the valve under action noise.

    MUJOCO_GL=egl .venv/bin/python scripts/scripted_gait_noise.py OUT

Plays one scripted episode (``scripted_episodes=1``) per seed 0-11 of the base scene at each
``scripted_noise`` and writes OUT.csv (noise, seed, furthest and final valve angle, success)
and OUT.png (the furthest angles by noise). It chose the scripted episodes' default noise
(docs/experiments.md, "scripted episodes in the replay").
"""

from __future__ import annotations

import argparse
import csv

import gymnasium as gym
import matplotlib
import numpy as np
from envserver.registration import VALVE_SCREW_ID

NOISES = (0.0, 0.01, 0.02, 0.05, 0.1)  # half-ranges of the action, per step
SEEDS = range(12)
# The kept policies' stops (docs/experiments.md, 2026-12-21) and a third of a turn (rad).
MARKS = ((0.96, "stalled stop"), (2.38, "plateau stop"), (2 * np.pi / 3, "1/3 turn"))


def measure() -> list[dict[str, float]]:
    env = gym.make(VALVE_SCREW_ID)
    rows = []
    for noise in NOISES:
        for seed in SEEDS:
            env.reset(seed=seed, options={"scripted_episodes": 1, "scripted_noise": noise})
            infos = [env.step(np.zeros(6, np.float32))[4] for _ in range(80)]
            angles = [info["valve_angle"] for info in infos]
            success = float(np.mean([info["success"] for info in infos]))
            rows.append(
                {
                    "noise": noise,
                    "seed": seed,
                    "furthest": max(angles),
                    "final": angles[-1],
                    "success": success,
                }
            )
    env.close()
    return rows


def plot(rows: list[dict[str, float]], path: str) -> None:
    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(6, 3.5))
    for i, noise in enumerate(NOISES):
        furthest = [r["furthest"] for r in rows if r["noise"] == noise]
        ax.scatter(i + np.linspace(-0.2, 0.2, len(furthest)), furthest, s=14)
    for angle, label in MARKS:
        ax.axhline(angle, ls=":", lw=0.8, color="grey")
        ax.text(len(NOISES) - 0.5, angle, label, fontsize=7, va="bottom", ha="right")
    ax.set_xticks(range(len(NOISES)), [str(n) for n in NOISES])
    ax.set_xlabel("scripted_noise (half-ranges of the action, per step)")
    ax.set_ylabel("furthest valve angle (rad)")
    ax.set_title("The scripted gait under action noise (base scene, seeds 0-11)", fontsize=9)
    fig.tight_layout()
    fig.savefig(path, dpi=120)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("out", help="path without extension: OUT.csv and OUT.png")
    out = parser.parse_args().out
    rows = measure()
    with open(f"{out}.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    plot(rows, f"{out}.png")
    for noise in NOISES:
        furthest = [r["furthest"] for r in rows if r["noise"] == noise]
        print(
            f"noise {noise}: median furthest {np.median(furthest):.2f} rad, "
            f"{sum(f < 2.5 for f in furthest)}/{len(furthest)} stop below 2.5 rad"
        )


if __name__ == "__main__":
    main()
