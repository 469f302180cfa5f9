"""The learner beside a reference on a task it was not built for: evaluation curves of
``vacm train`` runs and of ``scripts/sb3_reference.py`` runs, and their final scores.

    python -m vacm_analysis calibration DIR --out FIGURE.png [--published -200]

``DIR`` holds runs named ``LABEL-seedN`` (``scripts/pendulum_check.sh`` writes
``vacm-sac-seedN`` and ``sb3-sac-seedN``): a learner run (its ``metrics.jsonl`` eval
records: ``success_mean`` is the mean return for an env that reports no success) or an
SB3 run (its ``curve.csv``). Writes ``FIGURE.png`` (every seed's deterministic evaluation
against env steps, one colour per label, with the published number as a line) and, beside
it, ``FIGURE.csv`` (long: ``label``, ``seed``, ``env_steps``, ``score``) and
``FIGURE.json`` (per label: the final scores of its seeds, their mean and standard
deviation). The final score is the last evaluation, of the policy the run ended with.

Against published per-seed curves (DrQ's ``data/dmc_planet_bench.csv``):

    python -m vacm_analysis calibration runs/dmc --out FIGURE.png --action-repeat 8 \
        --reference dmc_planet_bench.csv --reference-env cartpole_swingup \
        --reference-agent DrQ --max-steps 100000

``--action-repeat`` turns the learner's policy steps into env steps (every repeated step
counts, as the PlaNet benchmark counts them); the reference's rows (columns ``env``,
``agent``, ``seed``, ``episode_reward`` and ``step`` in env steps, or ``true_step`` in
millions of them) become one more label, cut at ``--max-steps`` like every curve, so that
its "final" is its score at the budget drawn.
"""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import numpy as np

from vacm_analysis.diagnosis import read_records

RUN_NAME = re.compile(r"^(?P<label>.+)-seed(?P<seed>\d+)$")


def read_curve(run: Path, action_repeat: int = 1) -> list[tuple[int, float]]:
    """(env steps, score) of a run's deterministic evaluations, in order; a learner run's
    steps times ``action_repeat`` (it counts policy steps)."""
    if (run / "curve.csv").exists():
        with open(run / "curve.csv") as f:
            return [(int(r["env_steps"]), float(r["return_mean"])) for r in csv.DictReader(f)]
    if not (run / "metrics.jsonl").exists():
        raise ValueError(f"{run} has neither curve.csv (SB3) nor metrics.jsonl (vacm train)")
    evaluations = read_records(run).get("eval", [])
    return [(int(r["env_steps"]) * action_repeat, float(r["success_mean"])) for r in evaluations]


def read_published(path: Path, env: str, agent: str) -> dict[int, list[tuple[int, float]]]:
    """seed -> (env steps, episode reward) of one env and agent in a long published CSV."""
    curves: dict[int, list[tuple[int, float]]] = {}
    with open(path) as f:
        for row in csv.DictReader(f):
            if row["env"] != env or row["agent"] != agent:
                continue
            if "true_step" in row:
                steps = round(float(row["true_step"]) * 1e6)
            else:
                steps = int(float(row["step"]))
            curves.setdefault(int(row["seed"]), []).append((steps, float(row["episode_reward"])))
    if not curves:
        raise ValueError(f"{path} has no rows of env {env!r} and agent {agent!r}")
    return {seed: sorted(curve) for seed, curve in sorted(curves.items())}


def cut(runs, max_steps: int | None):
    """Every curve up to ``max_steps`` env steps (a curve left empty drops its seed)."""
    if max_steps is None:
        return runs
    out = {}
    for label, seeds in runs.items():
        kept = {s: [(e, v) for e, v in c if e <= max_steps] for s, c in seeds.items()}
        kept = {s: c for s, c in kept.items() if c}
        if kept:
            out[label] = kept
    return out


def collect(folder: Path, action_repeat: int = 1) -> dict[str, dict[int, list[tuple[int, float]]]]:
    """label -> seed -> curve, for every ``LABEL-seedN`` run in ``folder`` with one."""
    runs: dict[str, dict[int, list[tuple[int, float]]]] = {}
    for run in sorted(p for p in folder.iterdir() if p.is_dir()):
        match = RUN_NAME.match(run.name)
        if not match:
            continue
        curve = read_curve(run, action_repeat)
        if curve:
            runs.setdefault(match["label"], {})[int(match["seed"])] = curve
    if not runs:
        raise ValueError(f"no LABEL-seedN runs with evaluations in {folder}")
    return runs


def summarise(runs: dict[str, dict[int, list[tuple[int, float]]]]) -> dict:
    """Per label: each seed's final score and env steps, their mean and std."""
    out = {}
    for label, seeds in runs.items():
        finals = {seed: curve[-1] for seed, curve in sorted(seeds.items())}
        scores = np.array([score for _, score in finals.values()])
        out[label] = {
            "seeds": {str(s): {"env_steps": e, "score": v} for s, (e, v) in finals.items()},
            "mean": float(scores.mean()),
            "std": float(scores.std()),
            "runs": len(scores),
        }
    return out


def write(runs, out: Path, published: float | None, title: str) -> dict:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out.parent.mkdir(parents=True, exist_ok=True)
    with open(out.with_suffix(".csv"), "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["label", "seed", "env_steps", "score"])
        for label, seeds in runs.items():
            for seed, curve in sorted(seeds.items()):
                writer.writerows([label, seed, e, v] for e, v in curve)
    summary = summarise(runs)
    if published is not None:
        summary["published"] = published
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
    fig, ax = plt.subplots(figsize=(7, 4.2))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for (label, seeds), colour in zip(runs.items(), colours, strict=False):
        stats = summary[label]
        name = f"{label}: final {stats['mean']:.0f} ± {stats['std']:.0f} ({stats['runs']} seeds)"
        for i, (_, curve) in enumerate(sorted(seeds.items())):
            steps, scores = zip(*curve, strict=True)
            ax.plot(steps, scores, color=colour, alpha=0.8, label=name if i == 0 else None)
    if published is not None:
        ax.axhline(published, color="black", linestyle="--", label=f"published: {published:g}")
    ax.set_xlabel("env steps")
    ax.set_ylabel("deterministic evaluation (mean return)")
    ax.set_title(title)
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8, loc="lower right")
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return summary


def run(args) -> None:
    runs = collect(args.folder, args.action_repeat)
    if args.reference is not None:
        label = f"{args.reference_agent} (published)"
        runs[label] = read_published(args.reference, args.reference_env, args.reference_agent)
    runs = cut(runs, args.max_steps)
    summary = write(runs, args.out, args.published, args.title)
    for label, stats in summary.items():
        if label == "published":
            continue
        print(f"{label}: final {stats['mean']:.1f} ± {stats['std']:.1f} over {stats['runs']} runs")
    print(f"written to {args.out} (.csv, .json beside it)")


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "calibration", help="the learner's runs beside reference runs on another task"
    )
    parser.add_argument("folder", type=Path, metavar="DIR")
    parser.add_argument("--out", type=Path, required=True, metavar="FIGURE.png")
    parser.add_argument(
        "--published", type=float, default=None, help="a published score to draw as a line"
    )
    parser.add_argument("--title", default="Pendulum-v1 from states, SAC")
    parser.add_argument(
        "--action-repeat", type=int, default=1, help="env steps per learner (policy) step"
    )
    parser.add_argument(
        "--reference", type=Path, default=None, metavar="CSV", help="published per-seed curves"
    )
    parser.add_argument("--reference-env", default="cartpole_swingup")
    parser.add_argument("--reference-agent", default="DrQ")
    parser.add_argument("--max-steps", type=int, default=None, help="cut every curve here")
    parser.set_defaults(handler=run)
