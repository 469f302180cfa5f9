"""What every command writes beside its figure: its rows as CSV, and the rates it reports;
and how each reads a ``vacm eval`` result.

Each figure's plotted data goes to a CSV next to it, so that a later reader can re-analyse
without the runs; the writers here keep those files alike (a header from the first row's
keys, missing cells empty).
"""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path


def read_evaluation(path: Path, scenario: str) -> tuple[dict, dict]:
    """A ``vacm eval`` result (``RUN/eval/NAME.json``) and its SCENARIO's entry (episodes,
    ``success_mean``, ``success_std``); a missing file or scenario is named."""
    path = Path(path)
    if not path.is_file():
        raise ValueError(f"{path}: no such evaluation (vacm eval writes it)")
    result = json.loads(path.read_text())
    scenarios = result.get("scenarios", {})
    if scenario not in scenarios:
        raise ValueError(f"{path}: no {scenario!r} scenario")
    return result, scenarios[scenario]


def read_summary(run: Path) -> dict:
    """A finished run's ``RUN/summary.json`` (the learner writes it as training ends); a run
    without one is named."""
    path = Path(run) / "summary.json"
    if not path.is_file():
        raise ValueError(f"{path}: no summary (has the run ended?)")
    return json.loads(path.read_text())


def refuse_overwriting(table: Path, out: Path) -> None:
    """ValueError where a figure OUT's rows (OUT.csv) would go over the TABLE it reads: a
    table of runs is kept data."""
    rows = Path(out).with_suffix(".csv")
    if rows.resolve() == Path(table).resolve():
        raise ValueError(
            f"--out {out}: its rows would go to {rows}, the table read; name the figure otherwise"
        )


def write_csv(path: Path, rows: list[dict], fieldnames: list[str] | None = None) -> Path:
    """Writes ROWS (dicts) to PATH with a header; columns are FIELDNAMES or the first row's
    keys, in order, and a row without a column leaves its cell empty. Returns PATH."""
    path = Path(path)
    if not rows and not fieldnames:
        raise ValueError(f"{path}: no rows to write, and no columns to head an empty file")
    path.parent.mkdir(parents=True, exist_ok=True)
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(
            handle, fieldnames=fieldnames or list(rows[0]), restval="", extrasaction="raise"
        )
        writer.writeheader()
        writer.writerows(rows)
    return path


def wilson(successes: int, trials: int, z: float = 1.959964) -> tuple[float, float]:
    """Wilson score interval for a binomial rate (95% by default): (low, high).

    Chosen over the normal approximation because our counts are small and often at 0 or n,
    where the normal interval collapses to a point."""
    if trials <= 0:
        raise ValueError("a rate needs at least one trial")
    if not 0 <= successes <= trials:
        raise ValueError(f"{successes} successes out of {trials} trials")
    p = successes / trials
    denominator = 1 + z * z / trials
    centre = (p + z * z / (2 * trials)) / denominator
    half = z * math.sqrt(p * (1 - p) / trials + z * z / (4 * trials * trials)) / denominator
    return max(0.0, centre - half), min(1.0, centre + half)
