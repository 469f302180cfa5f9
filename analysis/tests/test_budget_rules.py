"""The budget's and the average's rules over a screening table."""

import csv
import json

import matplotlib.image
import pytest

from vacm_analysis import budget_rules as br
from vacm_analysis import cli
from vacm_analysis.tables import wilson

HEADER = "model,seed,setting,env_steps,final_base_success,passes,code_version\n"


def rows_of(seed, version, screen, final, averaged=None, one_episode_offset=0.01):
    """The rows budget.sh writes for one run: judged (noisy) and one-episode scores."""
    lines = []
    settings = [("base", 70004, screen), ("budget120k", 120004, final)]
    if averaged:
        settings += [
            ("base-averaged", 70004, averaged[0]),
            ("budget120k-averaged", 120004, averaged[1]),
        ]
    for setting, steps, value in settings:
        for suffix, v in (("", value + one_episode_offset), ("-noise1e-4", value)):
            lines.append(
                f"sac,{seed},{setting}{suffix},{steps},{v:.4f},{int(v >= 0.9)},{version}\n"
            )
    return "".join(lines)


def write_table(path, body):
    path.write_text(HEADER + body)
    return path


def test_wilson_matches_the_published_intervals():
    low, high = wilson(5, 10)
    assert (round(low, 2), round(high, 2)) == (0.24, 0.76)
    low, high = wilson(3, 4)
    assert (round(low, 2), round(high, 2)) == (0.30, 0.95)
    assert wilson(0, 4)[0] == 0.0 and wilson(4, 4)[1] == pytest.approx(1.0)
    with pytest.raises(ValueError):
        wilson(5, 4)


def test_parse_seeds():
    assert br.parse_seeds("100-102,105") == [100, 101, 102, 105]
    with pytest.raises(ValueError, match="backwards"):
        br.parse_seeds("105-100")


def test_the_last_run_of_a_seed_counts_and_one_episode_rows_alone_do_not(tmp_path):
    table = write_table(
        tmp_path / "s.csv",
        "sac,100,base,70004,0.9900,1,old\n"  # a 70k-only run: no judged rows, not a budget run
        + rows_of(100, "v1", 0.50, 0.60)
        + rows_of(100, "v2", 0.88, 0.96)
        + rows_of(101, "v2", 0.80, 0.97).replace("sac,", "vacm,"),  # another model
    )
    runs = br.budget_runs(br.read_table(table), "sac", [100, 101], 120_000)
    assert list(runs) == [100]
    assert runs[100]["code_version"] == "v2"
    assert runs[100]["screen_online"] == 0.88 and runs[100]["budget_online"] == 0.96
    assert runs[100]["screen_online_one_episode"] == pytest.approx(0.89)
    assert runs[100]["screen_averaged"] is None

    # Two runs of one seed at one commit are two blocks: the later one counts, whole.
    table = write_table(
        tmp_path / "t.csv",
        rows_of(100, "v", 0.50, 0.60, averaged=(0.5, 0.6)) + rows_of(100, "v", 0.88, 0.96),
    )
    runs = br.budget_runs(br.read_table(table), "sac", [100], 120_000)
    assert (runs[100]["screen_online"], runs[100]["budget_online"]) == (0.88, 0.96)
    assert runs[100]["budget_averaged"] is None


def test_budget_rule_adopts_on_two_gains_and_rejects_a_break(tmp_path):
    seeds = [100, 101, 102]
    gains = rows_of(100, "v", 0.88, 0.96) + rows_of(101, "v", 0.60, 0.95)
    table = write_table(tmp_path / "a.csv", gains + rows_of(102, "v", 0.96, 0.97))
    rule = br.budget_rule(br.budget_runs(br.read_table(table), "sac", seeds, 120_000), seeds)
    assert (rule["gain"], rule["broken"], rule["verdict"]) == (2, [], "adopted")
    assert rule["budget"]["confirm"]["k"] == 3 and rule["screen"]["pass"]["k"] == 1

    # Seed 102 passed 0.9 at 70k and ends below it: a break, whatever the gain.
    table = write_table(tmp_path / "b.csv", gains + rows_of(102, "v", 0.93, 0.85))
    rule = br.budget_rule(br.budget_runs(br.read_table(table), "sac", seeds, 120_000), seeds)
    assert (rule["broken"], rule["verdict"]) == ([102], "rejected")

    # A seed not yet run leaves a met count undecided (it could still lose 0.95).
    table = write_table(tmp_path / "c.csv", gains)
    rule = br.budget_rule(br.budget_runs(br.read_table(table), "sac", seeds, 120_000), seeds)
    assert (rule["missing"], rule["verdict"]) == ([102], "undecided")

    # One gain on all seeds falls short.
    table = write_table(
        tmp_path / "d.csv",
        rows_of(100, "v", 0.88, 0.96)
        + rows_of(101, "v", 0.60, 0.70)
        + rows_of(102, "v", 0.96, 0.97),
    )
    rule = br.budget_rule(br.budget_runs(br.read_table(table), "sac", seeds, 120_000), seeds)
    assert (rule["gain"], rule["verdict"]) == (1, "rejected")


def test_average_rule_compares_within_each_run(tmp_path):
    seeds = [100, 101]
    table = write_table(
        tmp_path / "s.csv",
        rows_of(100, "v", 0.88, 0.94, averaged=(0.89, 0.96))
        + rows_of(101, "v", 0.60, 0.93, averaged=(0.62, 0.955)),
    )
    runs = br.budget_runs(br.read_table(table), "sac", seeds, 120_000)
    at_budget = br.average_rule(runs, seeds, "budget")
    assert (at_budget["gain"], at_budget["verdict"]) == (2, "adopted")
    at_screen = br.average_rule(runs, seeds, "screen")
    assert (at_screen["gain"], at_screen["verdict"]) == (0, "rejected")


def test_command_writes_figure_rows_and_verdicts(tmp_path):
    table = write_table(
        tmp_path / "s.csv",
        rows_of(100, "v", 0.88, 0.96, averaged=(0.89, 0.95)) + rows_of(101, "v", 0.60, 0.97),
    )
    out = tmp_path / "fig" / "rules.png"
    cli.main(["budget-rules", str(table), "--seeds", "100-101", "--out", str(out)])
    assert matplotlib.image.imread(out).shape[2] in (3, 4)
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    assert [r["seed"] for r in rows] == ["100", "101"]
    assert rows[1]["screen_averaged"] == ""  # no average kept: an empty cell
    summary = json.loads(out.with_suffix(".json").read_text())
    assert summary["budget_rule"]["verdict"] == "adopted"
    assert summary["average_rule"]["budget"]["missing"] == [101]


def test_a_table_without_budget_runs_is_named(tmp_path):
    table = write_table(tmp_path / "s.csv", "sac,100,base,70004,0.9900,1,old\n")
    with pytest.raises(ValueError, match="no sac run of seeds"):
        br.budget_rules(table, tmp_path / "x.png", [100])


def lever_rows(label, seed, version, screen, final):
    """The rows budget.sh writes for a run with LABEL=label."""
    rows = rows_of(seed, version, screen, final)
    return rows.replace(",budget120k", f",{label}-budget120k").replace(",base", f",{label}")


def test_a_lever_is_judged_against_the_defaults_final_policies(tmp_path):
    seeds = [100, 101, 102]
    # Defaults: 0.96, 0.89, 0.93 at 120k; the pink runs, written after them at another
    # code version and interleaved: 0.97, 0.96, 0.955.
    body = (
        rows_of(100, "v1", 0.88, 0.96)
        + lever_rows("pink", 100, "v2", 0.90, 0.97)
        + rows_of(101, "v1", 0.60, 0.89)
        + rows_of(102, "v1", 0.85, 0.93)
        + lever_rows("pink", 101, "v2", 0.70, 0.96)
    )
    table = write_table(tmp_path / "s.csv", body)
    out = tmp_path / "rules.png"
    summary = br.budget_rules(table, out, seeds, lever="pink")
    rule = summary["lever_rule"]
    assert rule["missing"] == [102] and rule["verdict"] == "undecided"
    # The defaults' own rows are not mixed with the lever's.
    assert summary["budget_rule"]["missing"] == []
    table = write_table(tmp_path / "s.csv", body + lever_rows("pink", 102, "v2", 0.9, 0.955))
    rule = br.budget_rules(table, out, seeds, lever="pink")["lever_rule"]
    assert (rule["gain"], rule["broken"], rule["verdict"]) == (2, [], "adopted")
    assert rule["lever"]["confirm"]["k"] == 3 and rule["defaults"]["confirm"]["k"] == 1
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    assert [r["pink_budget_online"] for r in rows] == ["0.97", "0.96", "0.955"]
    # A lever that takes a defaults' pass below 0.9 is rejected at once.
    broken = body.replace(
        ",pink-budget120k-noise1e-4,120004,0.9700", ",pink-budget120k-noise1e-4,120004,0.8500"
    )
    rule = br.budget_rules(write_table(tmp_path / "s.csv", broken), out, seeds, lever="pink")[
        "lever_rule"
    ]
    assert rule["broken"] == [100] and rule["verdict"] == "rejected"
    # Seed 101 (the defaults' 0.89) ends at 0.93: short of 0.95 and no break. Seed 102
    # could add one more gain at most, so the margin of two is out of reach: rejected
    # before 102 runs.
    short = body.replace(
        ",pink-budget120k-noise1e-4,120004,0.9600", ",pink-budget120k-noise1e-4,120004,0.9300"
    )
    rule = br.budget_rules(write_table(tmp_path / "s.csv", short), out, seeds, lever="pink")[
        "lever_rule"
    ]
    assert (rule["gain"], rule["best_gain"], rule["missing"]) == (0, 1, [102])
    assert rule["broken"] == [] and rule["verdict"] == "rejected"
    with pytest.raises(ValueError, match="not base"):
        br.budget_rules(table, out, seeds, lever="base")


def selected_rows(label, seed, version, steps, value):
    """The rows select_policy.sh appends after a run's budget.sh rows."""
    setting = f"{label}-budget120k-selected"
    return "".join(
        f"sac,{seed},{setting}{suffix},{steps},{v:.4f},{int(v >= 0.9)},{version}\n"
        for suffix, v in (("", value + 0.01), ("-noise1e-4", value))
    )


def test_a_lever_can_be_judged_on_its_selected_policies(tmp_path):
    seeds = [100, 101]
    # Defaults 0.96 and 0.89; the lever's final policies 0.94 and 0.96, its chosen ones
    # 0.97 and 0.955: on its final policies a gain of 0, on the chosen ones 1.
    body = (
        rows_of(100, "v1", 0.88, 0.96)
        + rows_of(101, "v1", 0.60, 0.89)
        + lever_rows("sel", 100, "v2", 0.90, 0.94)
        + selected_rows("sel", 100, "v2", 110004, 0.97)
        + lever_rows("sel", 101, "v2", 0.90, 0.96)
    )
    table = write_table(tmp_path / "s.csv", body)
    out = tmp_path / "rules.png"
    final = br.budget_rules(table, out, seeds, lever="sel")["lever_rule"]
    assert (final["gain"], final["missing"], final["lever_policy"]) == (0, [], "online")
    # Seed 101's run has no choice yet: missing on the selected side, not scored as final
    # (it can add one gain at most, short of the margin of two).
    chosen = br.budget_rules(table, out, seeds, lever="sel", lever_policy="selected")
    rule = chosen["lever_rule"]
    assert (rule["gain"], rule["missing"], rule["best_gain"]) == (0, [101], 1)
    assert "selected policies" in rule["rule"]
    table = write_table(tmp_path / "s.csv", body + selected_rows("sel", 101, "v2", 120004, 0.955))
    rule = br.budget_rules(table, out, seeds, lever="sel", lever_policy="selected")["lever_rule"]
    assert (rule["gain"], rule["missing"], rule["lever"]["confirm"]["k"]) == (1, [], 2)
    rows = list(csv.DictReader(out.with_suffix(".csv").open()))
    assert [r["sel_budget_selected"] for r in rows] == ["0.97", "0.955"]
    with pytest.raises(ValueError, match="lever-policy"):
        br.budget_rules(table, out, seeds, lever="sel", lever_policy="best")


def scored_run(tmp_path, scores, version="abc123", env_steps=120004):
    """A run folder with a summary and one evaluation per NAME: SCORE of SCORES."""
    run = tmp_path / "run"
    (run / "eval").mkdir(parents=True)
    (run / "summary.json").write_text(
        json.dumps({"env_steps": env_steps, "best_eval": {"code_version": version}})
    )
    for name, score in scores.items():
        (run / "eval" / f"{name}.json").write_text(
            json.dumps({"scenarios": {"base": {"success_mean": score, "episodes": 16}}})
        )
    return run


def test_screening_row_appends_a_policys_two_rows_under_a_new_header(tmp_path, capsys):
    run = scored_run(tmp_path, {"last": 0.96, "last-noise1e-4": 0.9412})
    table = tmp_path / "t.csv"
    args = ["--model", "sac", "--seed", "104", "--setting", "annealsel-budget120k"]
    cli.main(["screening-row", str(run), "last", "--table", str(table), *args])
    cli.main(["screening-row", str(run), "last", "--table", str(table), *args, "--env-steps", "7"])
    lines = table.read_text().splitlines()
    assert lines[0] + "\n" == HEADER
    assert lines[1:] == [
        "sac,104,annealsel-budget120k,120004,0.9600,1,abc123",
        "sac,104,annealsel-budget120k-noise1e-4,120004,0.9412,1,abc123",
        "sac,104,annealsel-budget120k,7,0.9600,1,abc123",
        "sac,104,annealsel-budget120k-noise1e-4,7,0.9412,1,abc123",
    ]
    assert "annealsel-budget120k-noise1e-4,7,0.9412" in capsys.readouterr().out
    # What it wrote is what the rules read.
    rows = br.read_table(table)
    assert [r["final_base_success"] for r in rows] == ["0.9600", "0.9412", "0.9600", "0.9412"]


def test_screening_row_refuses_a_missing_evaluation_and_a_foreign_table(tmp_path):
    run = scored_run(tmp_path, {"last": 0.5})  # no noisy evaluation
    table = tmp_path / "t.csv"
    with pytest.raises(ValueError, match="last-noise1e-4.json: no such evaluation"):
        br.score_rows(run, "last", "sac", 1, "base", 10)
    (run / "eval" / "last-noise1e-4.json").write_text(json.dumps({"scenarios": {}}))
    with pytest.raises(ValueError, match="no 'base' scenario"):
        br.score_rows(run, "last", "sac", 1, "base", 10)
    table.write_text("model,seed,score\nsac,1,0.5\n")
    with pytest.raises(ValueError, match="columns"):
        br.append_rows(table, [])
    assert table.read_text() == "model,seed,score\nsac,1,0.5\n"  # nothing written


def test_a_run_without_evaluations_records_no_code_version(tmp_path):
    run = scored_run(tmp_path, {})
    (run / "summary.json").write_text(json.dumps({"env_steps": 5, "best_eval": None}))
    assert br.run_code_version(run) == ""


def test_screening_row_names_a_run_without_a_summary_and_writes_nothing(tmp_path, capsys):
    run = scored_run(tmp_path, {"last": 0.96, "last-noise1e-4": 0.95})
    (run / "summary.json").unlink()
    table = tmp_path / "t.csv"
    args = ["--model", "sac", "--seed", "1", "--setting", "base"]
    with pytest.raises(SystemExit):
        cli.main(["screening-row", str(run), "last", "--table", str(table), *args])
    assert "summary.json: no summary (has the run ended?)" in capsys.readouterr().err
    assert not table.exists()


def test_chosen_rows_written_after_both_runs_blocks_join_their_own_runs(tmp_path):
    # `budget.sh 100 101` then `select_policy.sh 100 101`: both blocks, then both choices.
    body = (
        lever_rows("sel", 100, "v2", 0.90, 0.94)
        + lever_rows("sel", 101, "v2", 0.90, 0.93)
        + selected_rows("sel", 100, "v2", 110004, 0.97)
        + selected_rows("sel", 101, "v2", 110004, 0.955)
    )
    runs = br.budget_run_history(
        br.read_table(write_table(tmp_path / "s.csv", body)), "sac", [100, 101], 120_000, "sel"
    )
    assert [(s, len(r), r[0]["budget_selected"]) for s, r in sorted(runs.items())] == [
        (100, 1, 0.97),
        (101, 1, 0.955),
    ]
    # A second run of seed 100 at the same commit takes the choice written after it.
    body += lever_rows("sel", 100, "v2", 0.91, 0.92) + selected_rows("sel", 100, "v2", 100004, 0.96)
    runs = br.budget_run_history(
        br.read_table(write_table(tmp_path / "s.csv", body)), "sac", [100], 120_000, "sel"
    )
    assert [r["budget_selected"] for r in runs[100]] == [0.97, 0.96]
