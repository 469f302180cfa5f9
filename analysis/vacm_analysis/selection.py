"""The policy a run is scored by, chosen among its last checkpoints on episodes of its own.

    python -m vacm_analysis select-policy 90004=RUN/eval/validation-snapshot-90004.json \
        120004=RUN/eval/validation-last.json --out RUN/eval/selection.json

Each candidate is ``ENV_STEPS=EVAL.json``: a ``vacm eval`` result of one checkpoint on the
validation episodes (``scripts/select_policy.sh`` makes them: base, 16 episodes at action
noise 1e-4 from reset seeds 5,000,000 on, a stream no score reads). The candidate with the
highest mean success is chosen; a tie goes to the later checkpoint (the one nearer the
budget's end). The choice is then scored on the held-out episodes, which it never saw, so
its score is not a maximum over the scored episodes (docs/decisions.md, ``annealsel``).

Prints the chosen env steps and writes every candidate's validation score and the choice
as JSON.
"""

from __future__ import annotations

import json
import math
from pathlib import Path

from vacm_analysis.tables import read_evaluation

SCENARIO = "base"


def read_candidate(spec: str) -> dict:
    """``ENV_STEPS=PATH`` as the checkpoint's env steps, its validation mean and episodes."""
    steps, sep, path = spec.partition("=")
    if not sep or not steps.isdigit():
        raise ValueError(f"candidate {spec!r} is not ENV_STEPS=EVAL.json")
    result, scored = read_evaluation(Path(path), SCENARIO)
    mean = float(scored["success_mean"])
    if not math.isfinite(mean):
        raise ValueError(f"{path}: success_mean is {mean}")
    return {
        "env_steps": int(steps),
        "eval": str(path),
        "policy": result.get("policy"),
        "action_noise": result.get("action_noise"),
        "seed_range": result.get("seed_range"),
        "episodes": int(scored["episodes"]),
        "validation_success": mean,
    }


def choose(candidates: list[dict]) -> dict:
    """The candidate with the highest validation mean; of equals, the latest."""
    if not candidates:
        raise ValueError("no candidates to choose from")
    steps = [c["env_steps"] for c in candidates]
    if len(set(steps)) != len(steps):
        raise ValueError(f"two candidates at the same env steps: {sorted(steps)}")
    return max(candidates, key=lambda c: (c["validation_success"], c["env_steps"]))


def select_policy(specs: list[str], out: Path | None = None) -> dict:
    candidates = [read_candidate(spec) for spec in specs]
    chosen = choose(candidates)
    summary = {
        "rule": "highest mean validation success; ties to the later checkpoint",
        "chosen_env_steps": chosen["env_steps"],
        "candidates": sorted(candidates, key=lambda c: c["env_steps"]),
    }
    if out is not None:
        Path(out).write_text(json.dumps(summary, indent=2))
    return summary


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "select-policy",
        help="the checkpoint a run is scored by, chosen on validation episodes",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("candidates", nargs="+", metavar="ENV_STEPS=EVAL.json")
    parser.add_argument("--out", type=Path, help="the choice and every candidate, as JSON")

    def handle(args) -> None:
        print(select_policy(args.candidates, args.out)["chosen_env_steps"])

    parser.set_defaults(handler=handle)
