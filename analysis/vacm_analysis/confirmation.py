"""The confirmation's verdict: the adopted defaults and budget on seeds no decision saw.

    python -m vacm_analysis confirmation docs/experiments/confirmation.csv \
        --out docs/experiments/confirmation-verdict.png
    python -m vacm_analysis confirmation TABLE --plan sac:200-207,vacm:200-207 --out F.png
    python -m vacm_analysis confirmation TABLE --label annealsel --policy selected --out F.png

Reads the rows ``scripts/budget.sh`` appends (its ``TABLE``) for the planned runs, by
default SAC and VACM on seeds 200-207 and the Vision and Cognition Models on 200-203, and
judges each run's final policy at the budget (setting ``budgetBk``) on the mean of its 16
noisy base episodes (``-noise1e-4``), the one deterministic episode carried beside it. A
setting confirmed by its flags rather than as the defaults names its runs' LABEL
(``budget.sh``'s: settings ``LABEL-budgetBk``), and ``--policy selected`` judges the policy
``scripts/select_policy.sh`` chose among the run's last checkpoints (``...-selected``): a
finished run whose choice is not yet scored is still to come, not a failure.

The target, as written down before the runs (docs/experiments.md): **every** planned run
reaches base success 0.95 with its final policy, within the budget, with no reruns. So one
finished run below 0.95 decides it (``not met``); a seed's first finished run counts, and
a later run of it is named (``reruns_ignored``), not used; until every run has finished and none
has failed, it is ``under way``, with the runs still to come. The same verdict on the one
deterministic episode (the target's first wording) stands beside it. Per model it also gives the
share of runs at 0.95 and at 0.9, each with its Wilson 95% interval, which is what a rate
over these seeds says about the defaults whatever the verdict.

Writes the figure (one column a model, one dot a run: judged score filled, the one episode
hollow), a CSV row per finished run and the verdict as JSON.
"""

from __future__ import annotations

import json
from pathlib import Path

from vacm_analysis.budget_rules import (
    CONFIRM_BAR,
    PASS_BAR,
    POLICIES,
    budget_run_history,
    parse_seeds,
    policy_word,
    rates,
    read_table,
)
from vacm_analysis.tables import refuse_overwriting, write_csv

DEFAULT_PLAN = "sac:200-207,vacm:200-207,vision:200-203,cognition:200-203"
MODELS = ("sac", "vision", "cognition", "vacm")


def parse_plan(text: str) -> dict[str, list[int]]:
    """``sac:200-207,vacm:200,202`` as {model: seeds}: a part without ``MODEL:`` adds its
    seeds to the model before it."""
    plan: dict[str, list[int]] = {}
    model = None
    pieces: dict[str, list[str]] = {}
    for part in text.split(","):
        part = part.strip()
        if ":" in part:
            model, part = (x.strip() for x in part.split(":", 1))
            if model not in MODELS:
                raise ValueError(f"unknown model {model!r} in the plan (models: {MODELS})")
            if model in pieces:
                raise ValueError(f"model {model!r} appears twice in the plan")
            pieces[model] = []
        if model is None:
            raise ValueError(f"plan {text!r} must start with MODEL:SEEDS")
        if part:
            pieces[model].append(part)
    for model, parts in pieces.items():
        seeds = parse_seeds(",".join(parts))
        if len(set(seeds)) != len(seeds):
            raise ValueError(f"model {model!r} lists a seed twice in the plan")
        plan[model] = seeds
    return plan


def confirm(
    rows: list[dict],
    plan: dict[str, list[int]],
    budget: int,
    label: str = "base",
    policy: str = "online",
) -> dict:
    """The verdict over PLAN's runs in ROWS (the table's rows) at BUDGET env steps: runs
    labelled LABEL, each judged on its POLICY (``online``: the final one; ``selected``)."""
    if policy not in POLICIES:
        raise ValueError(f"unknown policy {policy!r} (policies: {list(POLICIES)})")
    finished: list[dict] = []
    still_to_run: dict[str, list[int]] = {}
    reruns: list[tuple[str, int]] = []
    per_model: dict[str, dict] = {}
    for model, seeds in plan.items():
        history = budget_run_history(rows, model, seeds, budget, label)
        judged = []
        for seed in seeds:
            runs = history.get(seed, [])
            # No reruns: the first run of a seed counts. A run scored again repeats its
            # code version and env steps; another run of the seed is named, not used.
            if not runs or runs[0][f"budget_{policy}"] is None:
                still_to_run.setdefault(model, []).append(seed)
                continue
            run = runs[0]
            score = run[f"budget_{policy}"]
            if len({(r["code_version"], r["budget_env_steps"]) for r in runs}) > 1:
                reruns.append((model, seed))
            finished.append(
                {
                    "model": model,
                    "seed": seed,
                    "code_version": run["code_version"],
                    "final": score,
                    "final_one_episode": run[f"budget_{policy}_one_episode"],
                    "screen_snapshot": run["screen_online"],
                    "reaches_0.95": score >= CONFIRM_BAR,
                }
            )
            judged.append(score)
        per_model[model] = {
            "planned": len(seeds),
            "finished": len(judged),
            **rates(judged),
        }
    failed = [(r["model"], r["seed"]) for r in finished if not r["reaches_0.95"]]
    # The literal reading, one deterministic episode, beside the judged one.
    failed_one_episode = [
        (r["model"], r["seed"])
        for r in finished
        if r["final_one_episode"] is None or r["final_one_episode"] < CONFIRM_BAR
    ]

    def verdict(failures: list) -> str:
        if failures:
            return "not met"
        return "under way" if still_to_run else "met"

    return {
        "target": f"every planned run's {policy_word(policy)} policy at {budget // 1000}k"
        f" reaches {CONFIRM_BAR} (judged on the mean of 16 base episodes at action noise"
        " 1e-4), no reruns",
        "label": label,
        "policy": policy_word(policy),
        "verdict": verdict(failed),
        "failed": failed,
        "verdict_one_episode": verdict(failed_one_episode),
        "failed_one_episode": failed_one_episode,
        "reruns_ignored": reruns,
        "still_to_run": still_to_run,
        "per_model": per_model,
        "runs": finished,
    }


def confirmation(
    table: Path,
    out: Path,
    plan: dict[str, list[int]],
    budget: int,
    label: str = "base",
    policy: str = "online",
) -> dict:
    """Reads TABLE, writes OUT (PNG), OUT.csv (a row per finished run; ``final`` holds the
    judged policy's score) and OUT.json."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    out = Path(out)
    refuse_overwriting(table, out)
    result = confirm(read_table(table), plan, budget, label, policy)
    columns = ["model", "seed", "code_version", "final", "final_one_episode", "screen_snapshot"]
    write_csv(out.with_suffix(".csv"), result["runs"], columns + ["reaches_0.95"])
    out.with_suffix(".json").write_text(json.dumps(result, indent=2) + "\n")

    models = list(plan)
    fig, ax = plt.subplots(figsize=(1.6 * len(models) + 2.4, 4.0))
    for x, model in enumerate(models):
        runs = [r for r in result["runs"] if r["model"] == model]
        for i, run in enumerate(runs):
            dx = (i - (len(runs) - 1) / 2) * 0.06
            colour = "tab:green" if run["reaches_0.95"] else "tab:red"
            ax.plot(x + dx, run["final"], "o", color=colour)
            if run["final_one_episode"] is not None:
                ax.plot(x + dx, run["final_one_episode"], "o", mfc="none", color=colour, ms=9)
        counts = result["per_model"][model]
        ax.annotate(
            f"{counts['confirm']['k']}/{counts['finished']} of {counts['planned']}",
            (x, 1.01),
            xycoords=ax.get_xaxis_transform(),  # above the axes, whatever the scores' range
            ha="center",
            fontsize=8,
        )
    for bar in (PASS_BAR, CONFIRM_BAR):
        ax.axhline(bar, color="grey", ls=":", lw=0.8)
    ax.set_xticks(range(len(models)), models)
    ax.set_xlim(-0.6, len(models) - 0.4)
    ax.set_ylabel(f"base success of the {result['policy']} policy at {budget // 1000}k")
    ax.set_title(
        f"Confirmation of {label}: {result['verdict']} (filled: mean of 16 noisy episodes; "
        "hollow: one episode)",
        fontsize=9,
    )
    fig.tight_layout()
    fig.savefig(out, dpi=120)
    plt.close(fig)
    return result


def add_parser(commands) -> None:
    parser = commands.add_parser(
        "confirmation",
        help="the confirmation's verdict over the planned runs",
        description=__doc__.split("\n\n")[0],
    )
    parser.add_argument("table", type=Path, help="the table scripts/budget.sh appends to (CSV)")
    parser.add_argument("--out", type=Path, required=True, help="the figure (PNG)")
    parser.add_argument("--plan", default=DEFAULT_PLAN, help="MODEL:SEEDS,... (seeds as 200-207)")
    parser.add_argument("--budget", type=int, default=120_000, help="the budget in env steps")
    parser.add_argument(
        "--label", default="base", help="the runs' LABEL (budget.sh's; base: the defaults)"
    )
    parser.add_argument(
        "--policy",
        default="online",
        choices=("online", "selected"),
        help="the judged policy: online, the final one; or selected, select_policy.sh's "
        "choice (budget-rules --lever-policy's names)",
    )

    def handle(args) -> None:
        result = confirmation(
            args.table, args.out, parse_plan(args.plan), args.budget, args.label, args.policy
        )
        for model, counts in result["per_model"].items():
            confirm_rate, pass_rate = counts["confirm"], counts["pass"]
            print(
                f"{model}: {counts['finished']} of {counts['planned']} runs finished; "
                f">= {CONFIRM_BAR}: {confirm_rate['k']} (Wilson {confirm_rate['wilson95']}), "
                f">= {PASS_BAR}: {pass_rate['k']} (Wilson {pass_rate['wilson95']})"
            )
        print(
            f"verdict: {result['verdict']} (on one deterministic episode: "
            f"{result['verdict_one_episode']}); written to {args.out}"
        )

    parser.set_defaults(handler=handle)
