"""Table I of the paper from evaluated runs: success per model and scenario over seeds.

    python -m vacm_analysis table1 RUN [RUN ...] --out results/table1 [--policy best]

Each RUN is a training run folder with its ``config.toml`` (model, seed), ``summary.json``
(env steps) and ``eval/POLICY.json`` (written by ``vacm eval``: the policy's mean success
per scenario over held-out episodes). A run's score on a scenario is that mean. Base is
deterministic, one episode per run, and a learned policy's one episode is one draw from a
spread of up to 0.11; so where every run also has ``eval/POLICY-noise1e-4.json`` (``vacm
eval --scenarios base --episodes 16 --action-noise 1e-4``, which ``vacm reproduce`` writes),
the base score is that evaluation's mean instead, and the table says which. A model's
is the mean and standard deviation (ddof 1) of its runs' scores, as the paper prints them,
with Welch's t-test of VACM against each baseline (``scipy.stats.ttest_ind``,
``equal_var=False``). Beside them, what few seeds call for (Agarwal et al. 2021, the
``rliable`` package): the interquartile mean with a 95% stratified-bootstrap confidence
interval, and the probability that VACM improves on each baseline, with its interval.
Under the table: the seeds, episodes, env steps and code versions it rests on, and any
config key (``PLACEMENT_KEYS`` aside) on which its runs disagree, the number format each
run used among them, since a reproduction may gather runs from several machines.

Beside the table, every pair of models compared seed by seed (:mod:`vacm_analysis.paired`:
the exact signed-rank test with Holm's correction over a scenario's pairs, and the smallest
p the seeds allow), on the success and on the drop from base to each changed scenario.

Writes ``table1.md``, ``table1.json`` (the same as data, which the report reads: see
:func:`summary`), ``table1.csv`` (one row per model and scenario), ``paired.csv`` (one row
per measure, scenario and pair of models), ``table1.png``, and the models' learning curves
over seeds as ``curves.png`` and ``curves.csv`` (:func:`vacm_analysis.curves.model_curves`).
"""

from __future__ import annotations

import json
import tomllib
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from vacm_analysis import paired
from vacm_analysis.curves import model_curves
from vacm_analysis.tables import write_csv

MODELS = ("sac", "vision", "cognition", "vacm")
MODEL_NAMES = {
    "sac": "SAC",
    "vision": "Vision Model",
    "cognition": "Cognition Model",
    "vacm": "VACM",
}
SCENARIOS = ("base", "object_change", "env_dynamics", "unseen_textures")
SCENARIO_NAMES = {
    "base": "Base",
    "object_change": "Object change",
    "env_dynamics": "Environmental dynamics",
    "unseen_textures": "Unseen textures",
}
# What the column the paper does not have shows (the env's UnseenTexturesConfig defaults).
UNSEEN_TEXTURES_NOTE = (
    "Unseen textures (not in the paper): the valve body and the floor each wear a texture of"
    " a pattern no other family draws (rings, zigzag, Voronoi cells), from a bank of its own"
    " seed (3; the families use 1 and 2), once per episode; marker, platform and lights as"
    " in the base scene."
)
# Config keys that say where and how a run was placed, not what it learnt: runs of one
# Table I may differ in these (and in model.kind and run.seed) and still be comparable.
# (Workers and envs per worker are not among them: they shape the data a run collects
# and its in-run evaluations, which choose best/.)
PLACEMENT_KEYS = frozenset(
    {
        "model.kind",
        "run.seed",
        "run.env_addr",
        "run.torch_threads",
        "run.device",
        "run.wall_time_limit_s",
        "run.worker_deadline_s",
        "run.rediscover_every_s",
        "run.worker_wait_s",
        "run.checkpoint_every",
    }
)
BOOTSTRAP_REPS = 2000
# rliable's statistics only from this many seeds a model: below it the IQM trims nothing
# (it is the mean) and a bootstrap interval is the seeds' range, which reads as more.
MIN_SEEDS_FOR_RLIABLE = 5
BOOTSTRAP_SEED = 0  # the intervals are reproducible
# The noisy base evaluation's name suffix (``vacm eval --action-noise 1e-4``).
NOISY_BASE = "noise1e-4"
ONE_EPISODE_BASE = {"measure": "one deterministic episode", "episodes": 1}


@dataclass
class EvaluatedRun:
    path: Path
    model: str
    seed: int
    env_steps: int | None
    episodes: int
    code_version: str
    success: dict[str, float]  # by scenario
    # Flattened config ("sac.gamma": 0.95), with the number format the run resolved
    # ("precision used": float32 or bfloat16, from runs.jsonl) where it recorded one.
    config: dict[str, object]
    # "CPU, number format" of the machines that trained the run (runs.jsonl, one per
    # invocation) and evaluated it (its eval JSON; older ones did not record it: empty).
    trained_on: tuple[str, ...] = ()
    evaluated_on: tuple[str, ...] = ()
    # The base score as the mean of several episodes under a tiny action noise, and how
    # many episodes, where the run has that evaluation (``eval/POLICY-noise1e-4.json``).
    base_noisy: float | None = None
    base_noisy_episodes: int = 0


def read_run(run: Path, policy: str = "best") -> EvaluatedRun:
    """One run's evaluation; ValueError naming what is missing."""
    config_path, evaluation_path = run / "config.toml", run / "eval" / f"{policy}.json"
    for path in (config_path, evaluation_path):
        if not path.is_file():
            hint = (
                f" (run `vacm eval --run {run} --policy {policy}`)"
                if path.suffix == ".json"
                else ""
            )
            raise ValueError(f"{run}: {path.name} is missing{hint}")
    config = tomllib.loads(config_path.read_text())
    evaluation = json.loads(evaluation_path.read_text())
    summary_path = run / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.is_file() else {}
    scenarios = evaluation["scenarios"]
    flat = {
        f"{section}.{key}": value
        for section, table in config.items()
        if isinstance(table, dict)
        for key, value in table.items()
    }
    records_path = run / "runs.jsonl"
    trained_on: tuple[str, ...] = ()
    if records_path.is_file():
        records = [json.loads(line) for line in records_path.read_text().splitlines() if line]
        precisions = sorted({r["precision"] for r in records if "precision" in r})
        if precisions:
            flat["precision used"] = "+".join(precisions)
        trained_on = tuple(sorted({_machine(r) for r in records if "cpu" in r}))
    noisy_path = run / "eval" / f"{policy}-{NOISY_BASE}.json"
    noisy = (
        json.loads(noisy_path.read_text())["scenarios"]["base"] if noisy_path.is_file() else None
    )
    return EvaluatedRun(
        path=run,
        model=config["model"]["kind"],
        seed=int(config["run"]["seed"]),
        env_steps=summary.get("env_steps"),
        episodes=min(int(s["episodes"]) for s in scenarios.values()),
        code_version=evaluation.get("code_version", "unknown"),
        success={name: float(s["success_mean"]) for name, s in scenarios.items()},
        config=flat,
        trained_on=trained_on,
        evaluated_on=(_machine(evaluation),) if "cpu" in evaluation else (),
        base_noisy=float(noisy["success_mean"]) if noisy else None,
        base_noisy_episodes=int(noisy["episodes"]) if noisy else 0,
    )


def with_noisy_base(runs: list[EvaluatedRun]) -> tuple[list[EvaluatedRun], dict]:
    """The runs with their base score taken from the noisy base evaluation where every run
    has one (a table never mixes the two measures), and what the base column is."""
    if not runs or any(r.base_noisy is None for r in runs):
        return runs, ONE_EPISODE_BASE
    swapped = [
        EvaluatedRun(**{**vars(r), "success": {**r.success, "base": r.base_noisy}}) for r in runs
    ]
    episodes = min(r.base_noisy_episodes for r in runs)
    return swapped, {
        "measure": f"mean of {episodes} episodes at action noise 1e-4",
        "episodes": episodes,
    }


def _machine(record: dict) -> str:
    return f"{record['cpu']}, {record.get('precision', 'unknown format')}"


def machines(runs: list[EvaluatedRun]) -> dict[str, dict[str, int]]:
    """How many runs each machine kind ("CPU, number format") trained and evaluated; a run
    evaluated before evaluations recorded it counts as "not recorded"."""
    counts: dict[str, dict[str, int]] = {"trained": {}, "evaluated": {}}
    for run in runs:
        for side, kinds in (("trained", run.trained_on), ("evaluated", run.evaluated_on)):
            for kind in kinds or ("not recorded",):
                counts[side][kind] = counts[side].get(kind, 0) + 1
    return counts


def config_differences(runs: list[EvaluatedRun]) -> dict[str, list[str]]:
    """Config keys (besides ``PLACEMENT_KEYS``) on which the runs disagree, with the values
    they take: a table over runs trained differently says so under it."""
    keys = {k for r in runs for k in r.config} - PLACEMENT_KEYS
    if all("precision used" in r.config for r in runs):
        keys.discard("run.precision")  # "auto" or named: what counts is what was used
    differences = {}
    for key in sorted(keys):
        values = sorted({json.dumps(r.config.get(key)) for r in runs})
        if len(values) > 1:
            differences[key] = values
    return differences


def scores(runs: list[EvaluatedRun]) -> dict[str, dict[str, np.ndarray]]:
    """model -> scenario -> the runs' scores (ordered by seed)."""
    out: dict[str, dict[str, np.ndarray]] = {}
    for model in MODELS:
        members = sorted((r for r in runs if r.model == model), key=lambda r: r.seed)
        if members:
            out[model] = {
                s: np.array([r.success[s] for r in members if s in r.success]) for s in SCENARIOS
            }
    return out


def by_seed(runs: list[EvaluatedRun]) -> dict[str, dict[str, dict[int, float]]]:
    """model -> scenario -> seed -> score, the form the paired comparisons take."""
    out: dict[str, dict[str, dict[int, float]]] = {}
    for model in MODELS:
        for run in runs:
            if run.model == model:
                for scenario, value in run.success.items():
                    if scenario in SCENARIOS:
                        out.setdefault(model, {}).setdefault(scenario, {})[run.seed] = value
    return out


def comparisons(runs: list[EvaluatedRun]) -> list[dict]:
    """Every pair of models, paired by seed, on the success per scenario and on the drop
    from base to each changed scenario (:func:`vacm_analysis.paired.compare`)."""
    success = by_seed(runs)
    dropped = {model: paired.drops(scores_) for model, scores_ in success.items()}
    return paired.compare(success, "success", SCENARIOS) + paired.compare(
        dropped, "drop", SCENARIOS
    )


def statistics(table: dict[str, dict[str, np.ndarray]], reps: int = BOOTSTRAP_REPS) -> list[dict]:
    """One row per model and scenario: mean, std, Welch p against VACM, IQM and its CI,
    and VACM's probability of improvement over the model with its CI."""
    from rliable import library as rly
    from rliable import metrics
    from scipy import stats

    # rliable's bootstrap draws from numpy's global generator in places, besides the
    # random_state it is given: seed both, so that the intervals are reproducible.
    np.random.seed(BOOTSTRAP_SEED)
    rows = []
    for scenario in SCENARIOS:
        present = {m: v[scenario] for m, v in table.items() if len(v[scenario])}
        as_runs = {m: v.reshape(-1, 1) for m, v in present.items()}
        iqm, iqm_ci = rly.get_interval_estimates(
            as_runs,
            lambda x: np.array([metrics.aggregate_iqm(x)]),
            reps=reps,
            random_state=np.random.RandomState(BOOTSTRAP_SEED),
        )
        improvement, improvement_ci = {}, {}
        # With few seeds a side the probability of improvement is a coarse fraction and its
        # bootstrap interval the seeds' range: it would read as more than it is, so it is
        # left out (n/a) below MIN_SEEDS_FOR_RLIABLE a side.
        if len(present.get("vacm", ())) >= MIN_SEEDS_FOR_RLIABLE:
            pairs = {
                m: (as_runs["vacm"], as_runs[m])
                for m in as_runs
                if m != "vacm" and len(present[m]) >= MIN_SEEDS_FOR_RLIABLE
            }
            if pairs:
                improvement, improvement_ci = rly.get_interval_estimates(
                    pairs,
                    lambda x, y: np.array([metrics.probability_of_improvement(x, y)]),
                    reps=reps,
                    random_state=np.random.RandomState(BOOTSTRAP_SEED),
                )
        for model, values in present.items():
            enough = len(values) >= MIN_SEEDS_FOR_RLIABLE
            welch = float("nan")
            if (
                model != "vacm"
                and "vacm" in present
                and len(values) > 1
                and len(present["vacm"]) > 1
            ):
                welch = float(stats.ttest_ind(present["vacm"], values, equal_var=False).pvalue)
            rows.append(
                {
                    "model": model,
                    "scenario": scenario,
                    "seeds": len(values),
                    "mean": float(values.mean()),
                    "std": float(values.std(ddof=1)) if len(values) > 1 else float("nan"),
                    "welch_p_vacm": welch,
                    "iqm": float(iqm[model][0]) if enough else float("nan"),
                    "iqm_ci_low": float(iqm_ci[model][0, 0]) if enough else float("nan"),
                    "iqm_ci_high": float(iqm_ci[model][1, 0]) if enough else float("nan"),
                    "p_vacm_better": float(improvement[model][0])
                    if model in improvement
                    else float("nan"),
                    "p_vacm_better_ci_low": float(improvement_ci[model][0, 0])
                    if model in improvement_ci
                    else float("nan"),
                    "p_vacm_better_ci_high": float(improvement_ci[model][1, 0])
                    if model in improvement_ci
                    else float("nan"),
                }
            )
    return rows


def _number(value: float | None, digits: int = 3) -> str:
    """A rounded number, or n/a for NaN and for the JSON's null."""
    return "n/a" if value is None or np.isnan(value) else f"{value:.{digits}f}"


def _table(rows: list[dict], models: list[str], cell) -> list[str]:
    """A Markdown table of models by scenarios; ``cell(model, row)`` fills each entry."""
    by = {(r["model"], r["scenario"]): r for r in rows}
    lines = [
        "| | " + " | ".join(SCENARIO_NAMES[s] for s in SCENARIOS) + " |",
        "| --- |" + " --- |" * len(SCENARIOS),
    ]
    for model in models:
        cells = ["-" if (model, s) not in by else cell(model, by[(model, s)]) for s in SCENARIOS]
        lines.append(f"| {MODEL_NAMES[model]} | " + " | ".join(cells) + " |")
    return lines


def _mean_cell(model: str, row: dict) -> str:
    cell = f"{_number(row['mean'])} +- {_number(row['std'])}"
    if model != "vacm":
        cell += f" (p = {_number(row['welch_p_vacm'])})"
    return cell


def _interval_cell(model: str, row: dict) -> str:
    cell = f"{_number(row['iqm'])} [{_number(row['iqm_ci_low'])}, {_number(row['iqm_ci_high'])}]"
    if model != "vacm":
        cell += (
            f"; P(VACM > {MODEL_NAMES[model]}) {_number(row['p_vacm_better'], 2)} "
            f"[{_number(row['p_vacm_better_ci_low'], 2)}, "
            f"{_number(row['p_vacm_better_ci_high'], 2)}]"
        )
    return cell


POLICY_NOTES = {
    "best": "Scored weights: best/ of each run, selected on its in-run evaluations; on the base"
    " scene a reset is deterministic, so the base column scores the very episode best/ was"
    " chosen on (selected, not held out); the changed scenarios are held out.",
    "last": "Scored weights: last/ of each run, the weights it ended its budget with (chosen"
    " on nothing).",
    "selected": "Scored weights: selected/ of each run, chosen by `vacm select` among its"
    " last checkpoints on validation episodes that no score reads (docs/decisions.md,"
    " `annealsel`); every column is held out.",
}


def _strict(value):
    return None if isinstance(value, float) and np.isnan(value) else value


def summary(
    rows: list[dict],
    runs: list[EvaluatedRun],
    policy: str = "best",
    pairs: list[dict] | None = None,
    base: dict | None = None,
) -> dict:
    """Table I as data (``table1.json``): per model its seeds and, per scenario, its row's
    numbers (NaN as null); then what the table rests on, for :func:`notes`, and the paired
    comparisons (``pairs``, :func:`comparisons` of the runs where not given)."""
    if pairs is None:
        pairs = comparisons(runs)
    models = [m for m in MODELS if any(r["model"] == m for r in rows)]
    steps = sorted({r.env_steps for r in runs if r.env_steps is not None})
    return {
        "models": {
            model: {
                "seeds": sorted(r.seed for r in runs if r.model == model),
                "scenarios": {
                    row["scenario"]: {
                        key: None if isinstance(value, float) and np.isnan(value) else value
                        for key, value in row.items()
                        if key not in ("model", "scenario")
                    }
                    for row in rows
                    if row["model"] == model
                },
            }
            for model in models
        },
        "policy": policy,
        "base": base or ONE_EPISODE_BASE,
        "episodes": min(r.episodes for r in runs),
        "env_steps": {"min": steps[0], "max": steps[-1]} if steps else None,
        "code_versions": sorted({r.code_version for r in runs}),
        "machines": machines(runs),
        "config_differences": {
            key: [json.loads(value) for value in values]
            for key, values in config_differences(runs).items()
        },
        "paired": [{k: _strict(v) for k, v in row.items()} for row in pairs],
    }


def _machine_lines(counts: dict | None) -> list[str]:
    if not counts:
        return []
    return [
        f"{side.capitalize()} on: "
        + "; ".join(f"{kind} ({n} run{'s' if n != 1 else ''})" for kind, n in kinds.items())
        + (
            ". A policy scores slightly differently in another number format (bfloat16 is"
            " used only where the CPU has AMX)."
            if side == "evaluated"
            else "."
        )
        for side, kinds in counts.items()
    ]


def _base_note(base: dict | None) -> str:
    if base and base["episodes"] > 1:
        return (
            f"Base per run: the {base['measure']} (squashed units; each episode draws its own),"
            " since one deterministic base episode of a learned policy is one draw from a"
            " spread of up to 0.11."
        )
    return (
        "Base per run: one deterministic episode (n = 1 per run), one draw from a spread of up"
        " to 0.11 for a learned policy; not every run has its noisy base evaluation."
    )


def _has_scenario(table: dict, scenario: str) -> bool:
    return any(scenario in entry["scenarios"] for entry in table["models"].values())


def notes(table: dict) -> list[str]:
    """The lines under the table, from its :func:`summary`: seeds, episodes, env steps and
    code versions, then whether the runs' configs agree (the report shows them too)."""
    steps = table["env_steps"]
    differences = table["config_differences"]
    return [
        "Seeds per model: "
        + ", ".join(
            f"{MODEL_NAMES[m]} {len(v['seeds'])} ({', '.join(map(str, v['seeds']))})"
            for m, v in table["models"].items()
        )
        + f"; {table['episodes']} evaluation episodes per run and scenario"
        + (f"; training env steps {steps['min']}-{steps['max']}" if steps else "")
        + f"; code version {', '.join(table['code_versions'])}.",
        POLICY_NOTES[table.get("policy", "best")],
        _base_note(table.get("base")),
        *_machine_lines(table.get("machines")),
        *([UNSEEN_TEXTURES_NOTE] if _has_scenario(table, "unseen_textures") else []),
        "Configs differ in: "
        + "; ".join(
            f"{key} ({', '.join(json.dumps(value) for value in values)})"
            for key, values in differences.items()
        )
        + "."
        if differences
        else "Every run has the same config, but for its model, seed and placement"
        " (workers, threads, device).",
    ]


def paired_lines(pairs: list[dict]) -> list[str]:
    """The paired comparisons as a Markdown table, with what the seeds allow said first."""
    if not pairs:
        return []
    per_scenario = max(
        sum(1 for r in pairs if (r["measure"], r["scenario"]) == (row["measure"], row["scenario"]))
        for row in pairs
    )
    lines = [
        "Paired comparisons over the seeds both models have: the exact two-sided Wilcoxon"
        " signed-rank test on the per-seed differences (first minus second; equal seeds"
        f" dropped), Holm-corrected over the {per_scenario} pairs of a scenario. With n nonzero"
        " differences its smallest p is 2 / 2^n, so Holm over"
        f" {per_scenario} pairs needs n >= {paired.seeds_needed(per_scenario)} before any"
        " pair can be significant at 0.05; rows that cannot say so. Drop: base minus the"
        " changed scenario, per run.",
        "",
        "| measure | scenario | pair | n | median difference | p | Holm p | smallest Holm p"
        " | Welch p |",
        "| --- | --- | --- | --- | --- | --- | --- | --- | --- |",
    ]
    for row in pairs:
        holm_cell = _number(row["p_holm"])
        if row.get("significant"):
            holm_cell += " *"
        smallest = _number(row["min_p_holm"])
        if not row["can_be_significant"]:
            smallest += " (cannot reach 0.05)"
        lines.append(
            f"| {row['measure']} | {SCENARIO_NAMES.get(row['scenario'], row['scenario'])} | "
            f"{MODEL_NAMES[row['first']]} - {MODEL_NAMES[row['second']]} | {row['nonzero']} | "
            f"{_number(row['median_difference'])} | {_number(row['p'])} | "
            f"{holm_cell} | {smallest} | {_number(row['welch_p'])} |"
        )
    return lines


def markdown(
    rows: list[dict], runs: list[EvaluatedRun], policy: str = "best", data: dict | None = None
) -> str:
    """The table as Markdown; ``data`` is its :func:`summary`, computed here if not given."""
    models = [m for m in MODELS if any(r["model"] == m for r in rows)]
    lines = ["Success rate, mean +- std over seeds (Welch's p of VACM against the model):", ""]
    lines += _table(rows, models, _mean_cell)
    lines += [
        "",
        "Interquartile mean [95% stratified-bootstrap CI]; probability that VACM improves on"
        f" the model [95% CI] (rliable; n/a where a model has fewer than {MIN_SEEDS_FOR_RLIABLE}"
        " seeds, for there the IQM is the mean and the interval the seeds' range):",
        "",
    ]
    lines += _table(rows, models, _interval_cell)
    if data is None:
        data = summary(rows, runs, policy)
    for note in notes(data):
        lines += ["", note]
    pairs = paired_lines(data["paired"])
    if pairs:
        lines += ["", *pairs]
    return "\n".join(lines) + "\n"


def figure(rows: list[dict], out: Path) -> None:
    """Bars of the mean over seeds per scenario and model, with the std as error bars."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    models = [m for m in MODELS if any(r["model"] == m for r in rows)]
    by = {(r["model"], r["scenario"]): r for r in rows}
    figure_, axis = plt.subplots(figsize=(8, 3.6), dpi=120)
    width = 0.8 / max(len(models), 1)
    for i, model in enumerate(models):
        means = [by[(model, s)]["mean"] if (model, s) in by else np.nan for s in SCENARIOS]
        stds = [by[(model, s)]["std"] if (model, s) in by else np.nan for s in SCENARIOS]
        positions = np.arange(len(SCENARIOS)) + (i - (len(models) - 1) / 2) * width
        axis.bar(
            positions, means, width, yerr=np.nan_to_num(stds), label=MODEL_NAMES[model], capsize=3
        )
    axis.set_xticks(np.arange(len(SCENARIOS)), [SCENARIO_NAMES[s] for s in SCENARIOS])
    axis.set_ylim(0, 1)
    axis.set_ylabel("success rate (eqs. 6-8)")
    axis.grid(axis="y", alpha=0.3)
    axis.legend(fontsize=8, loc="lower left")
    figure_.tight_layout()
    figure_.savefig(out)
    plt.close(figure_)


def table1(
    runs: list[Path], out: Path, policy: str = "best", reps: int = BOOTSTRAP_REPS
) -> list[dict]:
    evaluated, base = with_noisy_base([read_run(run, policy) for run in runs])
    rows = statistics(scores(evaluated), reps)
    pairs = comparisons(evaluated)
    data = summary(rows, evaluated, policy, pairs, base)
    out.mkdir(parents=True, exist_ok=True)
    (out / "table1.md").write_text(markdown(rows, evaluated, policy, data))
    # Strict JSON (null, not NaN), so that any reader takes it.
    (out / "table1.json").write_text(json.dumps(data, indent=2, allow_nan=False) + "\n")
    write_csv(out / "table1.csv", rows)
    if pairs:
        write_csv(
            out / "paired.csv",
            [
                {k: " ".join(map(str, v)) if k == "seeds" else v for k, v in row.items()}
                for row in pairs
            ],
        )
    figure(rows, out / "table1.png")
    with_metrics = [run for run in runs if (run / "metrics.jsonl").is_file()]
    if with_metrics:
        model_curves(with_metrics, out / "curves.png")
    print(
        f"wrote {out / 'table1.md'}, table1.json, table1.csv, paired.csv, table1.png and curves.png"
    )
    return rows


def add_parser(commands) -> None:
    parser = commands.add_parser("table1", help="Table I from evaluated runs")
    parser.add_argument("runs", nargs="+", type=Path)
    parser.add_argument("--out", type=Path, required=True)
    parser.add_argument("--policy", default="best", choices=tuple(POLICY_NOTES))
    parser.add_argument("--reps", type=int, default=BOOTSTRAP_REPS, help="bootstrap resamples")
    parser.set_defaults(handler=lambda args: table1(args.runs, args.out, args.policy, args.reps))
