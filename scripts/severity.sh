#!/usr/bin/env bash
# Which member of a visual-change family costs a policy its score: each kept run's policy
# scored on every member of envserver.ablations alone (the rest at identity), on the
# family's held-out episodes, beside its base score, then tabulated and drawn
# (`python -m vacm_analysis severity`).
#   scripts/severity.sh results/older-8x32-70k/runs/sac-seed0 results/older-8x32-70k/runs/vacm-seed0
#   POLICY=last EPISODES=20 OUT=docs/experiments/NAME scripts/severity.sh RUN...
# Results: OUT/RUNNAME/MEMBER.{json,csv} (MEMBER as `python -m envserver.ablations` names
# it, e.g. env_dynamics-light-intensity), OUT/RUNNAME/base.json, and the figure OUT.png
# with OUT.csv and OUT.json beside it. The run folders are only read; a result already in
# OUT is kept, so a stopped pass goes on where it was. The control member ("none", every
# member at identity, which draws the base scene frame for frame) is scored on
# CONTROL_EPISODES (4), the others on EPISODES (20).
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
[ $# -ge 1 ] || { echo "usage: scripts/severity.sh RUN [RUN ...]" >&2; exit 2; }
bin=${VACM_BIN:-target/release/vacm}
policy=${POLICY:-best}
episodes=${EPISODES:-20}
out=${OUT:-runs/severity}
mapfile -t members < <(.venv/bin/python -m envserver.ablations)
results=()
for run in "$@"; do
  name=$(basename "$run")
  mkdir -p "$out/$name"
  if [ ! -f "$out/$name/base.json" ]; then
    "$bin" eval --run "$run" --policy "$policy" --scenarios base --episodes 1 \
      --out "$out/$name/base" >/dev/null
  fi
  results+=("$out/$name/base.json")
  for line in "${members[@]}"; do
    read -r member scenario option <<<"$line"
    results+=("$out/$name/$member.json")
    [ ! -f "$out/$name/$member.json" ] || continue
    n=$episodes
    [[ $member != *-none ]] || n=${CONTROL_EPISODES:-4}
    args=(--run "$run" --policy "$policy" --scenarios "$scenario" --episodes "$n"
      --out "$out/$name/$member")
    [ "$option" = - ] || args+=(--env-option "$option")
    start=$(date +%s)
    "$bin" eval "${args[@]}" >/dev/null
    echo "severity: $name $member ($n episodes, $(($(date +%s) - start)) s)"
  done
  rm -rf "$out/$name"/*.workers
done
.venv/bin/python -m vacm_analysis severity "${results[@]}" --out "$out.png"
