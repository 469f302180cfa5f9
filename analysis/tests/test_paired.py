"""Table I's paired comparisons: the exact test, Holm, and what few seeds can show."""

import csv

import numpy as np
import pytest
from scipy import stats

from vacm_analysis import paired, table1


def test_the_smallest_p_and_the_seeds_holm_needs():
    assert paired.smallest_exact_p(5) == pytest.approx(0.0625)
    assert paired.smallest_exact_p(0) == 1.0
    # One comparison needs 6 seeds, six need 8 (6 x 2/256 = 0.047).
    assert paired.seeds_needed(1) == 6
    assert paired.seeds_needed(6) == 8


def test_holm_steps_down_and_stays_monotone():
    adjusted = paired.holm([0.01, 0.04, 0.03, float("nan")])
    # Sorted 0.01, 0.03, 0.04 over m = 3: 0.03, 0.06, then max(0.06, 0.04) = 0.06.
    assert adjusted[:3] == pytest.approx([0.03, 0.06, 0.06])
    assert np.isnan(adjusted[3])


def test_drops_are_base_minus_the_changed_scenario_for_runs_with_both():
    scores = {"base": {0: 0.9, 1: 0.8}, "object_change": {0: 0.6, 2: 0.5}}
    assert paired.drops(scores) == {"object_change": {0: pytest.approx(0.3)}}


def test_five_seeds_one_way_reach_only_the_smallest_p_and_cannot_pass_holm():
    seeds = range(5)
    by_model = {
        "sac": {"base": {s: 0.5 + 0.01 * s for s in seeds}},
        "vision": {"base": {s: 0.6 + 0.02 * s for s in seeds}},
        "vacm": {"base": {s: 0.7 + 0.01 * s for s in seeds}},
    }
    rows = paired.compare(by_model)
    assert [(r["first"], r["second"]) for r in rows] == [
        ("sac", "vision"),
        ("sac", "vacm"),
        ("vision", "vacm"),
    ]
    for row in rows:
        assert row["nonzero"] == 5 and row["p"] == pytest.approx(0.0625)
        assert row["min_p_holm"] == pytest.approx(3 * 0.0625)
        assert not row["can_be_significant"] and not row["significant"]
    assert rows[0]["median_difference"] == pytest.approx(-0.12)


def test_eight_seeds_of_four_ordered_models_pass_holm_on_every_pair():
    seeds = range(8)
    rng = np.random.default_rng(0)
    noise = {s: rng.uniform(0, 0.01) for s in seeds}
    by_model = {
        model: {"env_dynamics": {s: 0.5 + 0.1 * rank + noise[s] for s in seeds}}
        for rank, model in enumerate(["sac", "vision", "cognition", "vacm"])
    }
    rows = paired.compare(by_model)
    assert len(rows) == 6
    for row in rows:
        assert row["p"] == pytest.approx(2 / 256)
        assert row["can_be_significant"] and row["significant"]
        x = list(by_model[row["first"]]["env_dynamics"].values())
        y = list(by_model[row["second"]]["env_dynamics"].values())
        assert row["welch_p"] == pytest.approx(stats.ttest_ind(x, y, equal_var=False).pvalue)


def test_pairs_use_only_the_seeds_both_models_have_and_drop_ties():
    by_model = {
        "sac": {"base": {0: 0.5, 1: 0.6, 2: 0.7, 3: 0.8}},
        "vacm": {"base": {1: 0.7, 2: 0.7, 3: 0.9, 4: 1.0}},
    }
    (row,) = paired.compare(by_model)
    assert row["seeds"] == [1, 2, 3]
    assert row["nonzero"] == 2  # seed 2 ties
    assert row["p"] == pytest.approx(0.5)


def test_table1_writes_the_pairs_and_says_three_seeds_cannot_decide(tmp_path):
    from test_table1 import fake_run

    runs = []
    for seed in range(3):
        runs.append(fake_run(tmp_path, "sac", seed, 0.98, 0.70 + 0.02 * seed, 0.60))
        runs.append(fake_run(tmp_path, "vacm", seed, 0.97, 0.85 + 0.02 * seed, 0.84))
    out = tmp_path / "out"
    table1.table1(runs, out, reps=200)
    with open(out / "paired.csv") as handle:
        rows = list(csv.DictReader(handle))
    # success on three scenarios and the drop on two, one pair each.
    assert [(r["measure"], r["scenario"]) for r in rows] == [
        ("success", "base"),
        ("success", "object_change"),
        ("success", "env_dynamics"),
        ("drop", "object_change"),
        ("drop", "env_dynamics"),
    ]
    drop = next(r for r in rows if r["measure"] == "drop" and r["scenario"] == "env_dynamics")
    # SAC drops 0.38, VACM 0.13: SAC minus VACM is 0.25 on every seed.
    assert float(drop["median_difference"]) == pytest.approx(0.25)
    assert drop["seeds"] == "0 1 2"
    text = (out / "table1.md").read_text()
    assert "needs n >= 6" in text and "(cannot reach 0.05)" in text
