#!/usr/bin/env bash
# The main job: set-up, then a default VACM training on local env workers (no Docker), in
# the paper's 6-D action mode (per finger: abduction and flexion).
#   scripts/main.sh                 # trains into runs/main, resuming it if it exists
#   scripts/main.sh --steps 50000   # any `vacm train` flag
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
scripts/setup.sh
run=runs/main
if [ -f "$run/checkpoint/state.json" ]; then
  exec target/release/vacm train --resume "$run" "$@"
fi
# The mode is the env's default; named so the run's config.toml says it.
exec target/release/vacm train --model vacm --out "$run" --env-option action_mode=paper "$@"
