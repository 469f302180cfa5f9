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


def test_episodes_an_env_played_itself_are_not_the_policys_curve(tmp_path):
    run = fake_run(tmp_path / "scripted", [0.4] * 6)
    with open(run / "metrics.jsonl", "a") as out:
        scripted = {"kind": "episode", "env_steps": 500, "success": 0.885, "executed_steps": 80}
        out.write(json.dumps(scripted | {"time": 1100.0}) + "\n")
    curve = plots.run_curve(run)
    assert [s for _, _, s in curve.train] == [0.4] * 6


def test_a_resumed_runs_wall_time_leaves_out_its_pause(tmp_path):
    run = tmp_path / "resumed"
    run.mkdir()
    # First invocation: records at 1000-1100 s; stopped, resumed a day later (started at
    # 90000 s, first record 5 s after), on another CPU.
    records = [
        {"kind": "episode", "env_steps": 80 * i, "success": 0.5, "time": 1000.0 + 50 * i}
        for i in range(3)
    ]
    records.append({"kind": "eval", "env_steps": 300, "success_mean": 0.9, "time": 90005.0})
    (run / "metrics.jsonl").write_text("".join(json.dumps(r) + "\n" for r in records))
    invocations = [{"started": 999, "cpu": "AMD EPYC"}, {"started": 90000, "cpu": "Intel Xeon"}]
    (run / "runs.jsonl").write_text("".join(json.dumps(i) + "\n" for i in invocations))
    curve = plots.run_curve(run)
    assert [round(h * 3600, 6) for _, h, _ in curve.train] == [0.0, 50.0, 100.0]
    # 100 s of the first invocation, then 5 s of the second.
    assert round(curve.evals[0][1] * 3600, 6) == 105.0
    assert curve.machines == ["AMD EPYC", "Intel Xeon"]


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


def test_gaps_compare_only_the_points_past_the_cut_that_both_runs_have(tmp_path):
    def run(name, evals, episodes):
        path = tmp_path / name
        path.mkdir()
        with open(path / "metrics.jsonl", "w") as out:
            for steps, success in episodes:
                out.write(
                    json.dumps({"kind": "episode", "env_steps": steps, "success": success}) + "\n"
                )
            for steps, success in evals:
                out.write(
                    json.dumps({"kind": "eval", "env_steps": steps, "success_mean": success}) + "\n"
                )
        return path

    a = run(
        "a", [(5000, 0.1), (10000, 0.5), (15000, 0.9)], [(9000, 0.2), (11000, 0.6), (12000, 0.8)]
    )
    # b resumed at 4: its evaluations sit 4 env steps past a's, in the same bins.
    b = run("b", [(5004, 0.9), (10004, 0.4), (15004, 0.6), (20004, 1.0)], [(11000, 0.5)])
    (pair,) = plots.gaps([a, b], after=7500, width=2500)
    assert pair["runs"] == ["a", "b"]
    # 5000 is before the cut and 20000 only in b: the gap is over 10000 and 15000.
    assert pair["eval_points"] == 2
    assert pair["eval_mean_abs_gap"] == pytest.approx((0.1 + 0.3) / 2)
    # a's bin 10000-12499 averages 0.6 and 0.8; its 7500 bin has no partner in b.
    assert pair["train_points"] == 1
    assert pair["train_mean_abs_gap"] == pytest.approx(0.2)


def test_gaps_command_writes_json_and_refuses_a_single_run(tmp_path, capsys):
    a = fake_run(tmp_path / "a", [0.4] * 10)
    b = fake_run(tmp_path / "b", [0.6] * 10)
    out = tmp_path / "gaps.json"
    cli.main(["gaps", str(a), str(b), "--out", str(out)])
    written = json.loads(out.read_text())
    assert written["pairs"][0]["train_mean_abs_gap"] == pytest.approx(0.2)
    assert "a vs b" in capsys.readouterr().out
    with pytest.raises(SystemExit):
        cli.main(["gaps", str(a)])


def test_a_run_comes_back_from_its_figures_csv(tmp_path):
    run = fake_run(tmp_path / "a", [0.4 + i / 100 for i in range(30)])
    (run / "best").mkdir()
    best = {"success": 0.9, "episodes": 4, "env_steps": 2400, "updates": 700}
    (run / "best" / "best.json").write_text(json.dumps(best))
    first = tmp_path / "first.png"
    plots.curves([run], first, window=5)
    # Drawn again from the CSV alone, beside a new run: the old run's rows are the same.
    second = tmp_path / "second.png"
    new = fake_run(tmp_path / "b", [0.5] * 10)
    cli.main(["curves", f"{first.with_suffix('.csv')}:a", str(new), "--out", str(second)])
    with open(first.with_suffix(".csv")) as a, open(second.with_suffix(".csv")) as b:
        before = list(csv.DictReader(a))
        after = [r for r in csv.DictReader(b) if r["run"] == "a"]
    assert after == before and len(before) == 30 + 1 + 1
    with pytest.raises(SystemExit):
        cli.main(["curves", f"{first.with_suffix('.csv')}:nobody", "--out", str(second)])


def test_curves_refuse_to_redraw_a_figure_over_the_csv_it_reads(tmp_path):
    run = fake_run(tmp_path / "a", [0.4 + i / 100 for i in range(30)])
    figure = tmp_path / "kept.png"
    plots.curves([run], figure, window=5)
    kept = figure.with_suffix(".csv").read_text()
    new = fake_run(tmp_path / "b", [0.5] * 10)
    with pytest.raises(SystemExit):
        cli.main(["curves", f"{figure.with_suffix('.csv')}:a", str(new), "--out", str(figure)])
    assert figure.with_suffix(".csv").read_text() == kept
