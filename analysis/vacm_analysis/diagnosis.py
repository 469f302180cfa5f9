"""Why a run stalls where another learns: figures of ``vacm diagnose`` JSONs and of the
training signals in runs' ``metrics.jsonl``.

    python -m vacm_analysis diagnosis --out PREFIX
        [--episodes FILE.json[@LABEL] ...] [--runs RUN ...]
        [--window 20] [--bin 5000] [--tau 0.025] [--action-dim 6]

Writes, each as a PNG with its plotted data as CSV beside it (same stem):

- ``PREFIX-episode.png`` (with ``--episodes``): one column per JSON, the deterministic
  episode of one of its diagnoses (the last one, or the one labelled LABEL in
  ``FILE.json@LABEL``; the same file may come twice with two labels): valve and target
  angle; the six squashed actions, with the share of saturated actions (|tanh(mean)| above
  the JSON's ``saturated_above``); min(Q1, Q2) beside the observed returns ``return_boot``
  and ``return_mc``. CSV: one row per step.
- ``PREFIX-training.png`` (with ``--runs``): against env steps, the policy's entropy (and
  its target, ``target_entropy_per_dim`` times ``--action-dim``), the temperature alpha,
  the critic's gradient norm before the clip (and ``grad_clip``), the share of train
  records per ``--bin`` env steps whose norm exceeds the clip (how often the clip bites),
  Q, the auxiliary loss and the deterministic evaluations. Train records are smoothed by
  a rolling median over ``--window`` records; the legend says whether the run's last
  evaluation reached 0.9 ("learned") or not ("stalled"). CSV, long: ``run``,
  ``env_steps_bin`` (the bin's first env step), ``metric``, ``value`` (per bin: the
  median of the train records, the clip-bite share, their count, the mean evaluation).
- ``PREFIX-snapshots.png`` (when a JSON holds more than one diagnosis with env steps):
  success, Q minus return, the auxiliary head's R², the saturated share and each layer's
  tau-dormant share (``--tau``, the nearest the JSON measured) against env steps.
  CSV, long: ``source``, ``label``, ``env_steps``, ``metric``, ``value``.

- ``PREFIX-gait.png`` (with ``--episodes``): each diagnosis's success against the share
  of steps that turned the valve, in the episode's first half and in its second
  (``gait``). CSV: a row per diagnosis.

- ``PREFIX-starts.png`` (with ``--episodes`` whose JSON played episodes from several valve
  angles: ``vacm diagnose --episodes N --env-option valve_start=random``): per JSON, each
  episode's final valve angle against its starting one, coloured by success. CSV: a row
  per episode.

It also prints one line per diagnosis: label, success, saturated share, Q minus return,
auxiliary R², mean dormant share over layers, and the gait (``gait``): the share of steps
that turned the valve, in the first and the second half, the mean advance on those steps
(rad), and the valve's and the target's final angles.

A run still being written may end in a half-written line; that line is skipped.
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vacm_analysis.tables import write_csv

# A run "learned" when its last deterministic evaluation reached the paper's 0.9.
LEARNED = 0.9
# The learner's defaults, for a config.toml that leaves them out.
TARGET_ENTROPY_PER_DIM = -1.0
GRAD_CLIP = 10.0
# The train records' columns drawn (and binned), in panel order.
TRAIN_METRICS = ("entropy", "alpha", "critic_grad_norm", "q_mean", "auxiliary_loss")


def _info(step: dict, key: str) -> float:
    """A step's info scalar, NaN where the env reports none (or JSON's null for NaN)."""
    value = step.get(key)
    return float("nan") if value is None else float(value)


@dataclass
class Episode:
    """One ``--episodes`` argument: a diagnose JSON and the diagnosis chosen from it."""

    path: Path
    document: dict
    entry: dict

    @property
    def name(self) -> str:
        return self.path.stem

    @property
    def title(self) -> str:
        doc = self.document
        steps = self.entry.get("env_steps")
        at = f"{steps:,} env steps" if steps is not None else self.entry["label"]
        scenario = "" if doc.get("scenario", "base") == "base" else f" · {doc['scenario']}"
        return f"{doc['model']} seed {doc['seed']}{scenario} · {at}"


def split_episode_argument(text: str) -> tuple[Path, str | None]:
    """``FILE.json@LABEL`` -> (FILE.json, LABEL); a path without ``@LABEL`` -> (path, None).
    Only an ``@`` after ``.json`` splits, so a folder named with ``@`` still reads."""
    path, sep, label = text.rpartition("@")
    if sep and path.endswith(".json") and label:
        return Path(path), label
    return Path(text), None


def read_episode(text: str) -> Episode:
    path, label = split_episode_argument(text)
    if not path.is_file():
        raise ValueError(f"{path} is not a file")
    document = json.loads(path.read_text())
    entries = document.get("diagnoses") or []
    if not entries:
        raise ValueError(f"{path} holds no diagnoses")
    if label is None:
        return Episode(path, document, entries[-1])
    for entry in entries:
        if entry["label"] == label:
            return Episode(path, document, entry)
    labels = ", ".join(e["label"] for e in entries)
    raise ValueError(f"{path} has no diagnosis labelled {label!r} (it has {labels})")


def tau_index(document: dict, tau: float) -> int:
    """The index of the JSON's dormancy threshold nearest ``tau``."""
    taus = np.asarray(document.get("taus", [0.0, 0.025]), dtype=float)
    return int(np.argmin(np.abs(taus - tau)))


def number(value) -> float:
    """A JSON number, or NaN for the ``null`` that serde writes for a NaN."""
    return float("nan") if value is None else float(value)


def mean_dormant(entry: dict, index: int) -> float:
    shares = [number(layer["dormant"][index]) for layer in entry.get("dormant", [])]
    return float(np.nanmean(shares)) if shares else float("nan")


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def _thousands(axis) -> None:
    """Env steps as 5k, 10k, ...: full numbers overlap on a narrow panel."""
    from matplotlib.ticker import FuncFormatter

    axis.xaxis.set_major_formatter(FuncFormatter(lambda x, _: f"{x / 1000:g}k"))


def episode_figure(episodes: list[Episode], out: Path) -> list[dict]:
    """Three rows per chosen diagnosis: where the valve goes, what the policy commands, and
    whether the critics' values match the returns the episode then gave (a critic far off
    the returns misleads the actor; actions pinned at +-1 have no gradient through tanh)."""
    plt = _pyplot()
    columns = len(episodes)
    figure, axes = plt.subplots(
        3, columns, figsize=(4.8 * columns + 0.6, 9), dpi=120, sharex="col", squeeze=False
    )
    rows = []
    dims = max(len(e.entry["steps"][0]["action"]) if e.entry["steps"] else 0 for e in episodes)
    for column, episode in enumerate(episodes):
        steps = episode.entry["steps"]
        t = np.array([s["t"] for s in steps])
        # Info scalars are the env's own (the valve env's angles); absent ones are NaN.
        valve = np.array([_info(s, "valve_angle") for s in steps])
        target = np.array([_info(s, "target_angle") for s in steps])
        action = np.array([s["action"] for s in steps]).reshape(len(steps), -1)
        q_min = np.minimum([s["q1"] for s in steps], [s["q2"] for s in steps])
        boot = np.array([s["return_boot"] for s in steps])
        mc = np.array([s["return_mc"] for s in steps])
        angles, actions, values = axes[:, column]

        angles.plot(t, valve, label="valve")
        angles.plot(t, target, "--", color="black", lw=1, label="target")
        angles.set_title(
            f"{episode.title}\nsuccess {number(episode.entry.get('success')):.3f}", fontsize=9
        )
        angles.set_ylabel("angle (rad)")

        by_dim = episode.entry.get("saturated_by_dim") or [float("nan")] * action.shape[1]
        for dim in range(action.shape[1]):
            actions.plot(t, action[:, dim], lw=1, label=f"a{dim} ({number(by_dim[dim]):.0%} sat.)")
        bound = episode.document.get("saturated_above", 0.99)
        for edge in (-bound, bound):
            actions.axhline(edge, color="grey", lw=0.6, ls=":")
        # Headroom above +1 for the legend, so that it hides no action.
        actions.set_ylim(-1.08, 1.42)
        actions.set_yticks([-1, -0.5, 0, 0.5, 1])
        actions.set_title(
            f"actions (squashed); saturated {number(episode.entry.get('saturated_share')):.1%}",
            fontsize=9,
        )
        actions.set_ylabel("action")
        actions.legend(fontsize=6, ncol=3, loc="upper center", borderaxespad=0.2, columnspacing=1)

        values.plot(t, q_min, label="min(Q1, Q2)")
        values.plot(t, boot, label="return_boot")
        values.plot(t, mc, ":", label="return_mc")
        gap = number(episode.entry.get("q_minus_return"))
        values.set_title(f"values (reward-scaled); Q - return {gap:+.2f}", fontsize=9)
        values.set_ylabel("discounted return")
        values.set_xlabel("step")
        for axis in (angles, values):
            axis.legend(fontsize=7)
        for axis in axes[:, column]:
            axis.grid(alpha=0.3)

        for i, s in enumerate(steps):
            row = {
                "source": episode.name,
                "model": episode.document["model"],
                "seed": episode.document["seed"],
                "label": episode.entry["label"],
                "t": s["t"],
                "valve_angle": _info(s, "valve_angle"),
                "target_angle": _info(s, "target_angle"),
                "reward": s["reward"],
                "success": _info(s, "success"),
                "q1": s["q1"],
                "q2": s["q2"],
                "q_min": float(q_min[i]),
                "return_boot": s["return_boot"],
                "return_mc": s["return_mc"],
            }
            row |= {f"action{d}": float(a) for d, a in enumerate(s["action"])}
            rows.append(row)
    figure.tight_layout()
    figure.savefig(out)
    plt.close(figure)
    fields = ["source", "model", "seed", "label", "t", "valve_angle", "target_angle"]
    fields += [f"action{d}" for d in range(dims)]
    fields += ["q1", "q2", "q_min", "return_boot", "return_mc", "reward", "success"]
    write_csv(out.with_suffix(".csv"), rows, fields)
    return rows


def read_records(run: Path) -> dict[str, list[dict]]:
    """The run's records by kind; a last line cut short (a run still writing) is skipped."""
    records: dict[str, list[dict]] = {}
    lines = (run / "metrics.jsonl").read_text().splitlines()
    for number, line in enumerate(lines):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
        except json.JSONDecodeError:
            if number == len(lines) - 1:
                continue
            raise ValueError(f"{run / 'metrics.jsonl'} line {number + 1} is not JSON") from None
        records.setdefault(record["kind"], []).append(record)
    return records


def read_sac_config(run: Path) -> dict:
    path = run / "config.toml"
    sac = tomllib.loads(path.read_text()).get("sac", {}) if path.is_file() else {}
    return {
        "target_entropy_per_dim": float(sac.get("target_entropy_per_dim", TARGET_ENTROPY_PER_DIM)),
        "grad_clip": float(sac.get("grad_clip", GRAD_CLIP)),
    }


@dataclass
class Run:
    name: str
    train: dict[str, np.ndarray]  # column -> values, "env_steps" included
    evals: tuple[np.ndarray, np.ndarray]  # env steps, success_mean
    target_entropy: float
    grad_clip: float
    finished: bool  # the learner wrote summary.json

    @property
    def final_success(self) -> float | None:
        steps, success = self.evals
        return float(success[np.argmax(steps)]) if len(steps) else None

    @property
    def legend(self) -> str:
        final = self.final_success
        if final is None:
            return f"{self.name} (no eval yet)"
        status = "learned" if final >= LEARNED else "stalled"
        unfinished = "" if self.finished else ", unfinished"
        return f"{self.name} ({status}, last eval {final:.2f}{unfinished})"


def read_run(run: Path, action_dim: int) -> Run:
    if not (run / "metrics.jsonl").is_file():
        raise ValueError(f"{run} has no metrics.jsonl")
    records = read_records(run)
    train = sorted(records.get("train", []), key=lambda r: r["env_steps"])
    columns = {"env_steps": np.array([r["env_steps"] for r in train], dtype=float)}
    for metric in TRAIN_METRICS:
        columns[metric] = np.array([r.get(metric, np.nan) for r in train], dtype=float)
    evals = sorted(records.get("eval", []), key=lambda r: r["env_steps"])
    config = read_sac_config(run)
    return Run(
        name=run.resolve().name,
        train=columns,
        evals=(
            np.array([e["env_steps"] for e in evals], dtype=float),
            np.array([e["success_mean"] for e in evals], dtype=float),
        ),
        target_entropy=config["target_entropy_per_dim"] * action_dim,
        grad_clip=config["grad_clip"],
        finished=(run / "summary.json").is_file(),
    )


def rolling_median(values: np.ndarray, window: int) -> np.ndarray:
    """Centred rolling median (shorter windows at the ends): a median, not a mean, since
    the gradient norm spikes by orders of magnitude from one record to the next."""
    import pandas as pd

    return pd.Series(values).rolling(window, center=True, min_periods=1).median().to_numpy()


def binned(run: Run, bin_steps: int) -> list[dict]:
    """Per ``bin_steps`` env steps: each train metric's median, the share of records whose
    gradient norm exceeds the clip, the records' count, and the mean evaluation."""
    rows = []
    steps = run.train["env_steps"]
    bins = (steps // bin_steps * bin_steps).astype(int)
    for start in np.unique(bins):
        inside = bins == start
        for metric in TRAIN_METRICS:
            values = run.train[metric][inside]
            if np.isfinite(values).any():
                rows.append((start, metric, float(np.nanmedian(values))))
        norms = run.train["critic_grad_norm"][inside]
        norms = norms[np.isfinite(norms)]
        if len(norms):
            rows.append((start, "clip_share", float(np.mean(norms > run.grad_clip))))
        rows.append((start, "train_records", int(inside.sum())))
    eval_steps, success = run.evals
    eval_bins = (eval_steps // bin_steps * bin_steps).astype(int)
    for start in np.unique(eval_bins):
        rows.append((start, "eval_success", float(success[eval_bins == start].mean())))
    rows.sort(key=lambda r: r[0])
    return [{"run": run.name, "env_steps_bin": int(s), "metric": m, "value": v} for s, m, v in rows]


def training_figure(runs: list[Run], out: Path, window: int = 20, bin_steps: int = 5000):
    """The SAC signals that tell a stall from learning: the entropy against its target and
    alpha (exploration), the critic's gradient and how often the clip cuts it (a critic
    update the clip keeps rescaling is an update of fixed size), Q and the auxiliary loss
    (the critic's and the encoder's fit), and the deterministic evaluations."""
    plt = _pyplot()
    figure, grid = plt.subplots(2, 4, figsize=(18, 8), dpi=120, sharex=True)
    panels = grid.ravel()
    entropy, alpha, norm, clip, q, auxiliary, success, legend = panels
    rows = []
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    handles = []
    for i, run in enumerate(runs):
        color = colors[i % len(colors)]
        steps = run.train["env_steps"]
        for axis, metric in zip((entropy, alpha, norm, q, auxiliary), TRAIN_METRICS, strict=True):
            values = run.train[metric]
            if len(values) and np.isfinite(values).any():
                axis.plot(steps, rolling_median(values, window), color=color, lw=1.2)
        run_rows = binned(run, bin_steps)
        shares = [(r["env_steps_bin"], r["value"]) for r in run_rows if r["metric"] == "clip_share"]
        if shares:
            starts, values = zip(*shares, strict=True)
            edges = [*starts, starts[-1] + bin_steps]
            clip.stairs(values, edges, baseline=None, color=color, lw=1.5)
        eval_steps, eval_success = run.evals
        success.plot(eval_steps, eval_success, "o-", ms=3, color=color)
        (handle,) = legend.plot([], [], color=color, lw=2, label=run.legend)
        handles.append(handle)
        rows += run_rows
    # Dashed references, one per distinct value: black when the runs share it, else in the
    # colour of the first run with it.
    for axis, attribute, name in (
        (entropy, "target_entropy", "target"),
        (norm, "grad_clip", "grad_clip"),
    ):
        shared = len({getattr(run, attribute) for run in runs}) == 1
        seen = set()
        for i, run in enumerate(runs):
            value = getattr(run, attribute)
            if value in seen:
                continue
            seen.add(value)
            color = "black" if shared else colors[i % len(colors)]
            axis.axhline(value, color=color, ls="--", lw=0.9, label=f"{name} {value:g}")
        axis.legend(fontsize=7, loc="upper right")
    success.axhline(LEARNED, color="black", lw=0.6, ls="--")
    entropy.set_title(f"policy entropy (nats; rolling median of {window} records)", fontsize=9)
    alpha.set_title("temperature alpha", fontsize=9)
    alpha.set_yscale("log")
    norm.set_title("critic gradient norm before the clip", fontsize=9)
    norm.set_yscale("log")
    clip.set_title(f"share of train records above grad_clip (per {bin_steps:,} steps)", fontsize=9)
    clip.set_ylim(-0.03, 1.03)
    q.set_title("Q mean (reward-scaled)", fontsize=9)
    auxiliary.set_title("auxiliary loss (privileged-state MSE)", fontsize=9)
    success.set_title("deterministic evaluation (success, eq. 6)", fontsize=9)
    success.set_ylim(0, 1)
    legend.axis("off")
    legend.legend(handles=handles, loc="center", fontsize=9, frameon=False)
    for axis in panels[:-1]:
        axis.grid(alpha=0.3)
        _thousands(axis)
    for axis in grid[1, :3]:
        axis.set_xlabel("env steps")
    # The legend's panel shares the x axis; label the last column's upper panel instead.
    grid[0, 3].set_xlabel("env steps")
    grid[0, 3].xaxis.set_tick_params(labelbottom=True)
    figure.tight_layout()
    figure.savefig(out)
    plt.close(figure)
    write_csv(out.with_suffix(".csv"), rows, ["run", "env_steps_bin", "metric", "value"])
    return rows


SNAPSHOT_METRICS = (
    ("success", "success (eq. 6)"),
    ("q_minus_return", "Q - return (reward-scaled)"),
    ("auxiliary_r2", "auxiliary head R²"),
    ("saturated_share", "saturated action share"),
)


def snapshot_entries(document: dict) -> list[dict]:
    entries = [e for e in document.get("diagnoses", []) if e.get("env_steps") is not None]
    return sorted(entries, key=lambda e: e["env_steps"])


def snapshots_figure(
    documents: list[tuple[str, dict]], out: Path, tau: float = 0.025
) -> list[dict]:
    """The diagnoses of one run's kept checkpoints, in order: when the critic's error, the
    encoder's fit, saturation and dormant units move, against when success does. One
    colour per JSON in the upper row; one panel per JSON below, one line per layer."""
    plt = _pyplot()
    per_row = 4
    lower = (len(documents) + per_row - 1) // per_row
    figure = plt.figure(figsize=(18, 4 * (1 + lower)), dpi=120)
    panels = figure.subplots(1 + lower, per_row, squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    rows = []
    for i, (name, document) in enumerate(documents):
        entries = snapshot_entries(document)
        steps = [e["env_steps"] for e in entries]
        color = colors[i % len(colors)]
        label = f"{name} ({document['model']} seed {document['seed']})"
        for axis, (metric, title) in zip(panels[0], SNAPSHOT_METRICS, strict=True):
            values = [number(e.get(metric)) for e in entries]
            axis.plot(steps, values, "o-", ms=3, color=color, label=label)
            axis.set_title(title, fontsize=9)
            rows += [
                {"source": name, "label": e["label"], "env_steps": s, "metric": metric, "value": v}
                for e, s, v in zip(entries, steps, values, strict=True)
            ]
        index = tau_index(document, tau)
        measured = document.get("taus", [0.0, 0.025])[index]
        axis = panels[1 + i // per_row][i % per_row]
        layers = [layer["layer"] for layer in entries[0].get("dormant", [])] if entries else []
        layer_colors = plt.get_cmap("tab10" if len(layers) <= 10 else "tab20").colors
        for j, layer in enumerate(layers):
            values = [
                next(
                    (number(d["dormant"][index]) for d in e["dormant"] if d["layer"] == layer),
                    np.nan,
                )
                for e in entries
            ]
            style = "--" if "critic" in layer else ":" if "encoder" in layer else "-"
            axis.plot(steps, values, style, marker="o", ms=3, color=layer_colors[j], label=layer)
            rows += [
                {
                    "source": name,
                    "label": e["label"],
                    "env_steps": s,
                    "metric": f"dormant[{measured:g}]:{layer}",
                    "value": v,
                }
                for e, s, v in zip(entries, steps, values, strict=True)
            ]
        axis.set_title(f"{label}: dormant share, tau {measured:g}", fontsize=9)
        axis.legend(fontsize=6, ncol=2)
        axis.set_ylim(bottom=0)
    panels[0][0].set_ylim(0, 1)
    panels[0][3].set_ylim(bottom=0)
    panels[0][1].axhline(0, color="black", lw=0.6)
    panels[0][0].legend(fontsize=7)
    for k, axis in enumerate(panels.ravel()):
        if k >= per_row + len(documents):
            axis.axis("off")
            continue
        axis.grid(alpha=0.3)
        axis.set_xlabel("env steps")
        _thousands(axis)
    figure.tight_layout()
    figure.savefig(out)
    plt.close(figure)
    write_csv(out.with_suffix(".csv"), rows, ["source", "label", "env_steps", "metric", "value"])
    return rows


# A step turns the valve when it advances by more than this (rad): two fifths of the
# target's pace (0.05 rad a step on the valve task).
TURNING_STEP = 0.02
# The target's advance per step on the valve task (rad): 0.5 rad/s x 0.1 s. It starts at
# the valve's angle, so the valve's start is the first step's target less this.
TARGET_STEP = 0.05


def gait(entry: dict) -> dict:
    """How the episode turned the valve: the share of steps on which it advanced by more
    than ``TURNING_STEP``, over the whole episode and over each half, the mean advance on
    those steps, and the valve's angle at the middle and at the end beside the target's.
    The angles are read after each step, so the shares count steps 2 to T (T - 1
    advances; the first half is the first (T - 1) // 2). A plateaued policy on the valve
    task turns as often as a learned one in the first half and stops in the second. NaN
    where the env reports no angles."""
    valve = np.array([_info(s, "valve_angle") for s in entry.get("steps", [])])
    target = np.array([_info(s, "target_angle") for s in entry.get("steps", [])])
    keys = ("turning_share", "turning_first_half", "turning_second_half", "advance_per_turn")
    angles = ("valve_start", "valve_middle", "valve_end", "target_end", "advance")
    if valve.size < 3 or np.isnan(valve).any() or np.isnan(target).any():
        return dict.fromkeys(keys + angles, float("nan"))
    start = float(target[0] - TARGET_STEP)
    advance = np.diff(valve)
    turning = advance > TURNING_STEP
    middle = len(advance) // 2
    return {
        "turning_share": float(turning.mean()),
        "turning_first_half": float(turning[:middle].mean()),
        "turning_second_half": float(turning[middle:].mean()),
        "advance_per_turn": float(advance[turning].mean()) if turning.any() else 0.0,
        "valve_start": start,
        "valve_middle": float(valve[middle]),
        "valve_end": float(valve[-1]),
        "target_end": float(target[-1]),
        "advance": float(valve[-1] - start),
    }


def gait_rows(documents: list[tuple[str, dict]], with_reset_seed: bool = False) -> list[dict]:
    """A row per diagnosis of each JSON: its source, label, env steps (and reset seed),
    success and ``gait``; the rows of the gait and starts figures' CSVs."""
    return [
        {
            "source": name,
            "label": entry["label"],
            "env_steps": entry.get("env_steps"),
            **({"reset_seed": entry.get("reset_seed")} if with_reset_seed else {}),
            "success": number(entry.get("success")),
            **gait(entry),
        }
        for name, document in documents
        for entry in document.get("diagnoses", [])
    ]


def varied_starts(document: dict) -> bool:
    """Whether the document's episodes began at more than one valve angle (a run of
    ``vacm diagnose --episodes N --env-option valve_start=random``)."""
    starts = [gait(e)["valve_start"] for e in document.get("diagnoses", [])]
    starts = [s for s in starts if np.isfinite(s)]
    return len(starts) > 1 and float(np.ptp(starts)) > 1e-3


def starts_figure(documents: list[tuple[str, dict]], out: Path) -> list[dict]:
    """Per JSON, each episode's valve angle at its end against the one it started at, its
    colour the episode's success: a policy that stops at one angle, wherever it started,
    draws a level line below that angle; one that turns from anywhere, a band above the
    diagonal. CSV: a row per episode with its ``gait``."""
    plt = _pyplot()
    rows = gait_rows(documents, with_reset_seed=True)
    sources = list(dict.fromkeys(r["source"] for r in rows))
    columns = min(4, len(sources))
    lines = -(-len(sources) // columns)
    figure, panels = plt.subplots(
        lines, columns, figsize=(3.3 * columns, 3.1 * lines), dpi=120, squeeze=False
    )
    shown = None
    for panel, source in zip(panels.flat, sources, strict=False):
        mine = [r for r in rows if r["source"] == source]
        starts = np.array([r["valve_start"] for r in mine])
        ends = np.array([r["valve_end"] for r in mine])
        success = np.array([r["success"] for r in mine])
        panel.plot([-np.pi, np.pi], [-np.pi, np.pi], color="grey", lw=0.8, ls="--")
        shown = panel.scatter(starts, ends, c=success, cmap="viridis", vmin=0.3, vmax=1.0, s=14)
        panel.set_title(f"{source}: mean {np.nanmean(success):.2f}", fontsize=8)
        panel.set_xlim(-np.pi, np.pi)
        panel.grid(alpha=0.3)
        panel.tick_params(labelsize=7)
    for panel in list(panels.flat)[len(sources) :]:
        panel.axis("off")
    for panel in panels[-1]:
        panel.set_xlabel("valve at the start (rad)", fontsize=8)
    for panel in panels[:, 0]:
        panel.set_ylabel("valve at the end (rad)", fontsize=8)
    if shown is not None:
        figure.colorbar(shown, ax=panels, shrink=0.8, label="episode success")
    figure.suptitle("Where each episode's valve ended, by where it started", fontsize=9)
    figure.savefig(out)
    plt.close(figure)
    write_csv(out.with_suffix(".csv"), rows)
    return rows


def gait_figure(documents: list[tuple[str, dict]], out: Path) -> list[dict]:
    """Each diagnosis's success against the share of steps that turned the valve, in the
    episode's first half and in its second, one colour a JSON; CSV: a row per diagnosis
    with its ``gait``."""
    plt = _pyplot()
    rows = gait_rows(documents)
    figure, panels = plt.subplots(1, 2, figsize=(11, 4.4), dpi=120, sharey=True)
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    sources = list(dict.fromkeys(r["source"] for r in rows))
    for panel, half in zip(panels, ("first", "second"), strict=True):
        for i, source in enumerate(sources):
            mine = [r for r in rows if r["source"] == source]
            panel.scatter(
                [r[f"turning_{half}_half"] for r in mine],
                [r["success"] for r in mine],
                s=18,
                color=colours[i % len(colours)],
                marker="os^D"[(i // len(colours)) % 4],
                label=source,
            )
        panel.set_xlabel(f"share of the {half} half's steps that turned the valve")
        panel.set_xlim(-0.03, 1.03)
        panel.grid(alpha=0.3)
    panels[0].set_ylabel("episode success")
    panels[1].legend(fontsize=6, loc="lower right")
    figure.suptitle(f"A step turns the valve when it advances > {TURNING_STEP} rad", fontsize=9)
    figure.tight_layout()
    figure.savefig(out)
    plt.close(figure)
    write_csv(out.with_suffix(".csv"), rows)
    return rows


def summary(documents: list[tuple[str, dict]], tau: float = 0.025) -> str:
    """One line per diagnosis, per JSON."""
    lines = []
    for name, document in documents:
        index = tau_index(document, tau)
        measured = document.get("taus", [0.0, 0.025])[index]
        lines.append(
            f"{name}: {document['model']} seed {document['seed']}, {document['run']}, "
            f"scenario {document.get('scenario', 'base')}"
        )
        lines.append(
            f"  {'label':>10} {'success':>8} {'saturated':>9} {'Q-return':>9} "
            f"{'aux R²':>8} {f'dormant@{measured:g}':>13} {'turning':>8} {'halves':>9} "
            f"{'per turn':>8} {'valve/target':>12}"
        )
        for entry in document.get("diagnoses", []):
            success, saturated, gap, r2 = (
                number(entry.get(k))
                for k in ("success", "saturated_share", "q_minus_return", "auxiliary_r2")
            )
            turns = gait(entry)
            ends = f"{turns['valve_end']:.2f}/{turns['target_end']:.2f}"
            halves = f"{turns['turning_first_half']:.2f}/{turns['turning_second_half']:.2f}"
            lines.append(
                f"  {entry['label']:>10} {success:>8.3f} {saturated:>9.1%} {gap:>+9.2f} "
                f"{r2:>8.3f} {mean_dormant(entry, index):>13.1%} "
                f"{turns['turning_share']:>8.1%} {halves:>9} {turns['advance_per_turn']:>8.3f} "
                f"{ends:>12}"
            )
    return "\n".join(lines)


def output_prefix(prefix: Path) -> str:
    """``--out`` names a prefix; an existing folder (or one given with a trailing slash)
    gets ``diagnosis-*.png`` inside it."""
    text = str(prefix)
    if prefix.is_dir() or text.endswith(("/", "\\")):
        return str(prefix / "diagnosis")
    return text


def diagnosis(
    episodes: list[str],
    runs: list[Path],
    out: Path,
    window: int = 20,
    bin_steps: int = 5000,
    tau: float = 0.025,
    action_dim: int = 6,
) -> list[Path]:
    """Every figure the arguments allow; returns the PNGs written."""
    if not episodes and not runs:
        raise ValueError("nothing to draw: give --episodes, --runs or both")
    if window < 1 or bin_steps < 1:
        raise ValueError("--window and --bin must be positive")
    chosen = [read_episode(text) for text in episodes]
    loaded = [read_run(run, action_dim) for run in runs]
    # Two runs of one name (results/runs/x and runs/x) keep apart by their parent folder.
    names = [run.name for run in loaded]
    for run, path in zip(loaded, runs, strict=True):
        if names.count(run.name) > 1:
            run.name = f"{path.resolve().parent.name}/{run.name}"
    prefix = output_prefix(out)
    Path(prefix).parent.mkdir(parents=True, exist_ok=True)
    written = []
    if chosen:
        path = Path(f"{prefix}-episode.png")
        episode_figure(chosen, path)
        written.append(path)
    if loaded:
        path = Path(f"{prefix}-training.png")
        training_figure(loaded, path, window, bin_steps)
        written.append(path)
    # Each JSON once, though it may have come twice with two labels.
    documents = list({e.path.resolve(): (e.name, e.document) for e in chosen}.values())
    with_steps = [(n, d) for n, d in documents if len(snapshot_entries(d)) > 1]
    if with_steps:
        path = Path(f"{prefix}-snapshots.png")
        snapshots_figure(with_steps, path, tau)
        written.append(path)
    if documents:
        path = Path(f"{prefix}-gait.png")
        gait_figure(documents, path)
        written.append(path)
        print(summary(documents, tau))
    varied = [(n, d) for n, d in documents if varied_starts(d)]
    if varied:
        path = Path(f"{prefix}-starts.png")
        starts_figure(varied, path)
        written.append(path)
    for path in written:
        print(f"wrote {path} and {path.with_suffix('.csv')}")
    return written


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "diagnosis", help="figures of `vacm diagnose` JSONs and of runs' training signals"
    )
    parser.add_argument(
        "--episodes",
        nargs="+",
        default=[],
        metavar="FILE.json[@LABEL]",
        help="diagnose JSONs; @LABEL picks a diagnosis (default: the last)",
    )
    parser.add_argument("--runs", nargs="+", type=Path, default=[], metavar="RUN")
    parser.add_argument(
        "--out",
        type=Path,
        required=True,
        metavar="PREFIX",
        help="writes PREFIX-episode, -training, -snapshots, -gait, -starts (.png and .csv)",
    )
    parser.add_argument(
        "--window", type=int, default=20, metavar="RECORDS", help="rolling median's width"
    )
    parser.add_argument(
        "--bin", type=int, default=5000, dest="bin_steps", metavar="STEPS", help="bin width"
    )
    parser.add_argument("--tau", type=float, default=0.025, help="dormancy threshold drawn")
    parser.add_argument(
        "--action-dim", type=int, default=6, metavar="N", help="for the target entropy"
    )
    parser.set_defaults(
        handler=lambda args: diagnosis(
            args.episodes,
            args.runs,
            args.out,
            args.window,
            args.bin_steps,
            args.tau,
            args.action_dim,
        )
    )
