"""A deterministic score beside the same policy's noisy episodes."""

import csv
import json

import matplotlib.image
import pytest

from vacm_analysis import cli
from vacm_analysis import score_noise as sn


def write_eval(folder, name, run, noise, scores):
    """A ``vacm eval`` result pair: NAME.json and NAME.csv."""
    folder.mkdir(parents=True, exist_ok=True)
    summary = {"run": run, "model": "sac", "action_noise": noise, "scenarios": {}}
    (folder / f"{name}.json").write_text(json.dumps(summary))
    with (folder / f"{name}.csv").open("w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["scenario", "episode", "seed", "success"])
        for i, s in enumerate(scores):
            writer.writerow(["base", i, 100 + i, s])
        writer.writerow(["object_change", 0, 7, 0.1])  # another scenario: not read
    return folder / f"{name}.json"


def test_rows_and_summary(tmp_path):
    paths = [
        write_eval(tmp_path, "a0", "runs/a", 0.0, [0.96]),
        write_eval(tmp_path, "a1", "runs/a", 1e-4, [0.97, 0.93, 0.89, 0.95]),
        write_eval(tmp_path, "b0", "runs/b", 0.0, [0.99]),
        write_eval(tmp_path, "b1", "runs/b", 1e-4, [0.99, 0.98]),
    ]
    out = tmp_path / "fig" / "noise.png"
    summary = sn.score_noise(paths, out)
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    a = next(r for r in rows if r["run"] == "runs/a")
    assert float(a["noiseless"]) == 0.96 and int(a["episodes"]) == 4
    assert float(a["min"]) == 0.89 and float(a["max"]) == 0.97
    assert float(a["share_at_0.9"]) == 0.75 and float(a["share_at_0.95"]) == 0.5
    entry = summary["0.0001"]
    assert entry["runs"] == 2
    # Run a straddles both bars, run b neither.
    assert entry["straddle_0.9"] == 1 and entry["straddle_0.95"] == 1
    assert entry["noiseless_pass_0.95"] == 2 and entry["mean_pass_0.95"] == 1
    assert json.loads(out.with_suffix(".json").read_text())["bars"] == [0.9, 0.95]
    assert matplotlib.image.imread(out).shape[0] > 100


def test_a_run_without_its_noiseless_score_is_refused(tmp_path):
    path = write_eval(tmp_path, "a1", "runs/a", 1e-4, [0.9])
    with pytest.raises(ValueError, match="runs/a: no result without --action-noise"):
        sn.noise_rows([sn.read_eval(path)])


def test_the_command(tmp_path, capsys):
    paths = [
        write_eval(tmp_path, "a0", "runs/a", 0.0, [0.5]),
        write_eval(tmp_path, "a1", "runs/a", 1e-3, [0.4, 0.6]),
    ]
    out = tmp_path / "n.png"
    cli.main(["score-noise", *map(str, paths), "--out", str(out), "--bars", "0.5"])
    assert "written to" in capsys.readouterr().out
    assert json.loads(out.with_suffix(".json").read_text())["noise"]["0.001"]["straddle_0.5"] == 1
