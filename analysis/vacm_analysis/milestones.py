"""When runs reach success bars, from their deterministic in-run evaluations.

    python -m vacm_analysis milestones RUN [RUN | FIGURE.csv:RUN ...] --out milestones.png
    python -m vacm_analysis milestones ... --bars 0.7,0.9,0.95 --cores-per-run 1

For each run and bar: the first evaluation at or above the bar (env steps, wall seconds
of the run's active time, which leaves out the pauses of a resumed run, and core-minutes
at ``--cores-per-run``, with the CPUs the run ran on), and the share of the
run's later evaluations that stayed at or above it (does a run that got there hold it?).
For each bar over the runs: how many reached it, and the median and the worst env steps and
core-minutes of those that did. On the valve task 0.7 marks leaving the 0.52 plateau
(a policy that pushes once and holds), 0.9 the screening's pass and 0.95 the confirmation's.

A first crossing is a time, not a score: it says when a run got there, not what it ends
with (score a run's final policy with ``vacm eval --policy last``).

Writes the figure (one row a run: its evaluations' span, a marker where each bar was
first reached, the last evaluation's value at the right), the rows as CSV beside it and
the per-bar summary as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from .curves import Curve, read_curve
from .tables import write_csv

DEFAULT_BARS = (0.7, 0.9, 0.95)


def run_milestones(curve: Curve, bars=DEFAULT_BARS, cores_per_run: float = 1.0) -> list[dict]:
    """One row per bar: where ``curve``'s evaluations first reached it, and whether they
    held it afterwards."""
    evals = sorted(curve.evals)
    if not evals:
        raise ValueError(f"run {curve.label} has no deterministic evaluations")
    end_steps, _, end_success = evals[-1]
    rows = []
    for bar in bars:
        first = next((i for i, (_, _, s) in enumerate(evals) if s >= bar), None)
        row = {
            "run": curve.label,
            "bar": bar,
            "first_env_steps": None,
            "first_wall_s": None,
            "first_core_minutes": None,
            "held_after": None,
            "end_env_steps": end_steps,
            "end_success": end_success,
            # Core-minutes compare only on one machine kind; a resumed run may have had two.
            "machines": "; ".join(curve.machines),
        }
        if first is not None:
            steps, hours, _ = evals[first]
            later = [s for _, _, s in evals[first + 1 :]]
            row["first_env_steps"] = steps
            if hours is not None:
                row["first_wall_s"] = round(hours * 3600, 1)
                row["first_core_minutes"] = round(hours * 60 * cores_per_run, 1)
            row["held_after"] = float(np.mean([s >= bar for s in later])) if later else None
        rows.append(row)
    return rows


def summary(rows: list[dict]) -> dict[str, dict]:
    """Per bar: runs, how many reached it, and the median and worst env steps and
    core-minutes over those that did (the worst is the largest; runs that never reached
    the bar are counted, not timed)."""
    out = {}
    for bar in sorted({r["bar"] for r in rows}):
        of_bar = [r for r in rows if r["bar"] == bar]
        reached = [r for r in of_bar if r["first_env_steps"] is not None]
        steps = [r["first_env_steps"] for r in reached]
        minutes = [r["first_core_minutes"] for r in reached if r["first_core_minutes"] is not None]
        out[f"{bar:g}"] = {
            "runs": len(of_bar),
            "machines": sorted({m for r in of_bar for m in r["machines"].split("; ") if m}),
            "reached": len(reached),
            "median_env_steps": float(np.median(steps)) if steps else None,
            "worst_env_steps": max(steps) if steps else None,
            "median_core_minutes": float(np.median(minutes)) if minutes else None,
            "worst_core_minutes": max(minutes) if minutes else None,
        }
    return out


def milestones(
    curves: list[Curve], out: Path, bars=DEFAULT_BARS, cores_per_run: float = 1.0
) -> dict[str, dict]:
    """Writes ``out`` (PNG), its rows as CSV and the summary as JSON beside it; returns the
    summary."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    names = [c.label for c in curves]
    if len(set(names)) != len(names):
        raise ValueError("runs must have distinct names")
    rows = [row for curve in curves for row in run_milestones(curve, bars, cores_per_run)]
    out.parent.mkdir(parents=True, exist_ok=True)
    figure, axes = plt.subplots(figsize=(9, 0.45 * len(curves) + 1.4), dpi=120)
    markers = ["o", "s", "*", "D", "^"]
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for y, curve in enumerate(curves):
        evals = sorted(curve.evals)
        axes.plot([evals[0][0], evals[-1][0]], [y, y], color="0.8", lw=3, zorder=1)
        axes.annotate(
            f"{evals[-1][2]:.2f}",
            (evals[-1][0], y),
            xytext=(9, 0),
            textcoords="offset points",
            va="center",
            fontsize=8,
        )
    for b, bar in enumerate(bars):
        ys = [names.index(r["run"]) for r in rows if r["bar"] == bar and r["first_env_steps"]]
        xs = [r["first_env_steps"] for r in rows if r["bar"] == bar and r["first_env_steps"]]
        axes.scatter(
            xs,
            ys,
            marker=markers[b % len(markers)],
            color=colours[b % len(colours)],
            label=f"first at >= {bar:g}",
            zorder=2,
        )
    right = max(max(c.evals)[0] for c in curves)
    axes.set_xlim(0, right * 1.08)  # room for the last values' labels
    axes.set_yticks(range(len(curves)), names, fontsize=8)
    axes.invert_yaxis()
    axes.set_xlabel("env steps (deterministic evaluations; the number: the last one)")
    axes.legend(fontsize=8, loc="lower center", bbox_to_anchor=(0.5, 1.0), ncol=len(bars))
    axes.grid(axis="x", alpha=0.3)
    figure.tight_layout()
    figure.savefig(out)
    plt.close(figure)
    write_csv(out.with_suffix(".csv"), rows)
    result = summary(rows)
    out.with_suffix(".json").write_text(
        json.dumps({"cores_per_run": cores_per_run, "bars": result}, indent=1) + "\n"
    )
    return result


def add_parser(commands) -> None:
    parser = commands.add_parser("milestones", help="when runs first reach success bars")
    parser.add_argument("runs", nargs="+", metavar="RUN | FIGURE.csv:RUN")
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument(
        "--bars",
        default=",".join(f"{b:g}" for b in DEFAULT_BARS),
        help="comma-separated success bars",
    )
    parser.add_argument(
        "--cores-per-run",
        type=float,
        default=1.0,
        help="cores each run had (2 runs side by side on 2 cores: 1), for core-minutes",
    )

    def handle(args) -> None:
        bars = tuple(float(b) for b in args.bars.split(","))
        if not bars or any(not 0.0 < b <= 1.0 for b in bars):
            raise ValueError(f"--bars {args.bars!r}: each bar must be in (0, 1]")
        result = milestones(
            [read_curve(run) for run in args.runs], args.out, bars, args.cores_per_run
        )
        for bar, figures in result.items():

            def shown(value):
                return "-" if value is None else f"{value:g}"

            print(
                f">= {bar}: {figures['reached']} of {figures['runs']} runs; env steps median "
                f"{shown(figures['median_env_steps'])}, worst {shown(figures['worst_env_steps'])}"
                f"; core-minutes median {shown(figures['median_core_minutes'])}, worst "
                f"{shown(figures['worst_core_minutes'])}"
            )
        machines = sorted({m for figures in result.values() for m in figures["machines"]})
        print(f"on: {'; '.join(machines) or 'machines not recorded'}")
        print(f"written to {args.out}")

    parser.set_defaults(handler=handle)
