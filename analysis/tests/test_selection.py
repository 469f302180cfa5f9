"""The policy chosen among a run's last checkpoints on its validation episodes."""

import json

import pytest

from vacm_analysis import cli
from vacm_analysis import selection as sel


def eval_result(path, mean, policy="snapshot-90004", episodes=16):
    path.write_text(
        json.dumps(
            {
                "policy": policy,
                "action_noise": 1e-4,
                "seed_range": "5000000 onwards (--first-seed)",
                "scenarios": {"base": {"episodes": episodes, "success_mean": mean}},
            }
        )
    )
    return path


def test_the_highest_validation_mean_is_chosen_and_a_tie_goes_to_the_later(tmp_path, capsys):
    a = eval_result(tmp_path / "a.json", 0.95)
    b = eval_result(tmp_path / "b.json", 0.97, "snapshot-100004")
    c = eval_result(tmp_path / "c.json", 0.97, "last")
    out = tmp_path / "selection.json"
    cli.main(["select-policy", f"90004={a}", f"120004={c}", f"100004={b}", "--out", str(out)])
    assert capsys.readouterr().out.strip() == "120004"
    summary = json.loads(out.read_text())
    assert summary["chosen_env_steps"] == 120004
    assert [c["env_steps"] for c in summary["candidates"]] == [90004, 100004, 120004]
    low = eval_result(tmp_path / "c.json", 0.93, "last")
    assert (
        sel.select_policy([f"90004={a}", f"100004={b}", f"120004={low}"])["chosen_env_steps"]
        == 100004
    )


def test_bad_candidates_are_named(tmp_path):
    a = eval_result(tmp_path / "a.json", 0.95)
    with pytest.raises(ValueError, match="ENV_STEPS=EVAL.json"):
        sel.select_policy([str(a)])
    with pytest.raises(ValueError, match="same env steps"):
        sel.select_policy([f"90004={a}", f"90004={a}"])
    nan = eval_result(tmp_path / "nan.json", float("nan"))
    with pytest.raises(ValueError, match="success_mean"):
        sel.select_policy([f"90004={nan}"])
    other = tmp_path / "other.json"
    other.write_text(json.dumps({"scenarios": {"lights": {"episodes": 1, "success_mean": 1}}}))
    with pytest.raises(ValueError, match="no 'base' scenario"):
        sel.select_policy([f"90004={other}"])
    with pytest.raises(ValueError, match="no candidates"):
        sel.choose([])
