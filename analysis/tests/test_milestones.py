"""When runs first reach success bars."""

import csv
import json

import matplotlib.image
import pytest

from vacm_analysis import cli
from vacm_analysis import milestones as ms
from vacm_analysis.curves import Curve


def curve(name, points):
    """A curve with evaluations (env steps, success) an hour apart per 10k env steps."""
    return Curve(name, evals=[(steps, steps / 10_000, success) for steps, success in points])


def test_first_crossings_and_holding():
    learned = curve("learned", [(5000, 0.5), (10000, 0.75), (20000, 0.92), (30000, 0.88)])
    rows = {r["bar"]: r for r in ms.run_milestones(learned, (0.7, 0.9, 0.95), cores_per_run=2)}
    assert rows[0.7]["first_env_steps"] == 10000
    assert rows[0.7]["held_after"] == 1.0  # 0.92 and 0.88 both stay above 0.7
    assert rows[0.9]["first_env_steps"] == 20000
    assert rows[0.9]["held_after"] == 0.0  # fell back to 0.88
    assert rows[0.9]["first_core_minutes"] == 2 * 60 * 2.0  # 2 hours on 2 cores
    assert rows[0.95]["first_env_steps"] is None and rows[0.95]["held_after"] is None
    assert rows[0.95]["end_success"] == 0.88 and rows[0.95]["end_env_steps"] == 30000


def test_summary_counts_the_runs_that_never_got_there_and_times_the_rest(tmp_path):
    runs = [
        curve("a", [(10000, 0.8), (20000, 0.91)]),
        curve("b", [(10000, 0.5), (40000, 0.93)]),
        curve("c", [(10000, 0.5), (70000, 0.6)]),
    ]
    out = tmp_path / "fig" / "milestones.png"
    result = ms.milestones(runs, out, bars=(0.9,))
    assert result["0.9"]["runs"] == 3 and result["0.9"]["reached"] == 2
    assert result["0.9"]["median_env_steps"] == 30000.0
    assert result["0.9"]["worst_env_steps"] == 40000
    assert matplotlib.image.imread(out).shape[0] > 100
    with open(out.with_suffix(".csv")) as handle:
        rows = list(csv.DictReader(handle))
    assert [r["run"] for r in rows] == ["a", "b", "c"] and rows[2]["first_env_steps"] == ""
    assert result["0.9"]["machines"] == []  # the curves above record none
    assert json.loads(out.with_suffix(".json").read_text())["bars"] == result


def test_the_machines_a_run_ran_on_are_named(tmp_path):
    runs = [
        Curve("a", evals=[(10000, 1.0, 0.95)], machines=["AMD EPYC", "Intel Xeon"]),
        Curve("b", evals=[(10000, 1.0, 0.5)], machines=["AMD EPYC"]),
    ]
    result = ms.milestones(runs, tmp_path / "m.png", bars=(0.9,))
    assert result["0.9"]["machines"] == ["AMD EPYC", "Intel Xeon"]
    with open(tmp_path / "m.csv") as handle:
        assert [r["machines"] for r in csv.DictReader(handle)] == [
            "AMD EPYC; Intel Xeon",
            "AMD EPYC",
        ]


def test_a_run_without_evaluations_and_a_bad_bar_are_refused(tmp_path):
    with pytest.raises(ValueError, match="no deterministic evaluations"):
        ms.run_milestones(Curve("empty"))
    run = tmp_path / "r"
    run.mkdir()
    evaluation = {"kind": "eval", "env_steps": 5000, "success_mean": 0.5, "time": 1.0}
    (run / "metrics.jsonl").write_text(json.dumps(evaluation) + "\n")
    with pytest.raises(SystemExit):
        cli.main(["milestones", str(run), "--out", str(tmp_path / "m.png"), "--bars", "1.5"])
    cli.main(["milestones", str(run), "--out", str(tmp_path / "m.png")])
    assert (tmp_path / "m.csv").is_file()
