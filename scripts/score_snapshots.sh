#!/usr/bin/env bash
# A run's online policy beside its running average (`sac.policy_average`) at every kept
# checkpoint (`run.keep_checkpoints`): each snapshot scored on one deterministic base
# episode, online and averaged (`vacm eval --snapshot N [--averaged]`), and, for snapshots
# from NOISY_AFTER env steps on (unset: none), as the mean of NOISY_EPISODES (16) base
# episodes at action noise 1e-4; then drawn and summarised (`python -m vacm_analysis snapshot-scores`).
#   scripts/score_snapshots.sh runs/evidence-sac-seed100-base runs/evidence-sac-seed101-base
#   OUT=docs/experiments/NAME AFTER=40000 NOISY_AFTER=40000 scripts/score_snapshots.sh RUN...
#   SCORE_EXTRA="--env-option valve_start=fixed" scripts/score_snapshots.sh RUN   # a run that
#     trained from random starts, scored from the task's own (SCORE_EXTRA goes to every eval)
# Results: OUT/RUNNAME-snapshot-N[-averaged][-noise1e-4].{json,csv} and the figure OUT.png
# with OUT.csv and OUT.json beside it. The run folders are only read. A run without an
# average is scored online only. Results already in OUT are kept, so a second call scores
# only the snapshots added since.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/run_helpers.sh
source scripts/env.sh
[ $# -ge 1 ] || { echo "usage: scripts/score_snapshots.sh RUN [RUN ...]" >&2; exit 2; }
bin=${VACM_BIN:-target/release/vacm}
out=${OUT:-runs/snapshot-scores}
noisy_after=${NOISY_AFTER:-1000000000}
mkdir -p "$out"
results=()
for run in "$@"; do
  name=$(basename "$run")
  weights=("")
  if keeps_policy_average "$run"; then
    weights+=("--averaged")
  fi
  snapshots=$(ls "$run/snapshots" | sort -n)
  total=$(echo "$snapshots" | wc -w)
  done_=0
  for snapshot in $snapshots; do
    for averaged in "${weights[@]}"; do
      label=$name-snapshot-$snapshot${averaged:+-averaged}
      if [ ! -f "$out/$label.json" ]; then
        # shellcheck disable=SC2086
        "$bin" eval --run "$run" --snapshot "$snapshot" $averaged --scenarios base --episodes 1 \
          ${SCORE_EXTRA:-} --out "$out/$label" >/dev/null
      fi
      results+=("$out/$label.json")
      if [ "$snapshot" -ge "$noisy_after" ]; then
        if [ ! -f "$out/$label-noise1e-4.json" ]; then
          # shellcheck disable=SC2086
          "$bin" eval --run "$run" --snapshot "$snapshot" $averaged --scenarios base \
            --episodes "${NOISY_EPISODES:-16}" --action-noise 1e-4 ${SCORE_EXTRA:-} \
            --out "$out/$label-noise1e-4" >/dev/null
        fi
        results+=("$out/$label-noise1e-4.json")
      fi
    done
    done_=$((done_ + 1))
    echo "score-snapshots: $name $done_/$total (env steps $snapshot)"
  done
  rm -rf "$out"/"$name"-snapshot-*.workers
done
.venv/bin/python -m vacm_analysis snapshot-scores "${results[@]}" --out "$out.png" --after "${AFTER:-0}"
