#!/usr/bin/env bash
# Does a run cut in two train like one that is not? One seed three times, side by side on
# this machine (each 1 worker x 4 envs, 1 torch thread): two uninterrupted runs, and one
# killed with SIGKILL once it passes KILL_AT env steps (between two checkpoints, as a crash
# comes) and then resumed with `vacm train --resume`, which rebuilds its stored replay.
# The learner is asynchronous, so the two uninterrupted runs differ too: compare the
# resumed run's distance from them with theirs from each other.
#   scripts/resume_evidence.sh                    # VACM seed 300, killed past 32.5k, to 70k
#   MODEL=sac SEED=301 KILL_AT=12500 STEPS=30000 scripts/resume_evidence.sh
#   VACM_BIN=/path/to/a-copy scripts/resume_evidence.sh   # a build copied aside
#   MODEL=sac STEPS=1600 KILL_AT=1000 CHECKPOINT_EVERY=400 scripts/resume_evidence.sh   # a smoke test
# Runs land in runs/resume-MODEL-seedSEED-{a,b,killed}; run it again and each unfinished run
# resumes (the killed one is not killed twice). Then it draws the three base-success curves
# (PNG, and CSV beside it) into runs/resume-MODEL-seedSEED.png.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
source scripts/env.sh
model=${MODEL:-vacm}
seed=${SEED:-300}
steps=${STEPS:-70000}
kill_at=${KILL_AT:-32500}
bin=${VACM_BIN:-target/release/vacm}
base=runs/resume-$model-seed$seed
mkdir -p runs

train() { # RUN: start it, or resume it when it has a checkpoint
  local run=$1
  if [ -f "$run/checkpoint/state.json" ]; then
    "$bin" train --resume "$run" --no-progress >>"$run.log" 2>&1
  else
    "$bin" train --model "$model" --seed "$seed" --steps "$steps" --workers 1 --envs-per-worker 4 \
      --out "$run" --env-option action_mode=paper --set run.torch_threads=1 \
      --set run.eval_every=5000 --set run.eval_episodes=4 --set run.checkpoint_every="${CHECKPOINT_EVERY:-5000}" \
      --no-progress >"$run.log" 2>&1
  fi
}

latest_steps() { # the env steps of RUN's last episode record
  python3 -c '
import json, sys
steps = 0
for line in open(sys.argv[1]):
    if "\"kind\":\"episode\"" in line:
        try:
            steps = json.loads(line)["env_steps"]
        except ValueError:
            pass  # a line being written
print(steps)' "$1/metrics.jsonl" 2>/dev/null || echo 0
}

cut_and_resume() {
  local run=$base-killed
  if [ ! -f "$run/killed_at" ]; then
    train "$run" &
    local pid=$!
    until [ "$(latest_steps "$run")" -ge "$kill_at" ] || ! kill -0 "$pid" 2>/dev/null; do sleep 5; done
    # The learner's own process (the shell's child), not the shell that waits on it.
    pkill -KILL -P "$pid" -f "vacm train" || true
    kill -KILL "$pid" 2>/dev/null || true
    wait "$pid" 2>/dev/null || true
    latest_steps "$run" >"$run/killed_at"
    echo "resume_evidence: $run killed at $(cat "$run/killed_at") env steps" >&2
  fi
  train "$run"
}

train "$base-a" &
a=$!
train "$base-b" &
b=$!
cut_and_resume &
killed=$!
trap 'kill -INT "$a" "$b" "$killed" 2>/dev/null; wait' INT TERM
wait "$a" "$b" "$killed"
.venv/bin/python -m vacm_analysis curves "$base-a" "$base-b" "$base-killed" --out "$base.png"
