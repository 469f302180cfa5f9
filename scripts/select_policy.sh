#!/usr/bin/env bash
# The policy a finished budget run is scored by, chosen among its last checkpoints on
# episodes of its own (docs/decisions.md, `annealsel`), by `vacm select`: each candidate
# (the first kept checkpoint at or past each of SELECT_AT's env steps, and the final policy)
# plays 16 base episodes under action noise 1e-4 from reset seeds 5,000,000 on (a stream no
# score reads); the highest mean is chosen (ties to the later), and only the choice is then
# scored on the held-out stream, as budget.sh scores every policy. Appends two rows to
# docs/experiments/screening.csv (or $TABLE): `LABEL-budgetBk-selected` and its
# `-noise1e-4`, at the chosen checkpoint's env steps, which `budget-rules --lever LABEL
# --lever-policy selected` reads (they join the latest scored run of their seed and code
# version without a choice, so `budget.sh 100 101` then `select_policy.sh 100 101` works).
#   LABEL=annealsel scripts/select_policy.sh 103
#   SELECT_AT="90000 100000 110000" (the default; the final policy is always a candidate)
# The run must keep its checkpoints (budget.sh's runs do). MODEL, STEPS, LABEL, TABLE,
# VACM_BIN and SCORE_EXTRA (given to `vacm select`, so to every episode it plays) as for
# budget.sh.
set -euo pipefail
{
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
source scripts/run_helpers.sh
[ $# -ge 1 ] || { echo "usage: scripts/select_policy.sh SEED [SEED ...]" >&2; exit 2; }
model=${MODEL:-sac}
steps=${STEPS:-120000}
bin=${VACM_BIN:-target/release/vacm}
label=${LABEL:?LABEL names the runs (budget.sh LABEL) whose policy is chosen}
select_at=${SELECT_AT:-90000 100000 110000}
table=${TABLE:-docs/experiments/screening.csv}
[ -f "$table" ] || { echo "$table: no table (budget.sh scores the run first)" >&2; exit 1; }
before=()
for at in $select_at; do
  [ "$at" -le "$steps" ] || { echo "SELECT_AT $at is past the budget $steps" >&2; exit 2; }
  before+=($((steps - at)))
done
for seed in "$@"; do
  run=$(evidence_run "$model" "$seed" "-$label")
  # shellcheck disable=SC2086
  "$bin" select --run "$run" --before "$(IFS=,; echo "${before[*]}")" ${SCORE_EXTRA:-} >/dev/null
  chosen=$(python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["chosen_env_steps"])' \
    "$run/eval/selection.json")
  # vacm select files the choice's held-out scores as eval/selected{,-noise1e-4}.json.
  .venv/bin/python -m vacm_analysis screening-row "$run" selected --table "$table" --model "$model" \
    --seed "$seed" --setting "$label-budget$((steps / 1000))k-selected" --env-steps "$chosen" >/dev/null
  echo "$run: chose the policy at $chosen env steps ($run/eval/selection.json)"
done
tail -n 2 "$table"
exit
}
