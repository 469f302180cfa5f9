"""The ``diagnosis`` command: figures of `vacm diagnose` JSONs and of runs' train records."""

import csv
import json

import matplotlib.image
import numpy as np
import pytest

from vacm_analysis import cli
from vacm_analysis import diagnosis as diag

LAYERS = ("encoder.conv1", "actor.hidden0", "critic.q1.hidden0")


def fake_entry(label, env_steps, success, shift=0.0):
    steps = [
        {
            "t": t,
            "valve_angle": 0.1 * t,
            "target_angle": 0.05 * (t + 1),
            "reward": 1.0,
            "success": 0.5,
            "action": [0.2 * t - 0.4 + shift, -1.0, 1.0],
            "mean": [0.0, -3.0, 3.0],
            "log_std": [-1.0, -1.0, -1.0],
            "q1": 1.0 + t,
            "q2": 2.0 - t,
            "return_mc": 0.5 * t,
            "return_boot": 0.25 * t,
            "auxiliary_sq_error": 0.1,
        }
        for t in range(5)
    ]
    return {
        "label": label,
        "env_steps": env_steps,
        "success": success,
        "saturated_share": 2 / 3,
        "saturated_by_dim": [0.0, 1.0, 1.0],
        "q_minus_return": 0.75,
        "q_mean": 0.5,
        "return_boot_mean": 0.5,
        "q_gap": 0.1,
        "auxiliary_mse": 0.2,
        "auxiliary_r2": 0.4 + shift,
        "log_std_sum": -3.0,
        "dormant": [
            {"layer": layer, "units": 16, "dormant": [0.0, 0.1 * (i + 1) + shift]}
            for i, layer in enumerate(LAYERS)
        ],
        "steps": steps,
    }


def fake_diagnose(path):
    document = {
        "run": "runs/fake",
        "model": "sac",
        "seed": 7,
        "scenario": "base",
        "gamma": 0.95,
        "reward_scale": 0.1,
        "taus": [0.0, 0.025],
        "saturated_above": 0.99,
        "code_version": "test",
        "diagnoses": [fake_entry("5000", 5000, 0.45), fake_entry("10000", 10000, 0.6, 0.1)],
    }
    path.write_text(json.dumps(document))
    return path


# (env_steps, critic_grad_norm): with grad_clip 5, the clip bites on 2 of 4 records in the
# first bin and on 2 of 3 in the second.
NORMS = [(100, 1.0), (1000, 6.0), (2000, 7.0), (4900, 2.0), (5000, 6.0), (6000, 9.0), (9999, 1.0)]


def fake_run(path, final_success, half_written=False):
    path.mkdir()
    (path / "config.toml").write_text(
        '[model]\nkind = "sac"\n\n[sac]\ntarget_entropy_per_dim = -0.5\ngrad_clip = 5.0\n'
    )
    with open(path / "metrics.jsonl", "w") as out:
        for i, (steps, norm) in enumerate(NORMS):
            record = {
                "kind": "train",
                "env_steps": steps,
                "alpha": 0.1,
                "entropy": -float(i),
                "critic_grad_norm": norm,
                "q_mean": 2.0 * i,
                "auxiliary_loss": 0.3,
                "critic_loss": 1.0,
                "time": 1000.0 + i,
            }
            out.write(json.dumps(record) + "\n")
        for steps, success in ((5000, 0.4), (10000, final_success)):
            record = {"kind": "eval", "env_steps": steps, "success_mean": success, "time": 2000}
            out.write(json.dumps(record) + "\n")
        if half_written:
            out.write('{"kind": "train", "env_st')
    return path


def read_csv(path):
    with open(path) as data:
        return list(csv.DictReader(data))


def value(rows, **match):
    (row,) = [r for r in rows if all(r[k] == str(v) for k, v in match.items())]
    return float(row["value"])


def test_diagnosis_writes_three_figures_with_their_data(tmp_path, capsys):
    episodes = fake_diagnose(tmp_path / "fake.json")
    learned = fake_run(tmp_path / "learned", 0.95)
    stalled = fake_run(tmp_path / "stalled", 0.6, half_written=True)
    prefix = tmp_path / "out" / "d"
    cli.main(
        ["diagnosis", "--episodes", str(episodes), "--runs", str(learned), str(stalled)]
        + ["--out", str(prefix), "--window", "3"]
    )
    for name in ("episode", "training", "snapshots", "gait"):
        image = matplotlib.image.imread(tmp_path / "out" / f"d-{name}.png")
        assert image.shape[0] > 100 and image.shape[1] > 100
        assert (tmp_path / "out" / f"d-{name}.csv").is_file()

    # The episode: the last diagnosis, step by step.
    steps = read_csv(tmp_path / "out" / "d-episode.csv")
    assert len(steps) == 5 and {s["label"] for s in steps} == {"10000"}
    assert float(steps[3]["q_min"]) == min(1.0 + 3, 2.0 - 3)
    assert float(steps[3]["action0"]) == pytest.approx(0.2 * 3 - 0.4 + 0.1)
    assert float(steps[4]["return_boot"]) == 1.0

    # Training: per 5,000 env steps, the clip-bite share, medians and evaluations.
    training = read_csv(tmp_path / "out" / "d-training.csv")
    for run in ("learned", "stalled"):
        assert value(training, run=run, env_steps_bin=0, metric="clip_share") == 0.5
        assert value(training, run=run, env_steps_bin=5000, metric="clip_share") == 2 / 3
        assert value(training, run=run, env_steps_bin=0, metric="train_records") == 4
        # q_mean 0, 2, 4, 6 in the first bin: median 3.
        assert value(training, run=run, env_steps_bin=0, metric="q_mean") == 3.0
        assert value(training, run=run, env_steps_bin=5000, metric="critic_grad_norm") == 6.0
    assert value(training, run="learned", env_steps_bin=10000, metric="eval_success") == 0.95
    assert value(training, run="stalled", env_steps_bin=10000, metric="eval_success") == 0.6
    # The half-written last line is skipped: the stalled run has the same 7 records.
    assert value(training, run="stalled", env_steps_bin=5000, metric="train_records") == 3

    # Snapshots: each diagnosis with env steps, dormant shares at tau 0.025 per layer.
    snapshots = read_csv(tmp_path / "out" / "d-snapshots.csv")
    assert value(snapshots, env_steps=5000, metric="success") == 0.45
    assert value(snapshots, env_steps=10000, metric="auxiliary_r2") == pytest.approx(0.5)
    dormant = value(snapshots, env_steps=10000, metric="dormant[0.025]:actor.hidden0")
    assert dormant == pytest.approx(0.3)

    gaits = read_csv(tmp_path / "out" / "d-gait.csv")
    assert [g["label"] for g in gaits] == ["5000", "10000"]
    assert float(gaits[1]["turning_share"]) == 1.0 and float(gaits[1]["success"]) == 0.6

    printed = capsys.readouterr().out
    (line,) = [x for x in printed.splitlines() if x.strip().startswith("10000")]
    # label, success, saturated, Q - return, R², mean dormant over layers (0.2, 0.3, 0.4),
    # then the gait: the valve advances 0.1 rad on each of the 4 steps, ending at 0.4
    # against the target's 0.25.
    assert line.split() == ["10000", "0.600", "66.7%", "+0.75", "0.500", "30.0%"] + [
        "100.0%",
        "1.00/1.00",
        "0.100",
        "0.40/0.25",
    ]


def test_the_gait_counts_the_steps_that_turn_the_valve():
    entry = fake_entry("x", 1, 0.5)
    for t, angle in enumerate([0.0, 0.1, 0.1, 0.11, 0.3]):  # pauses on steps 2 and 3
        entry["steps"][t]["valve_angle"] = angle
    turns = diag.gait(entry)
    assert turns["turning_share"] == 0.5
    # Advances 0.1, 0, 0.01, 0.19: the first half (two of them) turns once, the second once.
    assert (turns["turning_first_half"], turns["turning_second_half"]) == (0.5, 0.5)
    assert turns["valve_middle"] == 0.1
    assert turns["advance_per_turn"] == pytest.approx((0.1 + 0.19) / 2)
    assert (turns["valve_end"], turns["target_end"]) == (0.3, 0.25)
    for step in entry["steps"]:
        step.pop("valve_angle")
    assert np.isnan(diag.gait(entry)["turning_share"])  # an env without angles


def started_at(label, start, turned):
    """An episode from valve angle ``start`` that turns it by ``turned`` on its first step
    and then stays, the target moving on at its pace."""
    entry = fake_entry(label, None, 0.4 + turned / 10)
    for t, step in enumerate(entry["steps"]):
        step["valve_angle"] = start + turned
        step["target_angle"] = start + 0.05 * (t + 1)
    return entry


def test_episodes_from_several_starts_draw_where_each_ended(tmp_path):
    """A policy that stops at one angle wherever it began: the starts figure's rows say
    where each episode began and how far it turned."""
    document = json.loads(fake_diagnose(tmp_path / "starts.json").read_text())
    document["diagnoses"] = [
        started_at("best#0", 0.5, 1.9),
        started_at("best#1", -1.0, 3.4),
        started_at("best#2", 2.6, 0.0),
    ]
    (tmp_path / "starts.json").write_text(json.dumps(document))
    turns = diag.gait(document["diagnoses"][1])
    assert turns["valve_start"] == pytest.approx(-1.0)
    assert turns["advance"] == pytest.approx(3.4)
    assert diag.varied_starts(document)
    assert not diag.varied_starts(json.loads(fake_diagnose(tmp_path / "fixed.json").read_text()))
    cli.main(
        ["diagnosis", "--episodes", str(tmp_path / "starts.json"), "--out", str(tmp_path / "z")]
    )
    rows = read_csv(tmp_path / "z-starts.csv")
    assert [r["label"] for r in rows] == ["best#0", "best#1", "best#2"]
    assert [round(float(r["valve_end"]), 3) for r in rows] == [2.4, 2.4, 2.6]
    assert matplotlib.image.imread(tmp_path / "z-starts.png").shape[0] > 100


def test_runs_are_learned_or_stalled_by_their_last_evaluation(tmp_path):
    learned = diag.read_run(fake_run(tmp_path / "a", 0.9), action_dim=6)
    stalled = diag.read_run(fake_run(tmp_path / "b", 0.89), action_dim=6)
    assert "learned" in learned.legend and "stalled" in stalled.legend
    # No summary.json: the learner has not finished them.
    assert "unfinished" in learned.legend
    assert learned.target_entropy == -3.0 and learned.grad_clip == 5.0


def test_a_label_picks_the_diagnosis(tmp_path):
    episodes = fake_diagnose(tmp_path / "fake.json")
    chosen = diag.read_episode(f"{episodes}@5000")
    assert chosen.entry["env_steps"] == 5000
    assert diag.read_episode(str(episodes)).entry["label"] == "10000"
    with pytest.raises(ValueError, match="no diagnosis labelled"):
        diag.read_episode(f"{episodes}@42")


def test_only_the_figures_the_inputs_allow(tmp_path):
    run = fake_run(tmp_path / "run", 0.5)
    cli.main(["diagnosis", "--runs", str(run), "--out", str(tmp_path / "x")])
    assert sorted(p.name for p in tmp_path.glob("x-*")) == ["x-training.csv", "x-training.png"]
    # A single diagnosis draws the episode and its gait, no snapshots.
    document = json.loads(fake_diagnose(tmp_path / "one.json").read_text())
    document["diagnoses"] = document["diagnoses"][:1]
    (tmp_path / "one.json").write_text(json.dumps(document))
    cli.main(["diagnosis", "--episodes", str(tmp_path / "one.json"), "--out", str(tmp_path / "y")])
    assert sorted(p.name for p in tmp_path.glob("y-*")) == [
        "y-episode.csv",
        "y-episode.png",
        "y-gait.csv",
        "y-gait.png",
    ]


def test_diagnosis_rejects_missing_inputs(tmp_path):
    with pytest.raises(SystemExit):
        cli.main(["diagnosis", "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit):
        cli.main(["diagnosis", "--runs", str(tmp_path), "--out", str(tmp_path / "x")])
    with pytest.raises(SystemExit):
        cli.main(["diagnosis", "--episodes", str(tmp_path / "no.json"), "--out", str(tmp_path)])
