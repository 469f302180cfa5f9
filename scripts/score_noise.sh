#!/usr/bin/env bash
# How far a run's one-episode deterministic base score moves under an action noise far
# below any effect on the task: each run's policy scored once without noise (its score)
# and on EPISODES episodes with each noise in SIGMAS (`vacm eval --action-noise`, squashed
# action units; each episode its own draws), then tabulated and drawn
# (`python -m vacm_analysis score-noise`).
#   scripts/score_noise.sh results/older-8x32-70k/runs/*            # POLICY=best, SIGMAS="1e-4 1e-3"
#   POLICY=last EPISODES=32 OUT=docs/experiments/NAME scripts/score_noise.sh runs/a runs/b
# Results: OUT/RUNNAME-noise0.{json,csv}, OUT/RUNNAME-noiseSIGMA.{json,csv} and the figure
# OUT.png with OUT.csv and OUT.json beside it. The run folders are only read.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
[ $# -ge 1 ] || { echo "usage: scripts/score_noise.sh RUN [RUN ...]" >&2; exit 2; }
bin=${VACM_BIN:-target/release/vacm}
policy=${POLICY:-best}
episodes=${EPISODES:-16}
out=${OUT:-runs/score-noise}
for sigma in ${SIGMAS:-1e-4 1e-3}; do
  # A dot would end the file's stem (vacm eval writes OUT.json, OUT.csv).
  [[ $sigma != *.* ]] || { echo "score-noise: write SIGMA without a dot (1e-4, 25e-5): $sigma" >&2; exit 2; }
done
mkdir -p "$out"
results=()
for run in "$@"; do
  name=$(basename "$run")
  echo "score-noise: $run"
  "$bin" eval --run "$run" --policy "$policy" --scenarios base --episodes 1 \
    --out "$out/$name-noise0" >/dev/null
  results+=("$out/$name-noise0.json")
  for sigma in ${SIGMAS:-1e-4 1e-3}; do
    "$bin" eval --run "$run" --policy "$policy" --scenarios base --episodes "$episodes" \
      --action-noise "$sigma" --out "$out/$name-noise$sigma" >/dev/null
    results+=("$out/$name-noise$sigma.json")
  done
  rm -rf "$out"/"$name"-noise*.workers
done
.venv/bin/python -m vacm_analysis score-noise "${results[@]}" --out "$out.png"
