"""The learner's runs beside reference runs: curves, final scores, the figure and its data."""

import csv
import json

import matplotlib.image
import pytest

from vacm_analysis import calibration, cli


def learner_run(path, scores):
    path.mkdir()
    with open(path / "metrics.jsonl", "w") as out:
        for i, score in enumerate(scores):
            record = {"kind": "eval", "env_steps": 2000 * (i + 1), "success_mean": score}
            out.write(json.dumps(record) + "\n")
        out.write('{"kind": "eval", "env_st')  # a run still being written


def sb3_run(path, scores):
    path.mkdir()
    with open(path / "curve.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["env_steps", "return_mean", "return_std", "episodes"])
        for i, score in enumerate(scores):
            writer.writerow([2000 * (i + 1), score, 1.0, 10])


def test_final_scores_are_each_runs_last_evaluation(tmp_path):
    learner_run(tmp_path / "vacm-sac-seed0", [-1200.0, -400.0, -150.0])
    learner_run(tmp_path / "vacm-sac-seed1", [-1300.0, -250.0])
    sb3_run(tmp_path / "sb3-sac-seed0", [-1000.0, -170.0])
    (tmp_path / "notes").mkdir()  # not a LABEL-seedN run: ignored
    out = tmp_path / "fig" / "pendulum.png"
    cli.main(["calibration", str(tmp_path), "--out", str(out), "--published", "-200"])
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["vacm-sac"]["seeds"]["0"] == {"env_steps": 6000, "score": -150.0}
    assert summary["vacm-sac"]["mean"] == pytest.approx(-200.0)
    assert summary["vacm-sac"]["std"] == pytest.approx(50.0)
    assert summary["sb3-sac"]["runs"] == 1 and summary["published"] == -200
    with open(out.with_suffix(".csv")) as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 3 + 2 + 2
    image = matplotlib.image.imread(out)
    assert image.shape[0] > 100 and image.shape[1] > 100


def test_a_folder_without_runs_is_refused(tmp_path):
    with pytest.raises(ValueError, match="no LABEL-seedN runs"):
        calibration.collect(tmp_path)


def test_published_curves_sit_beside_ours_in_env_steps(tmp_path):
    runs = tmp_path / "runs"
    runs.mkdir()
    learner_run(runs / "sac-cartpole-swingup-seed0", [100.0, 250.0])  # policy steps 2k, 4k
    published = tmp_path / "bench.csv"
    with open(published, "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(["step", "episode", "episode_reward", "env", "seed", "agent"])
        for seed in (1, 2):
            for step, reward in ((0, 10.0), (16000, 180.0 + seed), (32000, 270.0), (48000, 999)):
                writer.writerow([step, step // 1000, reward, "cartpole_swingup", seed, "DrQ"])
        writer.writerow([16000, 16, 5.0, "walker_walk", 1, "DrQ"])
    out = tmp_path / "dmc.png"
    cli.main(
        ["calibration", str(runs), "--out", str(out), "--action-repeat", "8"]
        + ["--reference", str(published), "--max-steps", "32000"]
    )
    summary = json.loads(out.with_suffix(".json").read_text())
    # Policy steps times the repeat; the published curves cut at the same budget.
    assert summary["sac-cartpole-swingup"]["seeds"]["0"] == {"env_steps": 32000, "score": 250.0}
    assert summary["DrQ (published)"]["mean"] == pytest.approx(270.0)
    assert summary["DrQ (published)"]["runs"] == 2
    with pytest.raises(ValueError, match="no rows of env 'reacher'"):
        calibration.read_published(published, "reacher", "DrQ")
