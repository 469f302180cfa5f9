#!/usr/bin/env bash
# Learning evidence: SAC and VACM on vacm/ValveScrew-v0 (base), trained side by
# side on this machine (each run: 1 local worker x 4 envs, 1 torch thread, so the two share
# the 2 cores without oversubscribing them), each ending after a wall-time limit with a
# final deterministic evaluation. Resumable: run it again and each run continues from its
# last checkpoint (the wall-time limit counts per invocation).
#   scripts/evidence.sh [SECONDS]      # default 7000 s: inside a 2-hour budget
#   RUNS="vacm:0 vacm:1" scripts/evidence.sh   # which MODEL:SEED runs (default "sac:0 vacm:0")
#   SUFFIX=-target EXTRA="--set sac.target_representation=true" RUNS=vacm:0 scripts/evidence.sh
#                                      # a variant: options appended to a new run's flags
#   ACTION_MODE=robel SUFFIX=-robel scripts/evidence.sh   # ROBEL's 9-D action (default: paper)
#   STEPS=70000 scripts/evidence.sh    # a new run's budget in env steps (default 120000)
#   VACM_BIN=/tmp/vacm-old scripts/evidence.sh   # another build of the learner (a copy made
#                                      # before a rebuild, so a build can't change a run)
# Runs land in runs/evidence-MODEL[-seedN]SUFFIX (seed 0 has no -seedN); each keeps its best
# evaluated policy in best/ beside the checkpoint.
# On the base scene reset is deterministic, so a deterministic evaluation plays one
# episode: 4 (one batch of the K envs) say all that 16 would.
# Then: .venv/bin/python -m vacm_analysis curves runs/evidence-sac runs/evidence-vacm --out X.png
set -euo pipefail
# Parsed whole before it runs (the braces): a run takes hours, and an edit to this file
# meanwhile must not change what the running copy reads next.
{
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
source scripts/run_helpers.sh
limit=${1:-7000}
mkdir -p runs
named=()
for spec in ${RUNS:-sac:0 vacm:0}; do
  model=${spec%%:*}
  seed=${spec#*:}
  run=$(evidence_run "$model" "$seed" "${SUFFIX:-}")
  common=(--set run.wall_time_limit_s="$limit")
  if [ -f "$run/checkpoint/state.json" ]; then
    args=(train --resume "$run" "${common[@]}")
  else
    args=(train --model "$model" --seed "$seed" --steps "${STEPS:-120000}" --workers 1 --envs-per-worker 4
      --out "$run" --env-option action_mode="${ACTION_MODE:-paper}"
      --set run.torch_threads=1 --set run.eval_every=5000 --set run.eval_episodes=4
      --set run.checkpoint_every=5000 --set run.keep_checkpoints=true ${EXTRA:-} "${common[@]}")
  fi
  ${VACM_BIN:-target/release/vacm} "${args[@]}" >"$run.log" 2>&1 &
  named+=("$run=$!")
done
wait_named INT "${named[@]}"
exit
}
