"""Figures of training runs, from their ``metrics.jsonl``.

    python -m envserver.plots curves RUN [RUN ...] --out curves.png

Learning curves: success rate (eq. 6, mean over each episode) against env steps, one line
per run (training episodes smoothed over 20 episodes; deterministic evaluations as markers).
Also writes the plotted data as ``curves.csv`` beside the image.
"""

from __future__ import annotations

import argparse
import csv
import json
from pathlib import Path

import numpy as np


def read_metrics(run: Path) -> dict[str, list[dict]]:
    records: dict[str, list[dict]] = {}
    with open(run / "metrics.jsonl") as lines:
        for line in lines:
            record = json.loads(line)
            records.setdefault(record["kind"], []).append(record)
    return records


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    if len(values) < window:
        return values
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="valid")


def curves(runs: list[Path], out: Path, window: int = 20) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, axis = plt.subplots(figsize=(7, 4), dpi=120)
    rows = []
    for run in runs:
        metrics = read_metrics(run)
        label = run.name
        episodes = metrics.get("episode", [])
        if episodes:
            steps = np.array([e["env_steps"] for e in episodes])
            success = np.array([e["success"] for e in episodes])
            smoothed = smooth(success, window)
            axis.plot(steps[len(steps) - len(smoothed) :], smoothed, label=f"{label} (training)")
            rows += [(label, "train", s, v) for s, v in zip(steps, success, strict=True)]
        evals = metrics.get("eval", [])
        if evals:
            steps = [e["env_steps"] for e in evals]
            means = [e["success_mean"] for e in evals]
            axis.plot(steps, means, "o--", label=f"{label} (deterministic eval)")
            rows += [(label, "eval", s, v) for s, v in zip(steps, means, strict=True)]
    axis.axhline(0.4175, color="grey", lw=0.8, ls=":", label="zero action (0.418)")
    axis.axhline(0.890, color="grey", lw=0.8, ls="-.", label="scripted gait (0.89)")
    axis.set_xlabel("env steps")
    axis.set_ylabel("success rate (eq. 6)")
    axis.set_ylim(0, 1)
    axis.grid(alpha=0.3)
    axis.legend(fontsize=7, loc="lower right")
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    with open(out.with_suffix(".csv"), "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["run", "kind", "env_steps", "success"])
        writer.writerows(rows)
    print(f"wrote {out} and {out.with_suffix('.csv')}")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    commands = parser.add_subparsers(dest="command", required=True)
    curve = commands.add_parser("curves", help="success rate against env steps")
    curve.add_argument("runs", nargs="+", type=Path)
    curve.add_argument("--out", type=Path, required=True)
    curve.add_argument("--window", type=int, default=20)
    args = parser.parse_args(argv)
    for run in args.runs:
        if not (run / "metrics.jsonl").is_file():
            parser.error(f"{run} has no metrics.jsonl")
    curves(args.runs, args.out, args.window)


if __name__ == "__main__":
    main()
