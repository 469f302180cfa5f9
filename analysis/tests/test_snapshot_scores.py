"""Online against averaged policy at every snapshot: pairing, shares, steadiness, files."""

import json

import matplotlib.image
import pytest

from vacm_analysis import cli, snapshot_scores


def fake_eval(folder, run, steps, averaged, success, noise=0.0, episodes=1):
    policy = f"snapshot-{steps}" + ("-averaged" if averaged else "")
    path = folder / f"{run}-{policy}-noise{noise:g}.json"
    path.write_text(
        json.dumps(
            {
                "run": f"runs/{run}/",
                "policy": policy,
                "action_noise": noise,
                "scenarios": {"base": {"success_mean": success, "episodes": episodes}},
            }
        )
    )
    return path


def test_pairs_shares_and_steadiness(tmp_path):
    online = {10_000: 0.5, 20_000: 0.96, 30_000: 0.88, 40_000: 0.97}
    averaged = {10_000: 0.5, 20_000: 0.93, 30_000: 0.95, 40_000: 0.96}
    paths = [fake_eval(tmp_path, "a", k, False, v) for k, v in online.items()]
    paths += [fake_eval(tmp_path, "a", k, True, v) for k, v in averaged.items()]
    out = tmp_path / "figs" / "snapshots.png"
    cli.main(["snapshot-scores", *map(str, paths), "--out", str(out), "--after", "20000"])
    summary = json.loads(out.with_suffix(".json").read_text())["runs"]["a"]["noise 0"]
    assert summary["snapshots"] == {"online": 3, "averaged": 3}
    assert summary["online"]["share_at_0.95"] == pytest.approx(2 / 3)
    assert summary["averaged"]["share_at_0.95"] == pytest.approx(2 / 3)
    assert summary["online"]["share_at_0.9"] == pytest.approx(2 / 3)
    assert summary["averaged"]["share_at_0.9"] == pytest.approx(1.0)
    # |0.88 - 0.96|, |0.97 - 0.88| against |0.95 - 0.93|, |0.96 - 0.95|
    assert summary["online"]["mean_step_change"] == pytest.approx(0.085)
    assert summary["averaged"]["mean_step_change"] == pytest.approx(0.015)
    assert summary["paired"] == {
        "n": 3,
        "mean_difference": pytest.approx((-0.03 + 0.07 - 0.01) / 3),
        "averaged_higher": 1,
    }
    rows = out.with_suffix(".csv").read_text().splitlines()
    assert len(rows) == 1 + 8 and rows[0].startswith("run,env_steps,weights")
    assert matplotlib.image.imread(out).shape[0] > 100


def test_a_result_that_is_not_a_snapshot_is_named(tmp_path):
    path = tmp_path / "last.json"
    path.write_text(json.dumps({"run": "r", "policy": "last", "scenarios": {}}))
    with pytest.raises(ValueError, match="is not a snapshot"):
        snapshot_scores.read_snapshot_eval(path)
