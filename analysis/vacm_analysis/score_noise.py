"""How far one deterministic episode's score moves under a noise far below the task's.

    python -m vacm_analysis score-noise EVAL.json [EVAL.json ...] --out score-noise.png

Reads ``vacm eval`` results (each JSON with its CSV beside it): for each run, one without
``--action-noise`` (its deterministic score) and any with it (the same policy, each episode
with its own Gaussian noise of that standard deviation added to the squashed actions).
On the valve task's base scene the reset is deterministic, so a run's base score is one
episode; a noise of 1e-4 (0.005% of the action range) changes nothing a task cares about,
but an episode of contacts amplifies it, so the noisy episodes show what that one episode's
score could as well have been.

For each run and noise: the episodes' mean, standard deviation, range, and the shares at or
above each bar (0.9: the screening's pass, 0.95: the confirmation's), beside the noiseless
score. Over the runs: the median standard deviation per noise, and how many runs have noisy
episodes on both sides of a bar (whose pass one episode decides by chance).

Writes the figure (one row a run: its noisy episodes as dots, its noiseless score as a
diamond, the bars as lines), the rows as CSV beside it and the summary as JSON.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np

from vacm_analysis.tables import write_csv

DEFAULT_BARS = (0.9, 0.95)


def read_eval(path: Path, scenario: str = "base") -> dict:
    """One ``vacm eval`` result: run, noise and the scenario's per-episode scores."""
    path = Path(path)
    summary = json.loads(path.read_text())
    table = path.with_suffix(".csv")
    if not table.exists():
        raise ValueError(f"{path}: no {table.name} beside it (the per-episode scores)")
    with table.open() as f:
        scores = [float(row["success"]) for row in csv.DictReader(f) if row["scenario"] == scenario]
    if not scores:
        raise ValueError(f"{table}: no {scenario!r} episodes")
    return {
        "run": str(summary["run"]).rstrip("/"),
        "model": summary.get("model", ""),
        "noise": float(summary.get("action_noise", 0.0)),
        "scores": scores,
    }


def noise_rows(evals: list[dict], bars=DEFAULT_BARS) -> list[dict]:
    """One row per run and noise (the noiseless score alongside), runs in their given order."""
    runs: dict[str, dict] = {}
    for e in evals:
        run = runs.setdefault(e["run"], {"model": e["model"], "noiseless": None, "noisy": {}})
        if e["noise"] == 0:
            run["noiseless"] = float(np.mean(e["scores"]))
        else:
            run["noisy"].setdefault(e["noise"], []).extend(e["scores"])
    rows = []
    for name, run in runs.items():
        if run["noiseless"] is None:
            raise ValueError(f"run {name}: no result without --action-noise")
        for noise, scores in sorted(run["noisy"].items()):
            values = np.asarray(scores)
            row = {
                "run": name,
                "model": run["model"],
                "noise": noise,
                "noiseless": round(run["noiseless"], 4),
                "episodes": len(values),
                "mean": round(float(values.mean()), 4),
                "std": round(float(values.std()), 4),
                "min": round(float(values.min()), 4),
                "max": round(float(values.max()), 4),
            }
            for bar in bars:
                row[f"share_at_{bar}"] = round(float((values >= bar).mean()), 4)
            rows.append(row)
    return rows


def summarise(rows: list[dict], bars=DEFAULT_BARS) -> dict:
    """Per noise over the runs: median std, and the runs whose episodes straddle a bar."""
    out = {}
    for noise in sorted({r["noise"] for r in rows}):
        these = [r for r in rows if r["noise"] == noise]
        entry = {
            "runs": len(these),
            "median_std": round(float(np.median([r["std"] for r in these])), 4),
            "max_std": round(float(max(r["std"] for r in these)), 4),
        }
        for bar in bars:
            share = [r[f"share_at_{bar}"] for r in these]
            entry[f"straddle_{bar}"] = sum(0 < s < 1 for s in share)
            entry[f"noiseless_pass_{bar}"] = sum(r["noiseless"] >= bar for r in these)
            entry[f"mean_pass_{bar}"] = sum(r["mean"] >= bar for r in these)
        out[f"{noise:g}"] = entry
    return out


def score_noise(paths: list[Path], out: Path, bars=DEFAULT_BARS, scenario: str = "base") -> dict:
    """Reads the results, writes OUT (PNG), OUT.csv and OUT.json; returns the summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    evals = [read_eval(p, scenario) for p in paths]
    rows = noise_rows(evals, bars)
    summary = summarise(rows, bars)
    out = Path(out)
    write_csv(out.with_suffix(".csv"), rows)
    out.with_suffix(".json").write_text(
        json.dumps({"bars": list(bars), "noise": summary}, indent=2)
    )

    names = list(dict.fromkeys(r["run"] for r in rows))
    noises = sorted({r["noise"] for r in rows})
    fig, ax = plt.subplots(figsize=(8, 0.45 * len(names) + 1.6))
    colours = plt.get_cmap("viridis")(np.linspace(0.15, 0.8, len(noises)))
    by_run = {}
    for e in evals:
        by_run.setdefault(e["run"], []).append(e)
    for y, name in enumerate(names):
        for e in by_run[name]:
            if e["noise"] == 0:
                ax.plot(np.mean(e["scores"]), y, "kD", ms=6, zorder=3)
                continue
            i = noises.index(e["noise"])
            offset = (i - (len(noises) - 1) / 2) * 0.22
            ax.plot(
                e["scores"],
                np.full(len(e["scores"]), y + offset),
                "o",
                ms=3.5,
                alpha=0.65,
                color=colours[i],
                zorder=2,
            )
    for bar in bars:
        ax.axvline(bar, color="grey", ls="--", lw=0.8)
    ax.set_yticks(range(len(names)), [Path(n).name for n in names])
    ax.invert_yaxis()
    ax.set_xlabel(f"{scenario} success (one episode)")
    handles = [plt.Line2D([], [], color="k", marker="D", ls="", label="no noise")]
    handles += [
        plt.Line2D([], [], color=colours[i], marker="o", ls="", label=f"noise {n:g}")
        for i, n in enumerate(noises)
    ]
    ax.legend(handles=handles, loc="center", fontsize=8)
    ax.set_title(
        "One policy, one deterministic episode, and the same under a tiny action noise", fontsize=10
    )
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return summary


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "score-noise",
        help="how far a deterministic episode's score moves under a tiny action noise",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("evals", nargs="+", type=Path, help="vacm eval JSON results")
    parser.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    parser.add_argument("--scenario", default="base")
    parser.add_argument(
        "--bars", default=",".join(str(b) for b in DEFAULT_BARS), help="comma-separated bars"
    )

    def handle(args) -> None:
        bars = tuple(float(b) for b in args.bars.split(","))
        summary = score_noise(args.evals, args.out, bars, args.scenario)
        print(json.dumps(summary, indent=2))
        print(f"written to {args.out}")

    parser.set_defaults(handler=handle)
