"""A run's online policy beside its running average, scored at every kept checkpoint.

    python -m vacm_analysis snapshot-scores EVAL.json [EVAL.json ...] --out FILE.png

Reads ``vacm eval --snapshot N [--averaged]`` results (``scripts/score_snapshots.sh`` makes
them): each names its run, its policy (``snapshot-N`` or ``snapshot-N-averaged``) and its
action noise. A run trained with ``sac.policy_average`` keeps a running average of the
policy's weights that no update reads, so the two policies of one snapshot are a pair:
same run, same env steps, same episodes.

Per run: the score of each at every snapshot; from ``--after`` env steps on, how often each
is at or above each bar, the mean paired difference (averaged minus online) and the mean
absolute change between consecutive snapshots (the hover the average is meant to steady).

Writes the figure (one panel a run: both curves, the bars as lines), the rows as CSV beside
it and the summary as JSON.
"""

from __future__ import annotations

import json
import re
from pathlib import Path

import numpy as np

from vacm_analysis.tables import write_csv

DEFAULT_BARS = (0.9, 0.95)
POLICY = re.compile(r"^snapshot-(\d+)(-averaged)?$")


def read_snapshot_eval(path: Path, scenario: str = "base") -> dict:
    """One result: run, env steps, which weights, noise, and the scenario's mean."""
    summary = json.loads(Path(path).read_text())
    match = POLICY.match(str(summary.get("policy", "")))
    if not match:
        raise ValueError(
            f"{path}: policy {summary.get('policy')!r} is not a snapshot "
            "(vacm eval --snapshot N [--averaged])"
        )
    if scenario not in summary["scenarios"]:
        raise ValueError(f"{path}: no {scenario!r} scenario")
    result = summary["scenarios"][scenario]
    return {
        "run": Path(str(summary["run"]).rstrip("/")).name,
        "env_steps": int(match.group(1)),
        "weights": "averaged" if match.group(2) else "online",
        "action_noise": float(summary.get("action_noise", 0.0)),
        "episodes": int(result["episodes"]),
        "success": float(result["success_mean"]),
    }


def summarise(rows: list[dict], after: int, bars=DEFAULT_BARS) -> dict:
    """Per run and noise, from ``after`` env steps on: each policy's share at each bar, the
    mean paired difference and each policy's mean change between consecutive snapshots."""
    out: dict[str, dict] = {}
    for run in dict.fromkeys(r["run"] for r in rows):
        for noise in sorted({r["action_noise"] for r in rows if r["run"] == run}):
            series = {
                weights: {
                    r["env_steps"]: r["success"]
                    for r in rows
                    if (r["run"], r["action_noise"], r["weights"]) == (run, noise, weights)
                    and r["env_steps"] >= after
                }
                for weights in ("online", "averaged")
            }
            entry: dict = {"snapshots": {w: len(s) for w, s in series.items()}}
            for weights, scores in series.items():
                values = np.array([scores[k] for k in sorted(scores)])
                if len(values) == 0:
                    continue
                entry[weights] = {
                    "mean": float(values.mean()),
                    **{f"share_at_{bar}": float((values >= bar).mean()) for bar in bars},
                    "mean_step_change": float(np.abs(np.diff(values)).mean())
                    if len(values) > 1
                    else None,
                }
            both = sorted(set(series["online"]) & set(series["averaged"]))
            if both:
                differences = [series["averaged"][k] - series["online"][k] for k in both]
                entry["paired"] = {
                    "n": len(both),
                    "mean_difference": float(np.mean(differences)),
                    "averaged_higher": int(sum(d > 0 for d in differences)),
                }
            out.setdefault(run, {})[f"noise {noise:g}"] = entry
    return out


def figure(rows: list[dict], out: Path, bars=DEFAULT_BARS) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    runs = list(dict.fromkeys(r["run"] for r in rows))
    fig, axes = plt.subplots(
        len(runs), 1, figsize=(7, 2.4 * len(runs)), dpi=120, squeeze=False, sharex=True
    )
    for axis, run in zip(axes[:, 0], runs, strict=True):
        for noise in sorted({r["action_noise"] for r in rows if r["run"] == run}):
            for weights, style in (("online", "-o"), ("averaged", "-s")):
                points = sorted(
                    (r["env_steps"], r["success"])
                    for r in rows
                    if (r["run"], r["action_noise"], r["weights"]) == (run, noise, weights)
                )
                if points:
                    x, y = zip(*points, strict=True)
                    label = weights + (f", noise {noise:g} (mean)" if noise else ", one episode")
                    axis.plot(np.array(x) / 1000, y, style, markersize=3, label=label)
        for bar in bars:
            axis.axhline(bar, color="grey", linewidth=0.6, linestyle="--")
        axis.set_title(run, fontsize=9)
        axis.set_ylabel("base success")
        axis.grid(alpha=0.3)
        axis.legend(fontsize=7, loc="best")
    axes[-1, 0].set_xlabel("env steps (k)")
    fig.tight_layout()
    fig.savefig(out)
    plt.close(fig)


def snapshot_scores(paths: list[Path], out: Path, after: int = 0) -> dict:
    rows = sorted(
        (read_snapshot_eval(p) for p in paths),
        key=lambda r: (r["run"], r["action_noise"], r["weights"], r["env_steps"]),
    )
    if not rows:
        raise ValueError("no evaluations given")
    write_csv(out.with_suffix(".csv"), rows)
    summary = {"after_env_steps": after, "runs": summarise(rows, after)}
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2) + "\n")
    figure(rows, out)
    print(json.dumps(summary, indent=2))
    print(f"wrote {out}, {out.with_suffix('.csv').name} and {out.with_suffix('.json').name}")
    return summary


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "snapshot-scores", help="online against averaged policy at every kept checkpoint"
    )
    parser.add_argument("evals", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--after", type=int, default=0, help="summarise snapshots from these env steps on"
    )
    parser.set_defaults(handler=lambda a: snapshot_scores(a.evals, a.out, a.after))
