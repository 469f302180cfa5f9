"""Table I from evaluated runs: the statistics, the files, and clear errors."""

import csv
import json

import matplotlib.image
import numpy as np
import pytest
from scipy import stats

from vacm_analysis import cli, curves, table1

REPS = 200  # bootstrap resamples: enough for the tests' checks, and quick


def fake_run(
    root, model, seed, base, object_change, env_dynamics, episodes=20, gamma=0.95, unseen=None
):
    run = root / f"{model}-seed{seed}"
    (run / "eval").mkdir(parents=True)
    (run / "config.toml").write_text(
        f'[model]\nkind = "{model}"\n\n[sac]\ngamma = {gamma}\n\n'
        f"[run]\nseed = {seed}\ntorch_threads = {seed + 1}\n"
    )
    (run / "summary.json").write_text(json.dumps({"env_steps": 50_000 + seed}))
    values = {"base": base, "object_change": object_change, "env_dynamics": env_dynamics}
    if unseen is not None:  # runs evaluated before the column existed have none
        values["unseen_textures"] = unseen
    scenarios = {
        name: {"success_mean": value, "success_std": 0.0, "episodes": episodes}
        for name, value in values.items()
    }
    (run / "eval" / "best.json").write_text(
        json.dumps({"scenarios": scenarios, "code_version": "0.1.0 (test)"})
    )
    return run


@pytest.fixture
def runs(tmp_path):
    made = []
    for seed in range(3):
        made.append(fake_run(tmp_path, "sac", seed, 0.98, 0.70 + 0.02 * seed, 0.60 + 0.01 * seed))
        made.append(fake_run(tmp_path, "vacm", seed, 0.97, 0.85 + 0.02 * seed, 0.84 - 0.01 * seed))
    return made


def test_table_has_the_papers_statistics(runs, tmp_path):
    rows = table1.table1(runs, tmp_path / "out", reps=REPS)
    by = {(r["model"], r["scenario"]): r for r in rows}
    sac, vacm = by[("sac", "object_change")], by[("vacm", "object_change")]
    assert sac["seeds"] == 3 and sac["mean"] == pytest.approx(0.72)
    assert sac["std"] == pytest.approx(np.std([0.70, 0.72, 0.74], ddof=1))
    welch = stats.ttest_ind([0.85, 0.87, 0.89], [0.70, 0.72, 0.74], equal_var=False).pvalue
    assert sac["welch_p_vacm"] == pytest.approx(welch)
    assert np.isnan(vacm["welch_p_vacm"])  # VACM is not tested against itself
    # Three seeds: rliable's statistics would be the mean and the range, so they are n/a.
    assert np.isnan(sac["iqm"]) and np.isnan(sac["iqm_ci_low"]) and np.isnan(sac["p_vacm_better"])
    assert "fewer than 5 seeds" in (tmp_path / "out" / "table1.md").read_text()


def test_five_seeds_get_rliables_statistics_reproducibly(tmp_path):
    made = []
    for seed in range(5):
        made.append(fake_run(tmp_path, "sac", seed, 0.98, 0.70 + 0.02 * seed, 0.6))
        made.append(fake_run(tmp_path, "vacm", seed, 0.97, 0.85 + 0.02 * seed, 0.8))
    rows = table1.table1(made, tmp_path / "out", reps=REPS)
    sac = next(r for r in rows if (r["model"], r["scenario"]) == ("sac", "object_change"))
    # VACM beats SAC on every seed pair here: the probability of improvement is 1.
    assert sac["p_vacm_better"] == pytest.approx(1.0)
    assert sac["iqm_ci_low"] <= sac["iqm"] <= sac["iqm_ci_high"]
    # The IQM of 0.70..0.78 trims a quarter at each end.
    assert sac["iqm"] == pytest.approx(0.74)
    # Reproducible: the bootstrap is seeded.
    again = table1.table1(made, tmp_path / "again", reps=REPS)
    assert json.dumps(again) == json.dumps(rows)


def test_one_seed_a_side_claims_no_improvement(tmp_path):
    # One seed each: the probability of improvement would be 1 with the interval [1, 1].
    made = [
        fake_run(tmp_path, "sac", 0, 0.9, 0.5, 0.5),
        fake_run(tmp_path, "vacm", 0, 0.9, 0.8, 0.8),
        fake_run(tmp_path, "vision", 0, 0.9, 0.6, 0.6),
        fake_run(tmp_path, "vision", 1, 0.9, 0.7, 0.7),
    ]
    rows = table1.table1(made, tmp_path / "out", reps=REPS)
    for row in rows:
        assert np.isnan(row["p_vacm_better"]) and np.isnan(row["p_vacm_better_ci_low"])
    # Two seeds for the baseline and one for VACM is still one a side.
    assert "P(VACM > Vision Model) n/a" in (tmp_path / "out" / "table1.md").read_text()


def test_table_files(runs, tmp_path):
    out = tmp_path / "out"
    cli.main(["table1", *map(str, runs), "--out", str(out), "--reps", str(REPS)])
    text = (out / "table1.md").read_text()
    assert "| SAC | 0.980 +- 0.000" in text and "Environmental dynamics" in text
    assert "SAC 3 (0, 1, 2)" in text and "20 evaluation episodes" in text
    assert "0.1.0 (test)" in text and "50000-50002" in text
    with open(out / "table1.csv") as handle:
        rows = list(csv.DictReader(handle))
    assert len(rows) == 2 * 3
    assert matplotlib.image.imread(out / "table1.png").shape[0] > 100
    # table1.json: the same numbers as data, strict JSON (NaN as null), and the lines under
    # the table rebuilt from it.
    data = json.loads((out / "table1.json").read_text(), parse_constant=pytest.fail)
    assert list(data["models"]) == ["sac", "vacm"]
    assert data["models"]["sac"]["seeds"] == [0, 1, 2]
    for row in rows:
        numbers = data["models"][row["model"]]["scenarios"][row["scenario"]]
        assert list(numbers) == [k for k in row if k not in ("model", "scenario")]
        for key, value in numbers.items():
            assert (float("nan") if value is None else value) == pytest.approx(
                float(row[key]), nan_ok=True
            ), key
    assert data["models"]["vacm"]["scenarios"]["base"]["welch_p_vacm"] is None
    assert data["episodes"] == 20 and data["env_steps"] == {"min": 50000, "max": 50002}
    assert data["code_versions"] == ["0.1.0 (test)"] and data["config_differences"] == {}
    assert all(f"\n{line}\n" in text for line in table1.notes(data))


def test_a_run_without_its_evaluation_is_named(tmp_path):
    run = fake_run(tmp_path, "sac", 0, 0.9, 0.8, 0.7)
    (run / "eval" / "best.json").unlink()
    with pytest.raises(SystemExit):
        cli.main(["table1", str(run), "--out", str(tmp_path / "out")])
    with pytest.raises(ValueError, match=r"best.json is missing \(run `vacm eval"):
        table1.read_run(run)


def test_model_curves_average_the_seeds(tmp_path):
    runs = []
    for seed, values in enumerate([(0.4, 0.6), (0.5, 0.9)]):
        run = fake_run(tmp_path, "vacm", seed, 0.9, 0.8, 0.7)
        with open(run / "metrics.jsonl", "w") as out:
            out.write(json.dumps({"kind": "episode", "env_steps": 80, "success": 0.4, "time": 0.0}))
            out.write("\n")
            for i, value in enumerate(values):
                record = {"kind": "eval", "env_steps": 5000 * (i + 1), "success_mean": value}
                out.write(json.dumps(record | {"time": 600.0 * (i + 1) * (seed + 1)}) + "\n")
        runs.append(run)
    rows = curves.model_curves(runs, tmp_path / "curves.png")
    assert [(r["env_steps"], r["seeds"]) for r in rows] == [(5000, 2), (10000, 2)]
    assert rows[1]["mean"] == pytest.approx(0.75)
    assert (rows[1]["min"], rows[1]["max"]) == (0.6, 0.9)
    # The seeds' mean wall time to the step, from each run's first record.
    assert rows[0]["wall_s"] == pytest.approx((600 + 1200) / 2)
    assert matplotlib.image.imread(tmp_path / "curves.png").shape[0] > 100
    with open(tmp_path / "curves.csv") as data:
        assert len(list(csv.DictReader(data))) == 2


def test_the_table_says_whether_its_runs_were_trained_alike(runs, tmp_path):
    # Seeds, models and threads differ in the fixture: that is placement, not training.
    text = table1.markdown([], [table1.read_run(r) for r in runs])
    assert "Every run has the same config" in text
    # One run with another discount, and one trained in bfloat16 where the rest used float32.
    other = fake_run(tmp_path / "other", "vacm", 7, 0.9, 0.8, 0.7, gamma=0.99)
    (other / "runs.jsonl").write_text(json.dumps({"precision": "bfloat16"}) + "\n")
    (runs[0] / "runs.jsonl").write_text(json.dumps({"precision": "float32"}) + "\n")
    text = table1.markdown([], [table1.read_run(r) for r in [*runs, other]])
    assert 'Configs differ in: precision used ("bfloat16", "float32", null)' in text
    assert "sac.gamma (0.95, 0.99)" in text
    assert "torch_threads" not in text
    # table1.json holds the values themselves, which the note writes as JSON.
    differences = table1.summary([], [table1.read_run(r) for r in [*runs, other]])
    assert differences["config_differences"]["precision used"] == ["bfloat16", "float32", None]
    assert differences["config_differences"]["sac.gamma"] == [0.95, 0.99]


def test_the_unseen_textures_column_where_runs_have_it(tmp_path):
    older = [fake_run(tmp_path / "older", "sac", seed, 0.98, 0.7, 0.6) for seed in range(2)]
    table1.table1(older, tmp_path / "older-out", reps=REPS)
    assert (
        "Unseen textures (not in the paper)" not in (tmp_path / "older-out/table1.md").read_text()
    )
    runs = [
        fake_run(tmp_path, model, seed, 0.98, 0.7, 0.6, unseen=0.5 + 0.1 * seed)
        for model in ("sac", "vacm")
        for seed in range(2)
    ]
    rows = table1.table1(runs, tmp_path / "out", reps=REPS)
    unseen = {r["model"]: r for r in rows if r["scenario"] == "unseen_textures"}
    assert unseen["sac"]["mean"] == pytest.approx(0.55) and unseen["sac"]["seeds"] == 2
    text = (tmp_path / "out" / "table1.md").read_text()
    assert "| Unseen textures |" in text and "Unseen textures (not in the paper)" in text


def test_the_footnote_names_the_machines_that_trained_and_evaluated(tmp_path):
    runs = []
    for seed, (cpu, precision) in enumerate(
        [("AMD EPYC", "float32"), ("AMD EPYC", "float32"), ("Xeon", "bfloat16")]
    ):
        run = fake_run(tmp_path, "sac", seed, 0.98, 0.7, 0.6)
        (run / "runs.jsonl").write_text(json.dumps({"cpu": cpu, "precision": precision}) + "\n")
        evaluation = json.loads((run / "eval" / "best.json").read_text())
        if seed < 2:  # the third was evaluated before evaluations recorded their machine
            evaluation |= {"cpu": "AMD EPYC", "precision": "float32"}
        (run / "eval" / "best.json").write_text(json.dumps(evaluation))
        runs.append(run)
    table1.table1(runs, tmp_path / "out", reps=REPS)
    text = (tmp_path / "out" / "table1.md").read_text()
    assert "Trained on: AMD EPYC, float32 (2 runs); Xeon, bfloat16 (1 run)." in text
    assert "Evaluated on: AMD EPYC, float32 (2 runs); not recorded (1 run)." in text
    machines = json.loads((tmp_path / "out" / "table1.json").read_text())["machines"]
    assert machines["trained"] == {"AMD EPYC, float32": 2, "Xeon, bfloat16": 1}


def _noisy_base(run, mean, episodes=16, policy="best"):
    base = {"success_mean": mean, "success_std": 0.01, "episodes": episodes}
    (run / "eval" / f"{policy}-noise1e-4.json").write_text(
        json.dumps({"scenarios": {"base": base}, "action_noise": 1e-4})
    )


def test_base_is_the_noisy_mean_only_where_every_run_has_it(runs, tmp_path):
    for i, run in enumerate(runs):
        _noisy_base(run, 0.90 + 0.01 * i)
    rows = table1.table1(runs, tmp_path / "all", reps=REPS)
    by = {(r["model"], r["scenario"]): r for r in rows}
    # runs alternate sac, vacm: sac's are 0.90, 0.92, 0.94
    assert by[("sac", "base")]["mean"] == pytest.approx(0.92)
    assert by[("sac", "object_change")]["mean"] == pytest.approx(0.72)  # unchanged
    data = json.loads((tmp_path / "all" / "table1.json").read_text())
    assert data["base"]["episodes"] == 16
    assert (
        "mean of 16 episodes at action noise 1e-4" in (tmp_path / "all" / "table1.md").read_text()
    )
    # The drop from base is taken from the same base score.
    drops = [p for p in data["paired"] if p["measure"] == "drop"]
    assert drops
    # One run without it: the table falls back to one episode for all, and says so.
    (runs[0] / "eval" / "best-noise1e-4.json").unlink()
    rows = table1.table1(runs, tmp_path / "some", reps=REPS)
    by = {(r["model"], r["scenario"]): r for r in rows}
    assert by[("sac", "base")]["mean"] == pytest.approx(0.98)
    assert (
        "one deterministic episode (n = 1 per run)" in (tmp_path / "some" / "table1.md").read_text()
    )


def test_the_chosen_policies_are_scored_and_said_so(runs, tmp_path):
    for run in runs:
        (run / "eval" / "best.json").rename(run / "eval" / "selected.json")
    cli.main(
        [
            "table1",
            *map(str, runs),
            "--policy",
            "selected",
            "--out",
            str(tmp_path / "out"),
            "--reps",
            str(REPS),
        ]
    )
    markdown = (tmp_path / "out" / "table1.md").read_text()
    assert "selected/ of each run" in markdown and "every column is held out" in markdown
    with pytest.raises(SystemExit):
        cli.main(["table1", str(runs[0]), "--policy", "chosen", "--out", str(tmp_path / "x")])
