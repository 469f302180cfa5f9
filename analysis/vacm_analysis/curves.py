"""Figures of training runs, from their ``metrics.jsonl``.

    python -m vacm_analysis curves RUN [RUN ...] --out curves.png
    python -m vacm_analysis curves RUN OLD-FIGURE.csv:OLD-RUN --out curves.png

Learning curves: success rate (eq. 6, mean over each episode) against env steps and against
wall time, one line per run (training episodes smoothed over 20 episodes, leaving out the
ones an env played itself, ``executed_steps`` > 0, such as the valve's scripted episodes;
deterministic evaluations as markers, the one whose weights the run kept in ``best/`` as a star).
Also writes the plotted data as ``curves.csv`` beside the image; a run whose folder is gone
is drawn again from such a CSV (``FIGURE.csv:RUN``, the CSV's ``run`` column).

    python -m vacm_analysis gaps RUN RUN [RUN ...] --after STEPS --out gaps.json

How far apart runs' curves are, pair by pair, from ``--after`` env steps on: the mean
absolute difference of their deterministic evaluations and of their training episodes'
success, each averaged in bins of ``--bin`` env steps, over the bins both runs have (a
resumed run's schedule counts from the step it resumed at, so its evaluations can sit a
few env steps off the other runs': binning pairs them). Two runs
of one seed differ (the learner is asynchronous), so a run is compared with the others by
these gaps, not by equality.
"""

from __future__ import annotations

import csv
import json
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from vacm_analysis.tables import refuse_overwriting, write_csv


def policy_episodes(metrics: dict[str, list[dict]]) -> list[dict]:
    """The training episodes the learner's policy played: not those whose env played its own
    actions (``executed_steps`` > 0, a scripted behaviour), which measure the script."""
    return [e for e in metrics.get("episode", []) if not e.get("executed_steps", 0)]


def read_metrics(run: Path) -> dict[str, list[dict]]:
    records: dict[str, list[dict]] = {}
    with open(run / "metrics.jsonl") as lines:
        for line in lines:
            record = json.loads(line)
            records.setdefault(record["kind"], []).append(record)
    return records


def read_best(run: Path) -> dict | None:
    """The run's best evaluation (`best/best.json`, written by the learner), if any."""
    path = run / "best" / "best.json"
    return json.loads(path.read_text()) if path.exists() else None


def smooth(values: np.ndarray, window: int) -> np.ndarray:
    if len(values) < window:
        return values
    kernel = np.ones(window) / window
    return np.convolve(values, kernel, mode="valid")


@dataclass
class Curve:
    """One run's plotted data: training episodes, deterministic evaluations and the kept
    best policy, wall time in hours of the run's active time from its first record."""

    label: str
    train: list[tuple[int, float, float]] = field(default_factory=list)  # steps, hours, success
    evals: list[tuple[int, float, float]] = field(default_factory=list)
    best: tuple[int, float | None, float] | None = None
    machines: list[str] = field(default_factory=list)  # CPUs of the run's invocations


def read_invocations(run: Path) -> list[dict]:
    """The run's invocations (`runs.jsonl`, one line each: ``started``, ``cpu``, ...), in
    order; empty for a run folder older than that file."""
    path = run / "runs.jsonl"
    if not path.is_file():
        return []
    return [json.loads(line) for line in path.read_text().splitlines() if line.strip()]


def active_clock(times: list[float], starts: list[float]):
    """Maps a record's time to the seconds the run had been running by then: each
    invocation's time since it started, after the whole of the invocations before it, so
    the hours or days between a stopped run and its resumption do not count.

    ``starts`` are the invocations' start times (the first is replaced by the first
    record's time, so a run of one invocation counts from its first record); an
    invocation's length runs to its last record."""
    first = min(times)
    begins = [first] + sorted(s for s in starts[1:] if s > first)
    ends = [
        max((t for t in times if begin <= t < nxt), default=begin)
        for begin, nxt in zip(begins, begins[1:] + [float("inf")], strict=True)
    ]
    offsets = np.concatenate([[0.0], np.cumsum([e - b for b, e in zip(begins, ends, strict=True)])])

    def seconds(time: float) -> float:
        i = int(np.searchsorted(begins, time, side="right")) - 1
        return float(offsets[i] + time - begins[i])

    return seconds


def run_curve(run: Path) -> Curve:
    """A run folder's curve, from its ``metrics.jsonl``, ``runs.jsonl`` and
    ``best/best.json``. Wall time is the run's active time (``active_clock``)."""
    metrics = read_metrics(run)
    invocations = read_invocations(run)
    times = [r["time"] for kind in metrics.values() for r in kind]
    clock = active_clock(times, [float(i["started"]) for i in invocations if "started" in i])

    def hours(record: dict) -> float:
        return clock(record["time"]) / 3600

    curve = Curve(run.name)
    curve.machines = list(dict.fromkeys(i["cpu"] for i in invocations if i.get("cpu")))
    curve.train = [(e["env_steps"], hours(e), e["success"]) for e in policy_episodes(metrics)]
    evals = metrics.get("eval", [])
    curve.evals = [(e["env_steps"], hours(e), e["success_mean"]) for e in evals]
    best = read_best(run)
    if best is not None:
        # Where the first evaluation at least that good was recorded, for the time panel.
        match = next((e for e in evals if e["env_steps"] == best["env_steps"]), None)
        curve.best = (best["env_steps"], None if match is None else hours(match), best["success"])
    return curve


def csv_curve(path: Path, name: str) -> Curve:
    """Run ``name``'s curve from a CSV this module wrote beside an earlier figure (so a run
    whose folder is gone can be drawn again beside new ones)."""
    curve = Curve(name)
    with open(path) as handle:
        for row in csv.DictReader(handle):
            if row["run"] != name:
                continue
            hours = float(row["wall_s"]) / 3600 if row["wall_s"] else None
            point = (int(row["env_steps"]), hours, float(row["success"]))
            if row["kind"] == "train":
                curve.train.append(point)
            elif row["kind"] == "eval":
                curve.evals.append(point)
            elif row["kind"] == "best":
                curve.best = point
    if not curve.train and not curve.evals:
        raise ValueError(f"{path} has no rows of run {name!r}")
    return curve


def figure_source(source: str | Path) -> tuple[Path, str] | None:
    """``FIGURE.csv:RUN`` as (the CSV, RUN); None for a run folder."""
    path, sep, name = str(source).rpartition(":")
    return (Path(path), name) if sep and path.endswith(".csv") else None


def read_curve(source: str | Path) -> Curve:
    """A run folder, or ``FIGURE.csv:RUN`` for run RUN of an earlier figure's data."""
    if figure := figure_source(source):
        return csv_curve(*figure)
    run = Path(source)
    if not (run / "metrics.jsonl").is_file():
        raise ValueError(f"{run} has no metrics.jsonl (nor is it FIGURE.csv:RUN)")
    return run_curve(run)


def curves(runs: list[Path | str | Curve], out: Path, window: int = 20) -> None:
    """Two panels: success against env steps, and against wall time in hours (the run's
    active time from its first record: a resumed run's pause does not count)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure, (by_steps, by_time) = plt.subplots(1, 2, figsize=(12, 4.2), dpi=120, sharey=True)
    rows = []
    for run in runs:
        curve = run if isinstance(run, Curve) else read_curve(run)
        label = curve.label
        color = None
        if curve.train:
            steps, hours, success = (
                np.array(c, dtype=float) for c in zip(*curve.train, strict=True)
            )
            smoothed = smooth(success, window)
            cut = len(steps) - len(smoothed)
            (line,) = by_steps.plot(steps[cut:], smoothed, label=f"{label} (training)")
            color = line.get_color()
            by_time.plot(hours[cut:], smoothed, color=color)
            rows += [(label, "train", s, _seconds(h), v) for s, h, v in curve.train]
        if curve.evals:
            steps, hours, means = zip(*curve.evals, strict=True)
            (line,) = by_steps.plot(
                steps, means, "o--", color=color, label=f"{label} (deterministic eval)"
            )
            color = line.get_color()
            by_time.plot(hours, means, "o--", color=color)
            rows += [(label, "eval", s, _seconds(h), v) for s, h, v in curve.evals]
        if curve.best is not None:
            steps, hours, success = curve.best
            by_steps.plot(steps, success, "*", ms=13, color=color)
            if hours is not None:
                by_time.plot(hours, success, "*", ms=13, color=color)
            rows.append((label, "best", steps, None, success))
    for axis in (by_steps, by_time):
        axis.axhline(0.4175, color="grey", lw=0.8, ls=":", label="zero action (0.418)")
        axis.axhline(0.890, color="grey", lw=0.8, ls="-.", label="scripted gait (0.89)")
        axis.axhline(0.9, color="black", lw=0.6, ls="--", label="target (0.9)")
        axis.set_ylim(0, 1)
        axis.grid(alpha=0.3)
    by_steps.set_xlabel("env steps")
    by_time.set_xlabel("wall time (hours)")
    by_steps.set_ylabel("success rate (eq. 6)")
    by_steps.legend(fontsize=7, loc="lower right")
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    with open(out.with_suffix(".csv"), "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["run", "kind", "env_steps", "wall_s", "success"])
        writer.writerows(rows)
    print(f"wrote {out} and {out.with_suffix('.csv')}")


def _seconds(hours: float | None) -> float | None:
    return None if hours is None else round(hours * 3600, 1)


def binned_success(
    records: list[dict], after: int, width: int, key: str = "success"
) -> dict[int, float]:
    """Records' mean ``key`` per bin of ``width`` env steps (the bin's start), for records
    past ``after``."""
    bins: dict[int, list[float]] = {}
    for e in records:
        if e["env_steps"] > after:
            bins.setdefault(e["env_steps"] // width * width, []).append(e[key])
    return {start: float(np.mean(values)) for start, values in bins.items()}


def gaps(runs: list[Path], after: int, width: int = 2500) -> list[dict]:
    """Every pair's mean absolute gap in binned evaluation and training success past
    ``after`` env steps, over the bins both runs have (``points`` says how many)."""
    curves_of = {}
    for run in runs:
        metrics = read_metrics(run)
        evals = binned_success(metrics.get("eval", []), after, width, "success_mean")
        curves_of[run.name] = (evals, binned_success(policy_episodes(metrics), after, width))
    if len(curves_of) != len(runs):
        raise ValueError("runs must have distinct folder names")
    rows = []
    names = list(curves_of)
    for i, first in enumerate(names):
        for second in names[i + 1 :]:
            row = {"runs": [first, second]}
            for measure, index in (("eval", 0), ("train", 1)):
                a, b = curves_of[first][index], curves_of[second][index]
                common = sorted(set(a) & set(b))
                row[f"{measure}_points"] = len(common)
                row[f"{measure}_mean_abs_gap"] = (
                    float(np.mean([abs(a[k] - b[k]) for k in common])) if common else None
                )
            rows.append(row)
    return rows


def model_curves(runs: list[Path], out: Path) -> list[dict]:
    """Table I's learning curves: for each model, the deterministic evaluations of its
    seeds' runs, their mean and their range (min to max) at each evaluated env step,
    against env steps and against wall time (the seeds' mean wall time to that step).

    Writes ``out`` (PNG) and the plotted data as CSV beside it; returns the rows.
    """
    import tomllib

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    by_model: dict[str, dict[int, list[tuple[float, float]]]] = {}
    for run in runs:
        model = tomllib.loads((run / "config.toml").read_text())["model"]["kind"]
        metrics = read_metrics(run)
        start = min(r["time"] for kind in metrics.values() for r in kind)
        points = by_model.setdefault(model, {})
        for evaluation in metrics.get("eval", []):
            points.setdefault(int(evaluation["env_steps"]), []).append(
                (float(evaluation["success_mean"]), evaluation["time"] - start)
            )
    rows = []
    figure, (by_steps, by_time) = plt.subplots(1, 2, figsize=(12, 4.2), dpi=120, sharey=True)
    order = ("sac", "vision", "cognition", "vacm")
    for model in sorted(by_model, key=lambda m: order.index(m) if m in order else len(order)):
        steps = sorted(by_model[model])
        values = [np.array([v for v, _ in by_model[model][s]]) for s in steps]
        hours = [np.mean([t for _, t in by_model[model][s]]) / 3600 for s in steps]
        mean = np.array([v.mean() for v in values])
        low, high = np.array([v.min() for v in values]), np.array([v.max() for v in values])
        seeds = max(len(v) for v in values)
        (line,) = by_steps.plot(
            steps, mean, "o-", ms=3, label=f"{model} ({seeds} seed{'s' if seeds != 1 else ''})"
        )
        by_steps.fill_between(steps, low, high, color=line.get_color(), alpha=0.2)
        by_time.plot(hours, mean, "o-", ms=3, color=line.get_color())
        by_time.fill_between(hours, low, high, color=line.get_color(), alpha=0.2)
        rows += [
            {
                "model": model,
                "env_steps": s,
                "seeds": len(v),
                "mean": float(v.mean()),
                "min": float(v.min()),
                "max": float(v.max()),
                "wall_s": round(h * 3600, 1),
            }
            for s, v, h in zip(steps, values, hours, strict=True)
        ]
    for axis in (by_steps, by_time):
        axis.axhline(0.9, color="black", lw=0.6, ls="--")
        axis.set_ylim(0, 1)
        axis.grid(alpha=0.3)
    by_steps.set_xlabel("env steps")
    by_time.set_xlabel("wall time (hours, mean over seeds)")
    # Two lines: on one the label ran past the figure's height.
    by_steps.set_ylabel("deterministic success on base\n(mean; band: min-max over seeds)")
    by_steps.legend(fontsize=8, loc="lower right")
    figure.tight_layout()
    out.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(out)
    plt.close(figure)
    write_csv(
        out.with_suffix(".csv"),
        rows,
        ["model", "env_steps", "seeds", "mean", "min", "max", "wall_s"],
    )
    return rows


def add_parser(commands) -> None:
    curve = commands.add_parser("curves", help="success rate against env steps and wall time")
    curve.add_argument("runs", nargs="+", metavar="RUN | FIGURE.csv:RUN")
    curve.add_argument("--out", type=Path, required=True)
    curve.add_argument("--window", type=int, default=20)

    def handle(args) -> None:
        for source in args.runs:
            if figure := figure_source(source):
                # An earlier figure's CSV may hold runs whose folders are gone.
                refuse_overwriting(figure[0], args.out)
        curves([read_curve(run) for run in args.runs], args.out, args.window)

    curve.set_defaults(handler=handle)

    gap = commands.add_parser("gaps", help="pairwise distances between runs' curves")
    gap.add_argument("runs", nargs="+", type=Path)
    gap.add_argument("--after", type=int, default=0, help="env steps: compare past this")
    gap.add_argument("--bin", type=int, default=2500, help="env steps per training bin")
    gap.add_argument("--out", type=Path, help="also write the rows as JSON here")

    def handle_gaps(args) -> None:
        if len(args.runs) < 2:
            raise ValueError("gaps compares at least two runs")
        for run in args.runs:
            if not (run / "metrics.jsonl").is_file():
                raise ValueError(f"{run} has no metrics.jsonl")
        rows = gaps(args.runs, args.after, args.bin)
        for row in rows:

            def shown(value):
                return "-" if value is None else f"{value:.3f}"

            print(
                f"{row['runs'][0]} vs {row['runs'][1]}: eval {shown(row['eval_mean_abs_gap'])}"
                f" ({row['eval_points']} points), train {shown(row['train_mean_abs_gap'])}"
                f" ({row['train_points']} bins)"
            )
        if args.out is not None:
            args.out.parent.mkdir(parents=True, exist_ok=True)
            args.out.write_text(
                json.dumps({"after": args.after, "bin": args.bin, "pairs": rows}, indent=1) + "\n"
            )

    gap.set_defaults(handler=handle_gaps)
