"""scripts/run_helpers.sh: the shell helpers the run scripts share."""

import json
import pathlib
import subprocess

import pytest

SCRIPTS = pathlib.Path(__file__).resolve().parents[2] / "scripts"
HELPERS = SCRIPTS / "run_helpers.sh"


def run_bash(body):
    return subprocess.run(
        ["bash", "-c", f"source {HELPERS}\n{body}"], capture_output=True, text=True, timeout=30
    )


def test_wait_named_reports_a_failed_run_that_ended_before_the_last_one():
    # The failing run ends first and the last one succeeds: a bare `wait A B` would say 0.
    result = run_bash(
        "(exit 3) & a=$!\n(sleep 0.2; exit 0) & b=$!\nwait_named INT runs/first=$a runs/second=$b"
    )
    assert result.returncode == 1
    assert "runs/first: exited with status 3" in result.stderr
    assert "runs/second" not in result.stderr


def test_wait_named_waits_for_every_run_and_passes_when_all_succeed(tmp_path):
    marker = tmp_path / "done"
    result = run_bash(
        f"(exit 0) & a=$!\n(sleep 0.2; touch {marker}) & b=$!\nwait_named INT a=$a b=$b"
    )
    assert result.returncode == 0, result.stderr
    assert marker.exists()


def tree_with_env_sh(tree):
    """A tree holding only this checkout's scripts/env.sh; returns the copy's path."""
    (tree / "scripts").mkdir(parents=True)
    env_sh = tree / "scripts" / "env.sh"
    env_sh.write_text((SCRIPTS / "env.sh").read_text())
    return env_sh


def test_env_sh_puts_its_own_trees_packages_first_on_the_path(tmp_path):
    # A tree set aside (scripts/aside.sh) must serve its own env server and write its rows
    # with its own analysis package, not the ones the .venv's editable installs point at.
    env_sh = tree_with_env_sh(tmp_path)
    result = subprocess.run(
        [
            "bash",
            "-c",
            f"PYTHONPATH=/elsewhere; source {env_sh}; echo $PYTHONPATH",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.stdout.strip() == f"{tmp_path}/envserver:{tmp_path}/analysis:/elsewhere"


def test_env_sh_sourced_again_or_from_another_tree_keeps_one_entry_each_its_own_first(tmp_path):
    trees = [tmp_path / "one", tmp_path / "two"]
    one, two = (tree_with_env_sh(tree) for tree in trees)
    result = subprocess.run(
        [
            "bash",
            "-c",
            f"set -u; PYTHONPATH=/a:{trees[0]}/envserver:{trees[0]}/envserver:/b; "
            f"source {one}; source {two}; source {one}; echo $PYTHONPATH; echo $PATH",
        ],
        capture_output=True,
        text=True,
        timeout=30,
    )
    assert result.returncode == 0, result.stderr
    pythonpath, path = result.stdout.split()
    one_path, two_path = (f"{tree}/envserver:{tree}/analysis" for tree in trees)
    assert pythonpath == f"{one_path}:{two_path}:/a:/b"
    entries = path.split(":")
    assert entries[:2] == [f"{trees[0]}/.venv/bin", f"{trees[1]}/.venv/bin"]
    assert [entries.count(entry) for entry in entries[:2]] == [1, 1]


def test_aside_refuses_a_folder_that_exists(tmp_path):
    (tmp_path / "runs").mkdir()
    result = subprocess.run(
        [str(SCRIPTS / "aside.sh"), str(tmp_path)], capture_output=True, text=True, timeout=30
    )
    assert result.returncode == 1
    assert "exists" in result.stderr
    assert list(tmp_path.iterdir()) == [tmp_path / "runs"]


def test_wait_named_waits_out_an_interrupt_and_reports_no_run_that_exited_cleanly():
    # As in evidence.sh: the signal is passed on, and each run winds down and exits 0.
    result = run_bash(
        "(trap 'exit 0' TERM; while :; do sleep 0.05; done) & a=$!\n"
        "(trap 'sleep 0.3; exit 0' TERM; while :; do sleep 0.05; done) & b=$!\n"
        "(sleep 0.3; kill -TERM $$) &\n"
        'wait_named TERM first=$a second=$b; echo "rc=$?"'
    )
    assert result.stderr == ""
    assert result.stdout.strip() == "rc=130"


def test_evidence_run_names_the_folder_evidence_sh_trains_into():
    result = run_bash('evidence_run sac 0; evidence_run sac 103 -anneal; evidence_run vacm 7 ""')
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == [
        "runs/evidence-sac",
        "runs/evidence-sac-seed103-anneal",
        "runs/evidence-vacm-seed7",
    ]


def test_first_snapshot_at_takes_the_first_kept_checkpoint_at_or_past_the_steps(tmp_path):
    for steps in (5004, 90004, 100004, 65004, 120004):
        (tmp_path / "snapshots" / str(steps)).mkdir(parents=True)
    result = run_bash(
        f"first_snapshot_at {tmp_path} 70000; first_snapshot_at {tmp_path} 90004; "
        f"first_snapshot_at {tmp_path} 100005; echo end; first_snapshot_at {tmp_path} 130000"
    )
    assert result.returncode == 0, result.stderr
    assert result.stdout.split() == ["90004", "90004", "120004", "end"]


FAKE_VACM = r"""#!/usr/bin/env bash
# `vacm eval` as the scoring scripts call it: writes RUN/eval/NAME.json, NAME as vacm names
# it (last / snapshot-N, then -noise1e-4), or --out. Scores encode the policy and stream so
# that a row shows where it came from: held-out 0.9 + steps/1e7, validation 0.5 + steps/1e7
# and 0.3 more at $PEAK's steps (the noisy mean 0.001 below the one episode). `vacm select`
# (the learner's tests check its choice) as select_policy.sh reads it: it chooses $PEAK's
# checkpoint, else the final policy, and files that one's held-out scores as `selected`.
set -euo pipefail
if [ "$1" = select ]; then
  [ "$2" = --run ] || exit 9
  run=$3 final=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["env_steps"])' \
    "$3/summary.json")
  chosen=${PEAK:-$final}
  mkdir -p "$run/eval"
  for steps in 90004 100004 110004; do echo '{}' >"$run/eval/validation-snapshot-$steps.json"; done
  echo "{\"chosen_env_steps\": $chosen}" >"$run/eval/selection.json"
  for noise in "" -noise1e-4; do
    score=$(python3 -c "print(0.9 + $chosen / 1e7 - (0.001 if '$noise' else 0))")
    echo "{\"scenarios\": {\"base\": {\"success_mean\": $score, \"episodes\": 16}}}" \
      >"$run/eval/selected$noise.json"
  done
  exit 0
fi
[ "$1" = eval ] || exit 9
shift
run= name=last steps= noise= out= first=
while [ $# -gt 0 ]; do
  case "$1" in
    --run) run=$2; shift 2 ;;
    --snapshot) name=snapshot-$2 steps=$2; shift 2 ;;
    --policy) shift 2 ;;
    --action-noise) noise=-noise$2; shift 2 ;;
    --first-seed) first=$2; shift 2 ;;
    --out) out=$2; shift 2 ;;
    *) shift ;;
  esac
done
if [ -z "$steps" ]; then
  steps=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["env_steps"])' \
    "$run/summary.json")
fi
base=0.9
[ -z "$first" ] || base=0.5
[ -z "$first" ] || [ "$steps" != "${PEAK:-}" ] || base=0.8
score=$(python3 -c "print($base + $steps / 1e7 - (0.001 if '$noise' else 0))")
mkdir -p "$run/eval"
echo "{\"scenarios\": {\"base\": {\"success_mean\": $score, \"episodes\": 16}}}" \
  >"${out:-$run/eval/$name$noise.json}"
"""


def scoring_tree(tmp_path):
    """A tree with the scoring scripts, this checkout's .venv, a fake vacm and one finished
    run of sac seed 104 labelled `lever`, with checkpoints kept."""
    tree = tmp_path / "tree"
    (tree / "scripts").mkdir(parents=True)
    for name in ("budget.sh", "select_policy.sh", "run_helpers.sh", "env.sh"):
        (tree / "scripts" / name).write_text((SCRIPTS / name).read_text())
    (tree / ".venv").symlink_to(SCRIPTS.parent / ".venv")
    fake = tree / "vacm"
    fake.write_text(FAKE_VACM)
    fake.chmod(0o755)
    run = tree / "runs" / "evidence-sac-seed104-lever"
    for steps in (60004, 70004, 90004, 100004, 110004, 120004):
        (run / "snapshots" / str(steps)).mkdir(parents=True)
    (run / "summary.json").write_text('{"env_steps": 120004, "best_eval": {"code_version": "v9"}}')
    (run / "config.toml").write_text("[sac]\npolicy_average = 0.0\n")
    return tree, run


@pytest.mark.parametrize(
    "peak, chosen",
    [
        # Validation scores rise with the steps: the final policy is chosen.
        ("", ["120004,0.9120", "120004,0.9110"]),
        # One checkpoint validates best: it is chosen, and scored on the held-out stream.
        ("100004", ["100004,0.9100", "100004,0.9090"]),
    ],
)
def test_budget_and_select_policy_write_the_rows_the_rules_read(tmp_path, peak, chosen):
    tree, run = scoring_tree(tmp_path)
    env = {"PATH": "/usr/bin:/bin", "VACM_BIN": str(tree / "vacm"), "PEAK": peak}
    for script, extra in (("budget.sh", {"SCORE_ONLY": "1"}), ("select_policy.sh", {})):
        result = subprocess.run(
            ["bash", str(tree / "scripts" / script), "104"],
            env={**env, **extra, "LABEL": "lever"},
            capture_output=True,
            text=True,
            timeout=120,
        )
        assert result.returncode == 0, result.stderr
    lines = (tree / "docs" / "experiments" / "screening.csv").read_text().splitlines()
    assert lines == [
        "model,seed,setting,env_steps,final_base_success,passes,code_version",
        "sac,104,lever,70004,0.9070,1,v9",
        "sac,104,lever-noise1e-4,70004,0.9060,1,v9",
        "sac,104,lever-budget120k,120004,0.9120,1,v9",
        "sac,104,lever-budget120k-noise1e-4,120004,0.9110,1,v9",
        f"sac,104,lever-budget120k-selected,{chosen[0]},1,v9",
        f"sac,104,lever-budget120k-selected-noise1e-4,{chosen[1]},1,v9",
    ]
    selection = json.loads((run / "eval" / "selection.json").read_text())
    assert selection["chosen_env_steps"] == int(chosen[0].split(",")[0])
    assert (run / "eval" / "validation-snapshot-90004.json").exists()
