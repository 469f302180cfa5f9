"""Each visual-change member's drop from a run's base score."""

import csv
import json

import matplotlib.image
import pytest

from vacm_analysis import cli
from vacm_analysis import severity as sv


def write_result(folder, stem, model, scenario, mean, episodes=20):
    """A ``vacm eval`` result as scripts/severity.sh names it: FOLDER/STEM.json."""
    folder.mkdir(parents=True, exist_ok=True)
    summary = {
        "model": model,
        "scenarios": {scenario: {"episodes": episodes, "success_mean": mean, "success_std": 0.1}},
    }
    (folder / f"{stem}.json").write_text(json.dumps(summary))
    return folder / f"{stem}.json"


def run_results(folder, model, base, members):
    paths = [write_result(folder, "base", model, "base", base, episodes=1)]
    for stem, mean in members.items():
        paths.append(write_result(folder, stem, model, stem.split("-")[0], mean))
    return paths


def test_drops_sums_and_control(tmp_path):
    paths = run_results(
        tmp_path / "sac-seed0",
        "sac",
        0.96,
        {
            "env_dynamics-none": 0.96,
            "env_dynamics-floor-texture": 0.70,
            "env_dynamics-light-intensity": 0.90,
            "env_dynamics-all": 0.60,
            "object_change-marker-removed": 0.50,
        },
    )
    paths += run_results(
        tmp_path / "vacm-seed0",
        "vacm",
        0.98,
        {
            "env_dynamics-none": 0.97,
            "env_dynamics-floor-texture": 0.88,
            "env_dynamics-light-intensity": 0.98,
            "env_dynamics-all": 0.78,
            "object_change-marker-removed": 0.90,
        },
    )
    out = tmp_path / "fig" / "severity.png"
    summary = sv.severity(paths, out)
    dynamics = summary["env_dynamics"]
    texture = dynamics["members"]["floor texture"]
    assert texture["mean_drop"] == pytest.approx((0.26 + 0.10) / 2)
    assert texture["min_drop"] == pytest.approx(0.10) and texture["runs_losing_over_0.05"] == 2
    assert dynamics["members"]["light intensity"]["runs_losing_over_0.05"] == 1
    assert dynamics["largest_single"] == "floor texture"
    assert dynamics["sum_of_single_drops"] == pytest.approx(0.18 + 0.03)
    assert dynamics["all_drop"] == pytest.approx(0.28)
    assert dynamics["control_max_abs_drop"] == pytest.approx(0.01)
    assert summary["object_change"]["members"]["marker removed"]["max_drop"] == pytest.approx(0.46)
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    assert len(rows) == 10 and {r["run"] for r in rows} == {"sac-seed0", "vacm-seed0"}
    assert json.loads(out.with_suffix(".json").read_text()) == summary
    assert matplotlib.image.imread(out).shape[0] > 200


def test_names_and_missing_base_are_errors(tmp_path):
    assert sv.parse_member(tmp_path / "env_dynamics-light-colour.json") == (
        "env_dynamics",
        "light colour",
    )
    with pytest.raises(ValueError, match="FAMILY-MEMBER"):
        sv.parse_member(tmp_path / "fog.json")
    lone = write_result(tmp_path / "r", "env_dynamics-all", "sac", "env_dynamics", 0.5)
    with pytest.raises(ValueError, match="no base.json"):
        sv.severity([lone], tmp_path / "x.png")
    wrong = write_result(tmp_path / "s", "object_change-all", "sac", "env_dynamics", 0.5)
    with pytest.raises(ValueError, match="no 'object_change' scenario"):
        sv.read_result(wrong)


def test_command_line(tmp_path, capsys):
    paths = run_results(tmp_path / "a", "sac", 0.9, {"object_change-all": 0.6})
    cli.main(["severity", *map(str, paths), "--out", str(tmp_path / "s.png")])
    assert "written to" in capsys.readouterr().out
    assert (tmp_path / "s.csv").exists()
