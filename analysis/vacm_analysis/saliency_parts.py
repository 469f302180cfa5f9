"""Saliency measured on the scene's parts: ``python -m vacm_analysis saliency-parts``.

Figs. 4 and 6 of the paper claim where each model looks (SAC at the marker, the Vision
Model at the object, the Cognition Model at the fingertips, VACM at object and fingertips).
This turns ``vacm saliency`` JSONs into numbers that can confirm or refute that:

- every explained episode is played again (:func:`envserver.segmentation.replay_parts`,
  each frame checked against its recorded CRC-32C) to get, per step, which part each pixel
  shows; the part names are the env's;
- each step's map, upsampled to the frame as it is drawn (bilinear, pixel centres), less
  its minimum over the frame and normalised to sum 1, gives a **mass** on each part: the
  sum over that part's pixels. The part's **area** is its share of the pixels, the mass a
  map spread evenly would give; **concentration** = mass / area (above 1: the model
  weights the part more than its size). The minimum goes first because an attention mask
  is a sigmoid in (0, 1) whose floor is spread over every pixel; perturbation scores are
  >= 0 with most pixels near 0, so for them it changes little. A flat map (all one
  value) has no mass anywhere, and its step is left out;
- a run's value is the mean over its episodes' steps; a cell (model, scenario, part) is the
  mean over runs (seeds) with a 95% bootstrap CI over runs (10,000 resamples, fixed seed),
  none below 2 runs.

Writes ``OUT.csv`` (one row per cell: model, scenario, part, runs, episodes, mass, its CI,
area, concentration), ``OUT-runs.csv`` (one row per run, scenario and part, for
re-analysis), ``OUT.json`` and ``OUT.png`` (bars of mass per part, one panel per
scenario, the area as a grey tick).
"""

from __future__ import annotations

import csv
import json
from collections import defaultdict
from pathlib import Path

import numpy as np

from vacm_analysis.tables import write_csv

BOOTSTRAP_REPS = 10_000
MODEL_ORDER = ("sac", "vision", "cognition", "vacm")


def upsample_bilinear(grid: np.ndarray, height: int, width: int) -> np.ndarray:
    """``grid`` (h, w) resized to (height, width) by bilinear interpolation on pixel
    centres, edges clamped: torch's ``upsample_bilinear2d`` with ``align_corners=False``,
    which is how ``vacm saliency`` draws its maps."""
    grid = np.asarray(grid, np.float64)
    h, w = grid.shape

    def axis(n_out: int, n_in: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        source = np.maximum((np.arange(n_out) + 0.5) * n_in / n_out - 0.5, 0.0)
        low = np.minimum(np.floor(source).astype(int), n_in - 1)
        high = np.minimum(low + 1, n_in - 1)
        return low, high, source - low

    r0, r1, fr = axis(height, h)
    c0, c1, fc = axis(width, w)
    top = grid[r0][:, c0] * (1 - fc) + grid[r0][:, c1] * fc
    bottom = grid[r1][:, c0] * (1 - fc) + grid[r1][:, c1] * fc
    return top * (1 - fr)[:, None] + bottom * fr[:, None]


def step_mass(drawn: np.ndarray, parts: np.ndarray, count: int) -> tuple[np.ndarray, np.ndarray]:
    """One step's mass and area per part index (``count`` parts): the map less its minimum,
    normalised to sum 1; NaN where the map is flat (nothing to share out)."""
    drawn = np.asarray(drawn, np.float64)
    drawn = drawn - drawn.min()
    area = np.bincount(parts.ravel(), minlength=count)[:count] / parts.size
    total = drawn.sum()
    if not total > 0:
        return np.full(count, np.nan), area
    mass = np.bincount(parts.ravel(), weights=drawn.ravel(), minlength=count)[:count] / total
    return mass, area


def episode_mass(run: dict, scenario: str) -> tuple[tuple[str, ...], np.ndarray, np.ndarray]:
    """Per step, the mass and area of every part for one run's explained episode (a
    ``runs`` entry of a ``vacm saliency`` JSON): (names, mass (T, P), area (T, P))."""
    from envserver.segmentation import replay_parts

    steps = run["steps"]
    parts = replay_parts(
        run["env"],
        run["env_options"],
        scenario,
        run["episode_seed"],
        [s["action"] for s in steps],
        [s["frame_crc32c"] for s in steps],
    )
    height, width = run["frame_hw"]
    count = len(parts.names)
    masses, areas = [], []
    for step, mask in zip(steps, parts.masks, strict=True):
        rows, columns = step["map_hw"]
        drawn = upsample_bilinear(np.reshape(step["map"], (rows, columns)), height, width)
        mass, area = step_mass(drawn, mask, count)
        masses.append(mass)
        areas.append(area)
    return parts.names, np.array(masses), np.array(areas)


def bootstrap_ci(values: np.ndarray, reps: int = BOOTSTRAP_REPS, seed: int = 0):
    """95% percentile bootstrap CI of the mean over ``values`` (NaN below 2 values)."""
    values = np.asarray(values, np.float64)
    if values.size < 2:
        return float("nan"), float("nan")
    rng = np.random.default_rng(seed)
    means = values[rng.integers(values.size, size=(reps, values.size))].mean(axis=1)
    low, high = np.percentile(means, [2.5, 97.5])
    return float(low), float(high)


def measure(paths: list[Path]) -> tuple[tuple[str, ...], list[dict]]:
    """Per run and scenario, the mean mass and area of every part over its episodes' steps:
    the part names and one record per (run, scenario)."""
    names: tuple[str, ...] | None = None
    gathered: dict[tuple[str, str, str], dict] = {}
    for path in paths:
        data = json.loads(Path(path).read_text())
        if not isinstance(data, dict) or not {"scenario", "runs"} <= data.keys():
            raise ValueError(f"{path} is not a vacm saliency JSON (no scenario and runs)")
        scenario = data["scenario"]
        for run in data["runs"]:
            if "frame_crc32c" not in (run["steps"] or [{}])[0]:
                raise ValueError(f"{path}: written before saliency recorded frame checksums")
            run_names, mass, area = episode_mass(run, scenario)
            if names is None:
                names = run_names
            elif run_names != names:
                raise ValueError(f"{path}: parts {run_names} differ from {names}")
            key = (run["model"], str(run["run"]), scenario)
            entry = gathered.setdefault(
                key,
                {"model": key[0], "run": key[1], "scenario": scenario, "mass": [], "area": []},
            )
            entry["mass"].append(mass)
            entry["area"].append(area)
    if names is None:
        raise ValueError("no saliency JSON given")
    records = []
    for entry in gathered.values():
        mass = np.concatenate(entry["mass"])
        area = np.concatenate(entry["area"])
        records.append(
            {
                "model": entry["model"],
                "run": entry["run"],
                "scenario": entry["scenario"],
                "episodes": len(entry["mass"]),
                "steps": int(np.isfinite(mass[:, 0]).sum()),
                "mass": np.nanmean(mass, axis=0),
                "area": area.mean(axis=0),
            }
        )
    return names, records


def summarise(names: tuple[str, ...], records: list[dict]) -> list[dict]:
    """One row per (model, scenario, part): mean over runs, its bootstrap CI, the area and
    the concentration."""
    cells = defaultdict(list)
    for record in records:
        cells[(record["model"], record["scenario"])].append(record)
    rows = []
    for (model, scenario), runs in sorted(cells.items(), key=lambda kv: _order(*kv[0])):
        mass = np.array([r["mass"] for r in runs])
        area = np.array([r["area"] for r in runs])
        for index, part in enumerate(names):
            low, high = bootstrap_ci(mass[:, index])
            part_mass, part_area = float(mass[:, index].mean()), float(area[:, index].mean())
            rows.append(
                {
                    "model": model,
                    "scenario": scenario,
                    "part": part,
                    "runs": len(runs),
                    "episodes": sum(r["episodes"] for r in runs),
                    "mass": part_mass,
                    "mass_ci_low": low,
                    "mass_ci_high": high,
                    "area": part_area,
                    "concentration": part_mass / part_area if part_area > 0 else float("nan"),
                }
            )
    return rows


def _order(model: str, scenario: str) -> tuple:
    scenarios = ("base", "object_change", "env_dynamics", "unseen_textures")
    return (
        scenarios.index(scenario) if scenario in scenarios else len(scenarios),
        scenario,
        MODEL_ORDER.index(model) if model in MODEL_ORDER else len(MODEL_ORDER),
        model,
    )


def write(names: tuple[str, ...], records: list[dict], rows: list[dict], out: Path) -> None:
    out.parent.mkdir(parents=True, exist_ok=True)
    write_csv(
        out.with_suffix(".csv"),
        [{k: f"{v:.4f}" if isinstance(v, float) else v for k, v in row.items()} for row in rows],
    )
    with open(out.with_name(out.stem + "-runs.csv"), "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["model", "run", "scenario", "episodes", "steps", "part", "mass", "area"])
        for r in records:
            for index, part in enumerate(names):
                writer.writerow(
                    [r["model"], r["run"], r["scenario"], r["episodes"], r["steps"], part]
                    + [f"{r['mass'][index]:.5f}", f"{r['area'][index]:.5f}"]
                )
    # Strict JSON (a browser reads it): an undefined CI or concentration is null, not NaN.
    cells = [
        {k: None if isinstance(v, float) and np.isnan(v) else v for k, v in row.items()}
        for row in rows
    ]
    out.with_suffix(".json").write_text(
        json.dumps({"parts": list(names), "cells": cells}, indent=1, allow_nan=False)
    )
    draw(names, rows, out.with_suffix(".png"))


def draw(names: tuple[str, ...], rows: list[dict], out: Path) -> None:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    scenarios = sorted({r["scenario"] for r in rows}, key=lambda s: _order("", s))
    models = sorted({r["model"] for r in rows}, key=lambda m: _order(m, "base"))
    shown = [p for p in names if any(r["part"] == p and r["area"] > 0 for r in rows)]
    fig, axes = plt.subplots(
        len(scenarios), 1, figsize=(1.1 * len(shown) * len(models) / 2 + 3, 3.2 * len(scenarios))
    )
    axes = np.atleast_1d(axes)
    width = 0.8 / max(len(models), 1)
    for ax, scenario in zip(axes, scenarios, strict=True):
        for m, model in enumerate(models):
            cell = {r["part"]: r for r in rows if r["model"] == model and r["scenario"] == scenario}
            if not cell:
                continue
            x = np.arange(len(shown)) + (m - (len(models) - 1) / 2) * width
            mass = np.array([cell[p]["mass"] for p in shown])
            low = np.array([cell[p]["mass_ci_low"] for p in shown])
            high = np.array([cell[p]["mass_ci_high"] for p in shown])
            errors = np.nan_to_num(np.vstack([mass - low, high - mass]), nan=0.0)
            runs = next(iter(cell.values()))["runs"]
            ax.bar(x, mass, width, yerr=errors, capsize=2, label=f"{model} (n={runs})")
        area = [
            np.mean([r["area"] for r in rows if r["part"] == p and r["scenario"] == scenario])
            for p in shown
        ]
        ax.scatter(
            np.arange(len(shown)),
            area,
            marker="_",
            s=900,
            color="0.4",
            zorder=3,
            label="area (a map blind to the image)",
        )
        ax.set_xticks(np.arange(len(shown)), [p.replace("_", " ") for p in shown])
        ax.set_ylabel("saliency mass")
        ax.set_title(scenario.replace("_", " "))
        ax.set_ylim(0, 1)
    axes[0].legend(fontsize=8, ncols=3)
    fig.suptitle("Where each model looks: share of its map on each part (mean over runs, 95% CI)")
    fig.tight_layout()
    fig.savefig(out, dpi=110)
    plt.close(fig)


def run(args) -> None:
    paths = [Path(p) for p in args.json]
    names, records = measure(paths)
    rows = summarise(names, records)
    write(names, records, rows, args.out)
    print(f"{len(records)} run x scenario records from {len(paths)} files")
    print(f"written to {args.out.with_suffix('.png')} (.csv, -runs.csv, .json beside it)")


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "saliency-parts", help="each model's saliency mass on each part of the scene"
    )
    parser.add_argument("json", nargs="+", metavar="SALIENCY.json", help="vacm saliency's JSONs")
    parser.add_argument("--out", type=Path, required=True, metavar="OUT.png")
    parser.set_defaults(handler=run)
