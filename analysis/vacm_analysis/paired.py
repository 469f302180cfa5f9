"""Table I's comparisons across seeds: every pair of models, paired by seed.

Seed s of every model shares its warm-up and its held-out episode seeds, so two models are
compared on the seeds both have, by the differences of their scores seed by seed: the
exact two-sided Wilcoxon signed-rank test (``scipy.stats.wilcoxon``, ``method="exact"``;
seeds where the two score the same are dropped, as Wilcoxon's own rule does), with Holm's
correction across the six pairs of a scenario. Welch's test of the same two samples stands
beside it, unpaired, as the table has always printed it.

What few seeds can show is said, not left for a reader to find: with n nonzero differences
the exact test's smallest two-sided p is 2 / 2**n (0.0625 at n = 5), and Holm's first step
multiplies it by the number of pairs, so with six pairs nothing can be significant at 0.05
before n = 8. Each row carries ``min_p`` and ``min_p_holm``; ``can_be_significant`` says
whether the row's n could reach 0.05 at all.

Two measures: the success per scenario, and the **drop** from base to each changed
scenario (base minus changed, per run): the paper's robustness claim is about the drop,
and a run that never learned base has little to drop.
"""

from __future__ import annotations

from itertools import combinations

import numpy as np

ALPHA = 0.05


def smallest_exact_p(n: int) -> float:
    """The smallest two-sided p the exact signed-rank test can give with ``n`` nonzero
    differences (every difference of one sign): 2 / 2**n; 1 with none."""
    return min(1.0, 2.0 / 2**n) if n > 0 else 1.0


def holm(p_values: list[float]) -> list[float]:
    """Holm's step-down adjustment (monotone, capped at 1); NaN stays NaN and counts for
    nothing."""
    indexed = [(p, i) for i, p in enumerate(p_values) if not np.isnan(p)]
    adjusted = [float("nan")] * len(p_values)
    m = len(indexed)
    running = 0.0
    for rank, (p, i) in enumerate(sorted(indexed)):
        running = max(running, min(1.0, (m - rank) * p))
        adjusted[i] = running
    return adjusted


def drops(scores: dict[str, dict[int, float]]) -> dict[str, dict[int, float]]:
    """Per changed scenario, each run's base minus its score there (runs with both)."""
    base = scores.get("base", {})
    return {
        scenario: {seed: base[seed] - value for seed, value in by_seed.items() if seed in base}
        for scenario, by_seed in scores.items()
        if scenario != "base"
    }


def compare(
    by_model: dict[str, dict[str, dict[int, float]]],
    measure: str = "success",
    order: tuple[str, ...] = (),
) -> list[dict]:
    """Every pair of models in every scenario of ``by_model`` (model -> scenario -> seed ->
    value): the paired exact signed-rank test with Holm across the scenario's pairs, the
    smallest p its n allows, and Welch's test beside it. Scenarios come in ``order``, any
    others after them by name."""
    from scipy import stats

    def position(scenario: str) -> tuple[int, str]:
        return (order.index(scenario) if scenario in order else len(order), scenario)

    scenarios = sorted({s for v in by_model.values() for s in v}, key=position)
    rows = []
    for scenario in scenarios:
        pairs = [
            (a, b)
            for a, b in combinations(by_model, 2)
            if scenario in by_model[a] and scenario in by_model[b]
        ]
        scenario_rows = []
        for a, b in pairs:
            first, second = by_model[a][scenario], by_model[b][scenario]
            seeds = sorted(set(first) & set(second))
            differences = np.array([first[s] - second[s] for s in seeds])
            nonzero = int(np.count_nonzero(differences))
            p = float("nan")
            if nonzero > 0:
                p = float(stats.wilcoxon(differences, zero_method="wilcox", method="exact").pvalue)
            welch = float("nan")
            x, y = np.array(list(first.values())), np.array(list(second.values()))
            if len(x) > 1 and len(y) > 1 and (x.std() > 0 or y.std() > 0):
                welch = float(stats.ttest_ind(x, y, equal_var=False).pvalue)
            scenario_rows.append(
                {
                    "measure": measure,
                    "scenario": scenario,
                    "first": a,
                    "second": b,
                    "seeds": seeds,
                    "nonzero": nonzero,
                    "median_difference": float(np.median(differences)) if seeds else float("nan"),
                    "mean_difference": float(differences.mean()) if seeds else float("nan"),
                    "p": p,
                    "min_p": smallest_exact_p(nonzero),
                    "welch_p": welch,
                }
            )
        adjusted = holm([r["p"] for r in scenario_rows])
        for row, p_holm in zip(scenario_rows, adjusted, strict=True):
            row["p_holm"] = p_holm
            row["min_p_holm"] = min(1.0, len(scenario_rows) * row["min_p"])
            row["can_be_significant"] = row["min_p_holm"] < ALPHA
            row["significant"] = bool(p_holm < ALPHA) if not np.isnan(p_holm) else False
        rows += scenario_rows
    return rows


def seeds_needed(pairs: int, alpha: float = ALPHA) -> int:
    """The fewest nonzero differences at which Holm over ``pairs`` comparisons can reach
    ``alpha`` with the exact test (8 for six pairs at 0.05)."""
    n = 1
    while pairs * smallest_exact_p(n) >= alpha:
        n += 1
    return n
