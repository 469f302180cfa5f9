#!/usr/bin/env bash
# The reduced Table I reproduction as this repository runs it on a 2-core machine: the four
# models, 70k env steps each, two runs at a time (1 local worker x 4 envs and 1 torch thread
# each), in-run evaluation every 5k env steps (4 base episodes; base resets are
# deterministic, so 4 say what 16 would), then `vacm eval` of best/ on 20 held-out episodes
# per scenario. Each run is evaluated and kept in results/runs/ as soon as it is trained, so
# the reproduction accumulates across machines: commit results/ and go on elsewhere.
#   scripts/reproduce.sh            # seeds 0-2 (what is not kept yet)
#   scripts/reproduce.sh 3-9        # more seeds, same settings
# Any further arguments go to `vacm reproduce` (e.g. --models sac,vacm). The number format is
# the config's "auto" (bfloat16 on AMX CPUs, float32 elsewhere): Table I says under it which
# its runs used.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
scripts/setup.sh
seeds=0-2
if [[ $# -gt 0 && $1 != -* ]]; then
  seeds=$1
  shift
fi
exec target/release/vacm reproduce --seeds "$seeds" --steps 70000 --parallel 2 \
  --train-arg=--workers=1 --train-arg=--envs-per-worker=4 \
  --train-arg=--env-option=action_mode=paper \
  --train-arg=--set --train-arg=run.eval_every=5000 \
  --train-arg=--set --train-arg=run.eval_episodes=4 \
  --train-arg=--set --train-arg=run.checkpoint_every=5000 \
  "$@"
