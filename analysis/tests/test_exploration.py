"""The ``exploration`` command: explored episodes against the policy's deterministic stop."""

import csv
import json

import pytest

from vacm_analysis import cli
from vacm_analysis import exploration as ex


def episode(label, furthest, end, success=0.5):
    """An episode whose valve rises linearly to FURTHEST, then falls back to END."""
    angles = [furthest * t / 4 for t in range(5)] + [end]
    steps = [{"t": t, "valve_angle": a, "target_angle": 0.05 * t} for t, a in enumerate(angles)]
    return {"label": label, "success": success, "steps": steps}


def write(path, run, explore, episodes):
    document = {"run": run, "model": "sac", "seed": 1, "explore": explore, "diagnoses": episodes}
    path.write_text(json.dumps(document))
    return path


def test_noise_names_read_the_learners_debug_text():
    assert ex.noise_name(None) == "deterministic"
    assert ex.noise_name("Ar1 { rho: 0.0 }") == "white"
    assert ex.noise_name("Ar1 { rho: 0.8 }") == "AR(1) 0.8"
    assert ex.noise_name("Colored { beta: 1.0, horizon: 80 }") == "1/f^1"
    assert ex.noise_name("Colored { beta: 1.0, horizon: 80 }", 2.0) == "1/f^1 x2"
    assert ex.noise_name("Ar1 { rho: 0.0 }", 1.0) == "white"
    names = ["1/f^1 x2", "1/f^1", "AR(1) 0.8", "white x2", "white"]
    assert sorted(names, key=ex.noise_order) == [
        "white",
        "AR(1) 0.8",
        "1/f^1",
        "white x2",
        "1/f^1 x2",
    ]


def test_an_episode_passes_when_its_valve_goes_beyond_the_stop_by_the_margin(tmp_path):
    files = [
        write(tmp_path / "det.json", "runs/a", None, [episode("best", 0.5, 0.1)]),
        write(
            tmp_path / "pink.json",
            "runs/a",
            "Colored { beta: 1.0, horizon: 80 }",
            # Past 0.5 + 1.0 at one step, even though it ends below: passed. Then not.
            [episode("best#0", 1.6, 0.4, 0.7), episode("best#1", 1.4, 1.4, 0.6)],
        ),
        write(tmp_path / "white.json", "runs/a", "Ar1 { rho: 0.0 }", [episode("best#0", 0.6, 0.6)]),
    ]
    out = tmp_path / "fig"
    cli.main(["exploration", *map(str, files), "--out", str(out)])
    assert (tmp_path / "fig.png").stat().st_size > 1000
    summary = ex.exploration(files, out)
    by_noise = {s["noise"]: s for s in summary}
    assert (by_noise["1/f^1"]["passed"], by_noise["1/f^1"]["episodes"]) == (1, 2)
    assert by_noise["white"]["passed"] == 0
    assert by_noise["1/f^1"]["success_mean"] == pytest.approx(0.65)
    low, high = by_noise["1/f^1"]["wilson95"]
    assert 0 < low < 0.5 < high < 1
    with (tmp_path / "fig.csv").open() as handle:
        rows = list(csv.DictReader(handle))
    assert [r["passed"] for r in rows] == ["True", "False", "False"]
    assert {r["stop"] for r in rows} == {"0.5"}  # the furthest angle, not the last (0.1)
    with (tmp_path / "fig-angles.csv").open() as handle:
        angles = list(csv.DictReader(handle))
    assert [(r["noise"], r["label"]) for r in angles][:2] == [
        ("deterministic", "best"),
        ("1/f^1", "best#0"),
    ]
    assert float(angles[1]["angle_4"]) == pytest.approx(1.6)
    # A wider margin passes nothing.
    assert all(s["passed"] == 0 for s in ex.exploration(files, out, margin=2.0))


def test_a_policy_without_its_deterministic_episode_is_refused(tmp_path):
    pink = write(tmp_path / "p.json", "runs/a", "Ar1 { rho: 0.8 }", [episode("b", 1, 1)])
    with pytest.raises(ValueError, match="no deterministic episode"):
        ex.exploration([pink], tmp_path / "fig")
    det = write(tmp_path / "d.json", "runs/a", None, [episode("b", 1, 1)])
    with pytest.raises(ValueError, match="no explored episodes"):
        ex.exploration([det], tmp_path / "fig")
    with pytest.raises(ValueError, match="comes twice"):
        ex.exploration([det, pink, pink], tmp_path / "fig")
    # The stop is one episode's, and a policy's episodes come from one setting.
    two = write(tmp_path / "two.json", "runs/a", None, [episode("b", 1, 1), episode("b#1", 1, 1)])
    with pytest.raises(ValueError, match="2 deterministic episodes"):
        ex.exploration([two, pink], tmp_path / "fig")
    other = write(tmp_path / "o.json", "other/a", "Ar1 { rho: 0.0 }", [episode("b", 1, 1)])
    with pytest.raises(ValueError, match="another run, scenario or env options"):
        ex.exploration([det, pink, other], tmp_path / "fig")
    # best/ and last/ of one run are two policies: a stop of one is not the other's.
    last = write(tmp_path / "l.json", "runs/a", "Ar1 { rho: 0.8 }", [episode("last#0", 1, 1)])
    with pytest.raises(ValueError, match="a last: no deterministic episode"):
        ex.exploration([det, pink, last], tmp_path / "fig")


def test_checkpoint_copies_are_policies_of_their_own(tmp_path):
    """``vacm diagnose --snapshots``: one JSON holds several checkpoints, each its own stop."""

    def at(steps, *args):
        return {**episode(*args), "env_steps": steps}

    det = write(
        tmp_path / "det.json",
        "runs/a",
        None,
        [at(5004, "5004", 0.5, 0.5), at(10004, "10004", 2.0, 2.0)],
    )
    ar1 = write(
        tmp_path / "ar1.json",
        "runs/a",
        "Ar1 { rho: 0.8 }",
        [at(5004, "5004#0", 1.7, 1.7), at(10004, "10004#0", 2.7, 2.7)],
    )
    summary = ex.exploration([det, ar1], tmp_path / "fig")
    assert {(s["policy"], s["stop"], s["passed"]) for s in summary} == {
        ("a@5004", 0.5, 1),
        ("a@10004", 2.0, 0),
    }
