#!/usr/bin/env bash
# The policy a finished budget run is scored by, chosen among its last checkpoints on
# episodes of its own (docs/decisions.md, `annealsel`): each candidate (the first kept
# checkpoint at or past each of SELECT_AT's env steps, and the final policy) plays 16 base
# episodes under action noise 1e-4 from reset seeds 5,000,000 on (`vacm eval --first-seed`,
# a stream no score reads); the highest mean is chosen (ties to the later), and only the
# choice is then scored on the held-out stream, as budget.sh scores every policy. Appends
# two rows to docs/experiments/screening.csv (or $TABLE): `LABEL-budgetBk-selected` and its
# `-noise1e-4`, at the chosen checkpoint's env steps, which `budget-rules --lever LABEL
# --lever-policy selected` reads (they join the latest scored run of their seed and code
# version without a choice, so `budget.sh 100 101` then `select_policy.sh 100 101` works).
#   LABEL=annealsel scripts/select_policy.sh 103
#   SELECT_AT="90000 100000 110000" (the default; the final policy is always a candidate)
# The run must keep its checkpoints (budget.sh's runs do). MODEL, STEPS, LABEL, TABLE,
# VACM_BIN and SCORE_EXTRA (given to every `vacm eval`, validation's too) as for budget.sh.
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
validation=(--scenarios base --action-noise 1e-4 --episodes 16 --first-seed 5000000)
noisy=(--scenarios base --action-noise 1e-4 --episodes "${NOISY_EPISODES:-16}")
for seed in "$@"; do
  run=$(evidence_run "$model" "$seed" "-$label")
  [ -f "$run/summary.json" ] || { echo "$run: no summary.json (has the run ended?)" >&2; exit 1; }
  final=$(run_env_steps "$run")
  [ "$final" -ge "$steps" ] || { echo "$run: stopped at $final env steps, short of $steps" >&2; exit 1; }
  candidates=()
  for at in $select_at; do
    snapshot=$(first_snapshot_at "$run" "$at")
    [ -n "$snapshot" ] || { echo "$run: no kept checkpoint at or past $at env steps" >&2; exit 1; }
    [ "$snapshot" -lt "$final" ] || continue # the final policy is the last candidate
    out=$run/eval/validation-snapshot-$snapshot.json
    # shellcheck disable=SC2086
    "$bin" eval --run "$run" --snapshot "$snapshot" "${validation[@]}" ${SCORE_EXTRA:-} --out "$out" >/dev/null
    candidates+=("$snapshot=$out")
  done
  out=$run/eval/validation-last.json
  # shellcheck disable=SC2086
  "$bin" eval --run "$run" --policy last "${validation[@]}" ${SCORE_EXTRA:-} --out "$out" >/dev/null
  candidates+=("$final=$out")
  chosen=$(.venv/bin/python -m vacm_analysis select-policy "${candidates[@]}" --out "$run/eval/selection.json")
  if [ "$chosen" = "$final" ]; then
    policy=(--policy last) name=last
  else
    policy=(--snapshot "$chosen") name=snapshot-$chosen
  fi
  # The held-out scores: budget.sh made them for the final policy already.
  # shellcheck disable=SC2086
  [ -f "$run/eval/$name.json" ] ||
    "$bin" eval --run "$run" "${policy[@]}" --scenarios base --episodes 1 ${SCORE_EXTRA:-} >/dev/null
  # shellcheck disable=SC2086
  [ -f "$run/eval/$name-noise1e-4.json" ] ||
    "$bin" eval --run "$run" "${policy[@]}" "${noisy[@]}" ${SCORE_EXTRA:-} >/dev/null
  .venv/bin/python -m vacm_analysis screening-row "$run" "$name" --table "$table" --model "$model" \
    --seed "$seed" --setting "$label-budget$((steps / 1000))k-selected" --env-steps "$chosen" >/dev/null
  echo "$run: chose $name ($run/eval/selection.json)"
done
tail -n 2 "$table"
exit
}
