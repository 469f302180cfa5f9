#!/usr/bin/env bash
# One paired screening seed: today's defaults and the same seed with one lever, side by
# side on this machine (each 1 worker x 4 envs, 1 torch thread, so a noisy machine slows
# both alike), each stopped by its budget (STEPS, default 120k) or by a 10-hour wall-time
# limit, and scored on its final policy (`vacm eval --policy last`): one deterministic base
# episode, and the judged score, the mean of NOISY_EPISODES (16) base episodes at
# `--action-noise 1e-4`. Appends both rows per run (settings SETTING and
# SETTING-noise1e-4, SETTING `base` for the defaults and the suffix without its dash for
# the lever, at the env steps the run reached) to docs/experiments/screening.csv (or
# $TABLE; the rule and its seeds: docs/experiments.md). Its `base` rows are final
# policies at STEPS, where budget.sh's `base` rows are 70k snapshots; budget-rules counts
# only runs that also have `budgetBk` rows, so no rule of its reads these.
#   scripts/screen.sh 102 "sac.alpha_floor=0.05" -af05   # model sac, 120k env steps (the budget)
#   MODEL=vacm STEPS=70000 scripts/screen.sh 200 "sac.reset_every=20000" -reset20k
#   VACM_BIN=/path/to/a-copy scripts/screen.sh ...   # a build copied aside (a rebuild
#                                                    # cannot change a running screen)
# Runs land in runs/evidence-MODEL-seedSEED-defaults and runs/evidence-MODEL-seedSEED-SUFFIX
# (as scripts/evidence.sh names them; not -base, which scripts/budget.sh's runs of other
# settings use); a run that stopped early resumes from its checkpoint.
set -euo pipefail
# Parsed whole before it runs (the braces): a run takes hours, and an edit to this file
# meanwhile must not change what the running copy reads next.
{
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
source scripts/run_helpers.sh
seed=${1:?usage: scripts/screen.sh SEED LEVER [SUFFIX]}
lever=${2:?the lever, as one --set KEY=VALUE}
suffix=${3:--${lever//[^a-z0-9]/}}
model=${MODEL:-sac}
steps=${STEPS:-120000}
bin=${VACM_BIN:-target/release/vacm}
export VACM_BIN=$bin STEPS=$steps
# Both runs at once: evidence.sh runs every MODEL:SEED of RUNS side by side, one
# SUFFIX each, so start the two invocations together.
RUNS="$model:$seed" SUFFIX=-defaults scripts/evidence.sh 36000 &
defaults=$!
RUNS="$model:$seed" SUFFIX="$suffix" EXTRA="--set $lever" scripts/evidence.sh 36000 &
with_lever=$!
# TERM, not INT: a background job of a non-interactive shell ignores SIGINT (evidence.sh
# turns TERM into its runs' SIGINT).
wait_named TERM defaults="$defaults" "${suffix#-}=$with_lever"
table=${TABLE:-docs/experiments/screening.csv}
for setting in defaults "${suffix#-}"; do
  run=$(evidence_run "$model" "$seed" "-$setting")
  "$bin" eval --run "$run" --policy last --scenarios base --episodes 1 >/dev/null
  "$bin" eval --run "$run" --policy last --scenarios base --action-noise 1e-4 \
    --episodes "${NOISY_EPISODES:-16}" >/dev/null
  # The table's name for today's defaults is "base", whatever the folder is called.
  label=$setting
  [ "$label" != defaults ] || label=base
  .venv/bin/python -m vacm_analysis screening-row "$run" last --table "$table" --model "$model" \
    --seed "$seed" --setting "$label" >/dev/null
done
tail -n 4 "$table"
exit
}
