#!/usr/bin/env bash
# Today's defaults run past the screening budget, to B env steps, with every checkpoint
# kept: one run a seed, side by side (each 1 worker x 4 envs, 1 torch thread). Each run
# then gives two scores of the final-policy kind: its snapshot at the screening budget
# (SCREEN, 70k), scored as a SCREEN-step run's final policy (`vacm eval --snapshot`), and
# its final policy at B (`vacm eval --policy last`), both one deterministic base episode.
# Nothing in training reads the budget, so the two are one run's two budgets. Appends a
# row for each to docs/experiments/screening.csv (or $TABLE): setting `base` at SCREEN,
# `budgetBk` at B; a run stopped short of B (its wall-time limit) gets no B row. A lever
# gets its own LABEL (LABEL=pink EXTRA="--set sac.noise_color=1"): its runs land in
# runs/evidence-MODEL-seedSEED-LABEL and its rows are `LABEL` and `LABEL-budgetBk`. A lever
# that changes only training's env (LABEL=randstart EXTRA="--env-option valve_start=random")
# is still scored on the task's own env: SCORE_EXTRA (SCORE_EXTRA="--env-option
# valve_start=fixed") goes to every `vacm eval`, whose options win over the run's. A run with
# `sac.policy_average` (EXTRA="--set sac.policy_average=0.0005") adds its average's scores
# at both budgets (`base-averaged`, `budgetBk-averaged`). Every policy is also scored as the
# mean of NOISY_EPISODES (16) base episodes under `--action-noise 1e-4` (rows `...-noise1e-4`):
# one deterministic episode of a learned policy moves by up to 0.09 under a noise that small
# (docs/experiments.md, "one episode's score"), so the bars are judged on the mean.
#   scripts/budget.sh 100 101                   # B = 120k, SCREEN = 70k
#   STEPS=150000 LIMIT=36000 scripts/budget.sh 102
#   SCORE_ONLY=1 scripts/budget.sh 104 105      # score runs that already ended
#   VACM_BIN=/path/to/a-copy scripts/budget.sh ...   # a build copied aside
#   scripts/aside.sh /work/x && cd /work/x && scripts/budget.sh 104   # stricter: the whole
#                                               # tree aside, so edits here cannot reach it
#   TABLE=docs/experiments/confirmation.csv scripts/budget.sh 200 201   # the confirmation
# MODEL (default sac) picks the model (MODEL=vacm for the confirmation's VACM runs). Every
# run is trained in float32 (`run.precision=float32`), whatever the CPU, so that runs on
# AMX machines and on the others compare; `vacm train`'s own default is `auto`.
# Runs land in runs/evidence-MODEL-seedSEED-LABEL (as scripts/evidence.sh names them; a
# LABEL must not be one of scripts/screen.sh's suffixes, whose folders those are too); a run
# stopped early resumes from its checkpoint when run again, and scoring it again appends
# its rows again, the same run (budget-rules counts a seed's last run, confirmation its
# first).
set -euo pipefail
# Parsed whole before it runs (the braces): a run takes hours, and an edit to this file
# meanwhile must not change what the running copy reads next.
{
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
source scripts/run_helpers.sh
[ $# -ge 1 ] || { echo "usage: scripts/budget.sh SEED [SEED ...]" >&2; exit 2; }
model=${MODEL:-sac}
steps=${STEPS:-120000}
screen=${SCREEN:-70000}
bin=${VACM_BIN:-target/release/vacm}
label=${LABEL:-base}
[[ $label =~ ^[a-z0-9]+$ ]] || { echo "LABEL must be lower-case letters and digits: $label" >&2; exit 2; }
# screen.sh's defaults run and the final-policy settings have these names.
if [ "$label" = defaults ] || [[ $label =~ ^budget[0-9]+k$ ]]; then
  echo "LABEL $label is taken (screen.sh's runs, or a budget's setting)" >&2
  exit 2
fi
if [ -z "${SCORE_ONLY:-}" ]; then
  runs=()
  for seed in "$@"; do runs+=("$model:$seed"); done
  VACM_BIN=$bin STEPS=$steps RUNS="${runs[*]}" SUFFIX=-$label \
    EXTRA="--set run.precision=float32 ${EXTRA:-}" scripts/evidence.sh "${LIMIT:-36000}"
fi
table=${TABLE:-docs/experiments/screening.csv}
# SETTING ENV_STEPS EVAL_NAME: one scored policy's two rows (its episode, its noisy mean),
# for the run and seed of the loop below.
row() {
  .venv/bin/python -m vacm_analysis screening-row "$run" "$3" --table "$table" \
    --model "$model" --seed "$seed" --setting "$1" --env-steps "$2" >/dev/null
}
for seed in "$@"; do
  run=$(evidence_run "$model" "$seed" "-$label")
  snapshot=$(first_snapshot_at "$run" "$screen")
  [ -n "$snapshot" ] || { echo "$run: no snapshot at or past $screen env steps" >&2; exit 1; }
  noisy=(--action-noise 1e-4 --episodes "${NOISY_EPISODES:-16}")
  policies=("--snapshot $snapshot" "--policy last")
  # A run with sac.policy_average also scores its average at both budgets.
  if keeps_policy_average "$run"; then
    policies+=("--snapshot $snapshot --averaged" "--averaged")
  fi
  for policy in "${policies[@]}"; do
    # shellcheck disable=SC2086
    "$bin" eval --run "$run" $policy --scenarios base --episodes 1 ${SCORE_EXTRA:-} >/dev/null
    # shellcheck disable=SC2086
    "$bin" eval --run "$run" $policy --scenarios base "${noisy[@]}" ${SCORE_EXTRA:-} >/dev/null
  done
  row "$label" "$snapshot" "snapshot-$snapshot"
  if keeps_policy_average "$run"; then
    row "$label-averaged" "$snapshot" "snapshot-$snapshot-averaged"
  fi
  reached=$(run_env_steps "$run")
  if [ "$reached" -ge "$steps" ]; then
    final=budget$((steps / 1000))k
    [ "$label" = base ] || final=$label-$final
    row "$final" "$reached" last
    if keeps_policy_average "$run"; then
      row "$final-averaged" "$reached" averaged
    fi
  else
    echo "$run: stopped at $reached env steps, short of $steps: no budget row" >&2
  fi
done
tail -n 4 "$table"
exit
}
