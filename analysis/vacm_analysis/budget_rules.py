"""The budget's and the policy average's pre-registered rules, applied to the screening table.

    python -m vacm_analysis budget-rules docs/experiments/screening.csv --seeds 100-105 \
        --out docs/experiments/budget-rules.png

Reads the rows ``scripts/budget.sh`` appends to the screening table: for each seed, one run
scored at the screening budget (setting ``base``, its snapshot at 70k) and at the longer
budget B (setting ``budgetBk``, its final policy), each also with the policy average
(``-averaged``) where the run kept one. Scores are judged on the noisy mean (the
``-noise1e-4`` rows: 16 base episodes at action noise 1e-4); the one deterministic episode
is carried beside it. A run is one block of consecutive rows of one seed and code version;
where a seed has several such runs, the last one in the table counts (the table is
appended in the order runs ended).

The rules, as written down before the runs (docs/experiments.md):

- **Budget:** B is adopted if its final policies reach 0.95 on at least two more of the
  seeds than the same runs' screening-budget scores, and no seed that passed 0.9 at the
  screening budget ends below 0.9 at B.
- **Average:** the policy average becomes the scored final policy if, at the judged budget,
  it reaches 0.95 on at least two more seeds than the online policy, and takes none that
  passed 0.9 below 0.9.
- **A lever** (``--lever LABEL``, runs of ``LABEL=... scripts/budget.sh``) is adopted if its
  final policies at B reach 0.95 on at least two more seeds than the defaults' final
  policies at B, and none that the defaults pass at 0.9 ends below 0.9. With
  ``--lever-policy selected`` the lever's side is the policy ``scripts/select_policy.sh``
  chose among each run's last checkpoints (rows ``LABEL-budgetBk-selected``), against the
  same defaults' final policies.

A rule over seeds that have not all run says ``undecided``, with the seeds it still needs,
unless a break has already come or those seeds can no longer lift the gain to the margin
(``best_gain``: the gain if each ends as well as it can); then it says ``rejected``.

Writes the figure (each seed's score at both budgets, online and averaged), its rows as CSV
and the verdicts, with each bar's rate and Wilson 95% interval, as JSON.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

from vacm_analysis.tables import (
    read_evaluation,
    read_summary,
    refuse_overwriting,
    wilson,
    write_csv,
)

PASS_BAR = 0.9
CONFIRM_BAR = 0.95
MARGIN = 2
JUDGED = "-noise1e-4"
# A run's scored policies and their settings' suffixes: its online weights, the running
# average of them (``sac.policy_average``) and the checkpoint ``scripts/select_policy.sh``
# chose on episodes of its own (at B only).
POLICIES = {"online": "", "averaged": "-averaged", "selected": "-selected"}


def policy_word(policy: str) -> str:
    """How the verdicts and the figure name a lever's POLICY: its online policy at B is its
    final one."""
    return "final" if policy == "online" else policy


def parse_seeds(text: str) -> list[int]:
    """``100-105`` or ``100,102,104`` (or both, comma-separated) as a list of seeds."""
    seeds: list[int] = []
    for part in text.split(","):
        part = part.strip()
        if "-" in part:
            low, high = (int(x) for x in part.split("-", 1))
            if high < low:
                raise ValueError(f"seed range {part!r} runs backwards")
            seeds.extend(range(low, high + 1))
        elif part:
            seeds.append(int(part))
    if not seeds:
        raise ValueError(f"no seeds in {text!r}")
    return seeds


COLUMNS = ["model", "seed", "setting", "env_steps", "final_base_success", "passes", "code_version"]
SCORED = "base"


def run_code_version(run: Path) -> str:
    """The code version RUN's learner recorded (its evaluations carry it), or "" where none
    ran."""
    best = read_summary(run).get("best_eval") or {}
    return best.get("code_version", "")


def score_rows(
    run: Path, eval_name: str, model: str, seed: int, setting: str, env_steps: int
) -> list[dict]:
    """The two rows one scored policy of RUN gives the table: SETTING from its one
    deterministic episode (``eval/EVAL_NAME.json``) and SETTING``-noise1e-4`` from its noisy
    mean (``eval/EVAL_NAME-noise1e-4.json``), at ENV_STEPS (the policy's, not the run's)."""
    version = run_code_version(run)
    rows = []
    for suffix in ("", JUDGED):
        _, scored = read_evaluation(Path(run) / "eval" / f"{eval_name}{suffix}.json", SCORED)
        value = float(scored["success_mean"])
        rows.append(
            {
                "model": model,
                "seed": seed,
                "setting": f"{setting}{suffix}",
                "env_steps": env_steps,
                "final_base_success": f"{value:.4f}",
                "passes": int(value >= PASS_BAR),
                "code_version": version,
            }
        )
    return rows


def append_rows(table: Path, rows: list[dict]) -> None:
    """Appends ROWS to TABLE, which gets its header first where it is new; an existing table
    with other columns is refused, so no row lands under the wrong heading."""
    table = Path(table)
    if table.exists() and table.stat().st_size:
        with table.open() as handle:
            header = handle.readline().strip().split(",")
        if header != COLUMNS:
            raise ValueError(f"{table}: columns {header}, expected {COLUMNS}")
        new = False
    else:
        new = True
        table.parent.mkdir(parents=True, exist_ok=True)
    with table.open("a", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=COLUMNS, lineterminator="\n")
        if new:
            writer.writeheader()
        writer.writerows(rows)


def read_table(path: Path) -> list[dict]:
    """The screening table's rows, in file order."""
    path = Path(path)
    with path.open() as handle:
        rows = list(csv.DictReader(handle))
    needed = set(COLUMNS) - {"passes"}
    if rows and not needed <= set(rows[0]):
        raise ValueError(f"{path}: expected columns {sorted(needed)}, found {sorted(rows[0])}")
    return rows


def setting_names(label: str, budget: int) -> tuple[str, str]:
    """The settings ``scripts/budget.sh`` writes for runs labelled LABEL: at the screening
    budget and at BUDGET env steps (``base`` and ``budget120k``; a lever's ``pink`` and
    ``pink-budget120k``)."""
    final = f"budget{budget // 1000}k"
    return label, final if label == "base" else f"{label}-{final}"


def budget_runs(
    rows: list[dict], model: str, seeds: list[int], budget: int, label: str = "base"
) -> dict[int, dict]:
    """Per seed, the last run labelled LABEL with judged scores at both budgets: its online
    and averaged scores (judged and one-episode) at the screening budget and at BUDGET env
    steps."""
    history = budget_run_history(rows, model, seeds, budget, label)
    return {seed: runs[-1] for seed, runs in history.items()}


def budget_run_history(
    rows: list[dict], model: str, seeds: list[int], budget: int, label: str = "base"
) -> dict[int, list[dict]]:
    """Per seed, every run labelled LABEL with judged scores at both budgets, in table
    order (a run scored twice appears twice, with the same code version and env steps)."""
    screen_setting, final_setting = setting_names(label, budget)
    # A run is one block of consecutive rows of one (model, seed, code version): budget.sh
    # writes a run's rows together, so a new block starts where the key changes or a
    # setting repeats (two runs of one seed at one commit stay apart).
    # Only this label's rows: a lever's run beside a defaults' run stays its own run.
    ours = {
        f"{name}{policy}{judged}"
        for name in (screen_setting, final_setting)
        for policy in POLICIES.values()
        for judged in ("", JUDGED)
    }
    # A chosen policy's rows (select_policy.sh) come after its run's block, but not always
    # right after it: `budget.sh 100 101` then `select_policy.sh 100 101` writes both runs'
    # blocks first. They join the latest run of their seed and code version without them.
    chosen = {f"{final_setting}{POLICIES['selected']}{judged}" for judged in ("", JUDGED)}
    groups: list[tuple[int, str, dict[str, float], dict[str, int]]] = []
    for row in rows:
        if row["model"] != model or row["setting"] not in ours:
            continue
        seed, version, setting = int(row["seed"]), row["code_version"], row["setting"]
        owner = None
        if setting in chosen:
            owner = next(
                (g for g in reversed(groups) if g[:2] == (seed, version) and setting not in g[2]),
                None,
            )
        if owner is None:
            if not groups or groups[-1][:2] != (seed, version) or setting in groups[-1][2]:
                groups.append((seed, version, {}, {}))
            owner = groups[-1]
        owner[2][setting] = float(row["final_base_success"])
        owner[3][setting] = int(row["env_steps"])
    runs: dict[int, list[dict]] = {}
    for seed, version, scores, steps in groups:
        if (
            seed not in seeds
            or f"{screen_setting}{JUDGED}" not in scores
            or f"{final_setting}{JUDGED}" not in scores
        ):
            continue
        run = {
            "seed": seed,
            "code_version": version,
            "screen_env_steps": steps.get(screen_setting),
            "budget_env_steps": steps.get(final_setting),
        }
        for budget_name, setting in (("screen", screen_setting), ("budget", final_setting)):
            for policy, suffix in POLICIES.items():
                run[f"{budget_name}_{policy}"] = scores.get(f"{setting}{suffix}{JUDGED}")
                run[f"{budget_name}_{policy}_one_episode"] = scores.get(f"{setting}{suffix}")
        runs.setdefault(seed, []).append(run)
    return runs


def _count(values: list[float], bar: float) -> int:
    return sum(v >= bar for v in values)


def rate(values: list[float], bar: float) -> dict:
    k, n = _count(values, bar), len(values)
    low, high = wilson(k, n) if n else (0.0, 1.0)
    return {"bar": bar, "k": k, "n": n, "wilson95": [round(low, 3), round(high, 3)]}


def rates(values: list[float]) -> dict:
    """VALUES' rates at the pass bar (0.9) and the confirmation's (0.95)."""
    return {"pass": rate(values, PASS_BAR), "confirm": rate(values, CONFIRM_BAR)}


def _verdict(broken: list[int], missing: list[int], best_gain: int) -> str:
    """BEST_GAIN: the gain if every missing seed ends as well as it can (with none missing,
    the gain itself)."""
    if broken or best_gain < MARGIN:
        # A break decides at once, and so does a gain that the seeds still to run can no
        # longer lift to the margin (a pre-registered screen stops there).
        return "rejected"
    if missing:
        # A seed still to run can take the gain away (by losing 0.95 it had at the
        # screening budget).
        return "undecided"
    return "adopted"


def _compare(runs: dict[int, dict], seeds: list[int], before: str, after: str) -> dict:
    """Both rules' shape: the seeds where AFTER reaches 0.95 against those where BEFORE does
    (each a key of a seed's run), the seeds that BEFORE passed at 0.9 and AFTER does not,
    the seeds with no score for either, and ``best_gain``, which takes the BEFORE scores
    in the table as final (a rerun of a seed's BEFORE side can move the bound)."""
    done = [
        s for s in seeds if s in runs and runs[s][before] is not None and runs[s][after] is not None
    ]
    first = [runs[s][before] for s in done]
    second = [runs[s][after] for s in done]
    gain = _count(second, CONFIRM_BAR) - _count(first, CONFIRM_BAR)
    broken = [s for s in done if runs[s][before] >= PASS_BAR > runs[s][after]]
    missing = [s for s in seeds if s not in done]
    # A missing seed adds at most one: where BEFORE has no score yet or misses 0.95.
    best_gain = gain + sum(
        1
        for s in missing
        if s not in runs or runs[s][before] is None or runs[s][before] < CONFIRM_BAR
    )
    return {
        "gain": gain,
        "broken": broken,
        "missing": missing,
        "best_gain": best_gain,
        "verdict": _verdict(broken, missing, best_gain),
        "scores": (first, second),
    }


def budget_rule(runs: dict[int, dict], seeds: list[int]) -> dict:
    """The budget's rule: B's final policies against the same runs' screening scores."""
    compared = _compare(runs, seeds, "screen_online", "budget_online")
    screen, final = compared.pop("scores")
    return {
        "rule": f"B reaches {CONFIRM_BAR} on >= {MARGIN} more seeds than the screening budget; "
        f"none that passed {PASS_BAR} there ends below {PASS_BAR}",
        **compared,
        "screen": rates(screen),
        "budget": rates(final),
    }


def average_rule(runs: dict[int, dict], seeds: list[int], at: str = "budget") -> dict:
    """The average's rule at one budget (``screen`` or ``budget``): averaged against online."""
    compared = _compare(runs, seeds, f"{at}_online", f"{at}_averaged")
    compared.pop("scores")
    return {
        "rule": f"the average reaches {CONFIRM_BAR} on >= {MARGIN} more seeds than the online "
        f"policy; none that passed {PASS_BAR} online ends below {PASS_BAR}",
        "at": at,
        **compared,
    }


def lever_rule(
    runs: dict[int, dict], lever_runs: dict[int, dict], seeds: list[int], policy: str = "online"
) -> dict:
    """A lever's rule: its runs' POLICY at B (``online``: the final one; ``selected``: the one
    chosen among its last checkpoints) against the defaults' final policies (RUNS), seed by
    seed; the two sets of runs need not have run side by side (both end at B env steps)."""
    # A seed the lever has not run yet keeps the defaults' score: it bounds what it can add.
    paired = {
        s: {
            "defaults": runs[s]["budget_online"],
            "lever": lever_runs[s][f"budget_{policy}"] if s in lever_runs else None,
        }
        for s in seeds
        if s in runs
    }
    compared = _compare(paired, seeds, "defaults", "lever")
    defaults, lever = compared.pop("scores")
    return {
        "rule": f"the lever's {policy_word(policy)} policies reach {CONFIRM_BAR} on >= {MARGIN} "
        f"more seeds than the defaults' final ones; none that the defaults pass at {PASS_BAR} "
        f"ends below {PASS_BAR}",
        "lever_policy": policy,
        **compared,
        "defaults": rates(defaults),
        "lever": rates(lever),
    }


def budget_rules(
    table: Path,
    out: Path,
    seeds: list[int],
    model: str = "sac",
    budget: int = 120_000,
    lever: str | None = None,
    lever_policy: str = "online",
) -> dict:
    """Reads TABLE, writes OUT (PNG), OUT.csv (a row per seed) and OUT.json (the verdicts);
    with LEVER (a ``scripts/budget.sh`` LABEL), also the lever's rule on its runs'
    LEVER_POLICY (``online`` or ``selected``), drawn at the right of the figure."""
    if lever_policy not in ("online", "selected"):
        raise ValueError(f"--lever-policy is online or selected, not {lever_policy!r}")
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    refuse_overwriting(table, out)
    rows = read_table(table)
    runs = budget_runs(rows, model, seeds, budget)
    if not runs:
        raise ValueError(
            f"{table}: no {model} run of seeds {seeds} has judged scores at both budgets "
            f"(settings base{JUDGED} and budget{budget // 1000}k{JUDGED})"
        )
    summary = {
        "model": model,
        "seeds": seeds,
        "budget_env_steps": budget,
        "judged_on": f"mean of the {JUDGED[1:]} base episodes",
        "budget_rule": budget_rule(runs, seeds),
        "average_rule": {at: average_rule(runs, seeds, at) for at in ("screen", "budget")},
    }
    lever_runs: dict[int, dict] = {}
    if lever is not None:
        if lever == "base":
            raise ValueError("--lever names a lever's label, not base (the defaults)")
        lever_runs = budget_runs(rows, model, seeds, budget, lever)
        summary["lever"] = lever
        summary["lever_rule"] = lever_rule(runs, lever_runs, seeds, lever_policy)
    out = Path(out)
    per_seed = [runs[s] for s in seeds if s in runs]
    for row in per_seed:
        if lever is not None:
            key = f"budget_{lever_policy}"
            row[f"{lever}_{key}"] = lever_runs.get(row["seed"], {}).get(key)
    write_csv(out.with_suffix(".csv"), per_seed)
    out.with_suffix(".json").write_text(json.dumps(summary, indent=2))

    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    colours = plt.get_cmap("tab10")
    x = [0, 1]
    for i, seed in enumerate(s for s in seeds if s in runs):
        run = runs[seed]
        colour = colours(i % 10)
        ax.plot(x, [run["screen_online"], run["budget_online"]], "o-", color=colour, label=seed)
        if run["screen_averaged"] is not None and run["budget_averaged"] is not None:
            ax.plot(
                [v + 0.04 for v in x],
                [run["screen_averaged"], run["budget_averaged"]],
                "s--",
                color=colour,
                alpha=0.6,
                ms=4,
            )
        if seed in lever_runs:
            ax.plot(
                [1, 2],
                [run["budget_online"], lever_runs[seed][f"budget_{lever_policy}"]],
                "o:",
                color=colour,
            )
    for bar in (PASS_BAR, CONFIRM_BAR):
        ax.axhline(bar, color="grey", ls=":", lw=0.8)
    screen_steps = max((r["screen_env_steps"] or 0) for r in runs.values())
    ticks = [f"{screen_steps // 1000}k (snapshot)", f"{budget // 1000}k (final)"]
    if lever is not None:
        ticks.append(f"{lever}, {budget // 1000}k ({policy_word(lever_policy)})")
    ax.set_xticks(range(len(ticks)), ticks)
    ax.set_xlim(-0.3, len(ticks) - 0.7)
    ax.set_ylabel("base success, mean of 16 noisy episodes")
    rule = summary["budget_rule"]
    title = (
        f"{model.upper()}: the {budget // 1000}k budget, seeds {seeds[0]}-{seeds[-1]} "
        f"(gain {rule['gain']:+d} at {CONFIRM_BAR}: {rule['verdict']})"
    )
    if lever is not None:
        verdict = summary["lever_rule"]
        title += f"\n{lever}: gain {verdict['gain']:+d} at {CONFIRM_BAR}: {verdict['verdict']}"
    ax.set_title(title, fontsize=9)
    ax.legend(title="seed (solid online,\ndashed averaged)", fontsize=7, title_fontsize=7)
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return summary


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "budget-rules",
        help="the budget's and the policy average's rules over the screening table",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("table", type=Path, help="the screening table (CSV)")
    parser.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    parser.add_argument("--seeds", default="100-105", help="e.g. 100-105 or 100,102")
    parser.add_argument("--model", default="sac")
    parser.add_argument("--budget", type=int, default=120_000, help="B in env steps")
    parser.add_argument(
        "--lever", metavar="LABEL", help="also a lever's rule: its runs' scripts/budget.sh LABEL"
    )
    parser.add_argument(
        "--lever-policy",
        choices=("online", "selected"),
        default="online",
        help="the lever's policy: its final one, or the one scripts/select_policy.sh chose",
    )

    def handle(args) -> None:
        summary = budget_rules(
            args.table,
            args.out,
            parse_seeds(args.seeds),
            args.model,
            args.budget,
            args.lever,
            args.lever_policy,
        )
        print(json.dumps(summary, indent=2))
        print(f"written to {args.out}")

    parser.set_defaults(handler=handle)
    add_row_parser(commands)


def add_row_parser(commands) -> None:
    parser = commands.add_parser(
        "screening-row",
        help="appends one scored policy's two rows to the screening table",
        description="Appends the two rows one scored policy of a run gives the screening table "
        "(its one deterministic episode and its noisy mean): the writer of the rows "
        "budget-rules and confirmation read, for scripts/budget.sh, screen.sh and "
        "select_policy.sh.",
    )
    parser.add_argument("run", type=Path, help="the run folder (summary.json, eval/)")
    parser.add_argument(
        "eval_name", help="the evaluation's name in RUN/eval: last, snapshot-70004, averaged"
    )
    parser.add_argument("--table", type=Path, required=True, help="the screening table (CSV)")
    parser.add_argument("--model", required=True)
    parser.add_argument("--seed", type=int, required=True)
    parser.add_argument("--setting", required=True, help="e.g. base, budget120k, pink-budget120k")
    parser.add_argument(
        "--env-steps", type=int, help="the policy's env steps (default: the run's final)"
    )

    def handle(args) -> None:
        steps = args.env_steps
        if steps is None:
            steps = read_summary(args.run)["env_steps"]
        rows = score_rows(args.run, args.eval_name, args.model, args.seed, args.setting, steps)
        append_rows(args.table, rows)
        for row in rows:
            print(",".join(str(row[c]) for c in COLUMNS))

    parser.set_defaults(handler=handle)
