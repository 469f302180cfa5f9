#!/usr/bin/env bash
# The reduced Table I reproduction as this repository runs it on a 2-core machine: the four
# models, 120k env steps each (the budget adopted in docs/experiments.md, "the 120k budget
# adopted"), two runs at a time (1 local worker x 4 envs and 1 torch thread
# each), in-run evaluation every 5k env steps (4 base episodes; base resets are
# deterministic, so 4 say what 16 would), then `vacm eval` of last/ (the final policy, what
# Table I scores) and best/ on 20 held-out episodes per scenario, and of last/ on 16 noisy
# base episodes. Each run is evaluated and kept in results/runs/ as soon as it is trained, so
# the reproduction accumulates across machines: commit results/ and go on elsewhere.
#   scripts/reproduce.sh            # seeds 0-4 (what is not kept yet), the protocol's first half
#   scripts/reproduce.sh 5-9        # its second half, same settings
# Any further arguments go to `vacm reproduce` (e.g. --models sac,vacm). The number format is
# the config's "auto" (bfloat16 on AMX CPUs, float32 elsewhere): Table I says under it which
# its runs used.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
scripts/setup.sh
seeds=0-4
if [[ $# -gt 0 && $1 != -* ]]; then
  seeds=$1
  shift
fi
exec target/release/vacm reproduce --seeds "$seeds" --steps 120000 --parallel 2 \
  --train-arg=--workers=1 --train-arg=--envs-per-worker=4 \
  --train-arg=--env-option=action_mode=paper \
  --train-arg=--set --train-arg=run.eval_every=5000 \
  --train-arg=--set --train-arg=run.eval_episodes=4 \
  --train-arg=--set --train-arg=run.checkpoint_every=5000 \
  "$@"
