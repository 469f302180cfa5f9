"""Learning-curve figures from a run's metrics.jsonl."""

import csv
import json

import matplotlib.image
import pytest

from vacm_analysis import cli
from vacm_analysis import curves as plots


def fake_run(path, successes):
    path.mkdir()
    with open(path / "metrics.jsonl", "w") as out:
        for i, s in enumerate(successes):
            episode = {"kind": "episode", "env_steps": 80 * (i + 1), "success": s}
            out.write(json.dumps(episode | {"time": 1000.0 + 10 * i}) + "\n")
        evaluation = {"kind": "eval", "env_steps": 80 * len(successes), "success_mean": 0.9}
        out.write(json.dumps(evaluation | {"time": 1000.0 + 10 * len(successes)}) + "\n")
    return path


def test_curves_write_image_and_data(tmp_path):
    runs = [
        fake_run(tmp_path / "a", [0.4 + i / 100 for i in range(50)]),
        fake_run(tmp_path / "b", [0.5] * 30),
    ]
    out = tmp_path / "fig" / "curves.png"
    plots.curves(runs, out, window=5)
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 100 and image.shape[1] > 100
    with open(out.with_suffix(".csv")) as data:
        rows = list(csv.DictReader(data))
    assert len(rows) == 50 + 30 + 2
    assert {r["run"] for r in rows} == {"a", "b"}
    # Wall time counts from each run's first record.
    evaluation_a = next(r for r in rows if r["run"] == "a" and r["kind"] == "eval")
    assert float(evaluation_a["wall_s"]) == 500.0


def test_curves_mark_the_kept_best_policy(tmp_path):
    run = fake_run(tmp_path / "a", [0.5] * 10)
    (run / "best").mkdir()
    best = {"success": 0.9, "episodes": 4, "env_steps": 800, "updates": 700}
    (run / "best" / "best.json").write_text(json.dumps(best))
    out = tmp_path / "curves.png"
    plots.curves([run], out, window=5)
    with open(out.with_suffix(".csv")) as data:
        rows = list(csv.DictReader(data))
    kept = [r for r in rows if r["kind"] == "best"]
    assert len(kept) == 1 and float(kept[0]["success"]) == 0.9
    assert int(kept[0]["env_steps"]) == 800


def test_curves_reject_a_folder_without_metrics(tmp_path):
    with pytest.raises(SystemExit):
        cli.main(["curves", str(tmp_path), "--out", str(tmp_path / "x.png")])
