"""The confirmation's verdict over the planned runs."""

import csv
import json

import matplotlib.image
import pytest

from vacm_analysis import cli
from vacm_analysis import confirmation as cf
from vacm_analysis.budget_rules import budget_rules

HEADER = "model,seed,setting,env_steps,final_base_success,passes,code_version\n"


def run_rows(model, seed, final, screen=0.9, version="abc1234"):
    """The rows budget.sh writes for one finished run: the 70k snapshot and the final
    policy, each judged (noisy mean) and as one episode."""
    lines = []
    for setting, steps, value in (("base", 70004, screen), ("budget120k", 120004, final)):
        for suffix, v in (("", value + 0.01), ("-noise1e-4", value)):
            passes = int(v >= 0.9)
            lines.append(f"{model},{seed},{setting}{suffix},{steps},{v:.4f},{passes},{version}\n")
    return "".join(lines)


def test_parse_plan():
    assert cf.parse_plan("sac:200-202,vacm:200,203") == {
        "sac": [200, 201, 202],
        "vacm": [200, 203],
    }
    with pytest.raises(ValueError, match="unknown model"):
        cf.parse_plan("ppo:200-201")
    with pytest.raises(ValueError, match="twice"):
        cf.parse_plan("sac:200,sac:201")
    with pytest.raises(ValueError, match="MODEL:SEEDS"):
        cf.parse_plan("200-201")


def table_rows(body):
    return list(csv.DictReader((HEADER + body).splitlines()))


def test_under_way_until_every_run_finished_and_not_met_at_the_first_failure():
    plan = {"sac": [200, 201, 202], "vacm": [200]}
    result = cf.confirm(
        table_rows(run_rows("sac", 200, 0.97) + run_rows("sac", 201, 0.96)), plan, 120_000
    )
    assert result["verdict"] == "under way"
    assert result["still_to_run"] == {"sac": [202], "vacm": [200]}
    assert result["per_model"]["sac"]["confirm"]["k"] == 2
    assert result["per_model"]["sac"]["finished"] == 2
    assert result["per_model"]["vacm"]["finished"] == 0

    body = run_rows("sac", 200, 0.97) + run_rows("sac", 201, 0.93)
    result = cf.confirm(table_rows(body), plan, 120_000)
    # A run at 0.93 passes 0.9 but not the confirmation's 0.95, and no rerun undoes it.
    assert result["verdict"] == "not met" and result["failed"] == [("sac", 201)]
    assert result["failed_one_episode"] == [("sac", 201)]  # 0.94 on its one episode
    assert result["per_model"]["sac"]["pass"]["k"] == 2

    body += run_rows("sac", 202, 0.99) + run_rows("vacm", 200, 0.95)
    assert cf.confirm(table_rows(body), plan, 120_000)["verdict"] == "not met"
    met = body.replace(",0.9300,", ",0.9600,")
    assert cf.confirm(table_rows(met), plan, 120_000)["verdict"] == "met"


def test_a_run_short_of_the_budget_is_still_to_run(tmp_path):
    # budget.sh writes only the snapshot rows of a run stopped short of the budget.
    short = "".join(
        line for line in run_rows("sac", 200, 0.97).splitlines(True) if "budget" not in line
    )
    table = tmp_path / "confirmation.csv"
    table.write_text(HEADER + short + run_rows("sac", 201, 0.96))
    out = tmp_path / "fig" / "confirmation.png"
    result = cf.confirmation(table, out, {"sac": [200, 201]}, 120_000)
    assert result["still_to_run"] == {"sac": [200]} and result["verdict"] == "under way"
    assert matplotlib.image.imread(out).shape[0] > 100
    with open(out.with_suffix(".csv")) as handle:
        written = list(csv.DictReader(handle))
    assert [(r["seed"], r["final"]) for r in written] == [("201", "0.96")]
    assert json.loads(out.with_suffix(".json").read_text())["verdict"] == "under way"


def test_the_figure_may_not_write_its_rows_over_the_table(tmp_path):
    table = tmp_path / "confirmation.csv"
    kept = HEADER + run_rows("sac", 200, 0.97)
    table.write_text(kept)
    with pytest.raises(ValueError, match="the table read"):
        cf.confirmation(table, tmp_path / "confirmation.png", {"sac": [200]}, 120_000)
    with pytest.raises(ValueError, match="the table read"):
        budget_rules(table, tmp_path / "confirmation.png", seeds=[200])
    assert table.read_text() == kept


def test_the_command_prints_the_rates(tmp_path, capsys):
    table = tmp_path / "t.csv"
    table.write_text(HEADER + run_rows("sac", 200, 0.97))
    cli.main(
        ["confirmation", str(table), "--plan", "sac:200-201", "--out", str(tmp_path / "c.png")]
    )
    printed = capsys.readouterr().out
    assert "sac: 1 of 2 runs finished" in printed and "verdict: under way" in printed
    assert "on one deterministic episode: under way" in printed


def test_a_seeds_first_run_counts_and_a_rerun_is_named():
    plan = {"sac": [200]}
    failed = run_rows("sac", 200, 0.91, version="v1")
    # Scored twice (a resumed run's rows again): the same run, no rerun.
    result = cf.confirm(table_rows(failed + failed), plan, 120_000)
    assert result["verdict"] == "not met" and result["reruns_ignored"] == []
    # Run again at another code version, passing: the first run still decides.
    rerun = run_rows("sac", 200, 0.99, version="v2")
    result = cf.confirm(table_rows(failed + rerun), plan, 120_000)
    assert result["verdict"] == "not met" and result["reruns_ignored"] == [("sac", 200)]
    assert result["runs"][0]["final"] == 0.91


def test_the_plan_refuses_a_seed_twice_and_strips_names():
    assert cf.parse_plan(" vacm : 200-201") == {"vacm": [200, 201]}
    with pytest.raises(ValueError, match="twice"):
        cf.parse_plan("sac:200,200")


def selected_rows(model, seed, chosen, steps=110004, version="abc1234"):
    """The two rows select_policy.sh writes for a run labelled `sel`: its chosen policy."""
    return "".join(
        f"{model},{seed},sel-budget120k-selected{suffix},{steps},{v:.4f},1,{version}\n"
        for suffix, v in (("", chosen + 0.01), ("-noise1e-4", chosen))
    )


def labelled(rows, label="sel"):
    """run_rows' rows as a lever's: settings LABEL and LABEL-budget120k."""
    return "".join(
        line.replace(",base", f",{label}", 1).replace(",budget120k", f",{label}-budget120k", 1)
        for line in rows.splitlines(keepends=True)
    )


def test_a_lever_is_confirmed_on_its_chosen_policy_once_chosen(tmp_path, capsys):
    plan = {"sac": [200, 201]}
    # Seed 200's final policy misses, its choice passes; 201 has ended, not yet chosen.
    body = labelled(run_rows("sac", 200, 0.94)) + selected_rows("sac", 200, 0.955)
    body += labelled(run_rows("sac", 201, 0.97))
    result = cf.confirm(table_rows(body), plan, 120_000, label="sel", policy="selected")
    assert result["verdict"] == "under way" and result["still_to_run"] == {"sac": [201]}
    assert [(r["seed"], r["final"]) for r in result["runs"]] == [(200, 0.955)]
    assert result["policy"] == "selected" and result["label"] == "sel"
    # Judged on the final policy, the same rows fail; the defaults' runs are not these.
    final = cf.confirm(table_rows(body), plan, 120_000, label="sel")
    assert final["verdict"] == "not met" and final["failed"] == [("sac", 200)]
    assert cf.confirm(table_rows(body), plan, 120_000)["still_to_run"] == {"sac": [200, 201]}
    table = tmp_path / "t.csv"
    table.write_text(HEADER + body + selected_rows("sac", 201, 0.9))
    cli.main(
        ["confirmation", str(table), "--plan", "sac:200-201", "--out", str(tmp_path / "c.png")]
        + ["--label", "sel", "--policy", "selected"]
    )
    assert "verdict: not met" in capsys.readouterr().out
    written = json.loads((tmp_path / "c.json").read_text())
    assert written["failed"] == [["sac", 201]]
    with pytest.raises(ValueError, match="unknown policy"):
        cf.confirm(table_rows(body), plan, 120_000, policy="best")
