# Sourced by the scripts that read run folders.

# Whether RUN (a run folder) keeps a running average of its policy (`sac.policy_average`
# above 0 in its config.toml), so that `vacm eval --averaged` can score it.
keeps_policy_average() {
  python3 -c 'import sys, tomllib; sys.exit(tomllib.load(open(sys.argv[1], "rb"))["sac"].get("policy_average", 0) <= 0)' "$1/config.toml"
}

# The env steps RUN (a run folder) ended at, from its summary.json (written when it stops).
run_env_steps() {
  python3 -c 'import json, sys; print(json.load(open(sys.argv[1]))["env_steps"])' "$1/summary.json"
}

# Waits for every background run named by NAME=PID (arguments after SIGNAL) and reports
# each that failed by its name on stderr. A bare `wait PID...` returns only the last PID's
# status, so a run that crashed beside one that finished would pass unseen. An INT or TERM
# meanwhile is passed on to every run as SIGNAL (each run checkpoints and exits 0 on it)
# and waited out. Returns 130 if interrupted (so that a caller under `set -e`, budget.sh,
# does not go on to score runs stopped short), else 1 if any run failed, else 0.
wait_named() {
  local signal=$1 failed=0 interrupted=0 spec name pid status pids=()
  shift
  for spec in "$@"; do pids+=("${spec##*=}"); done
  # shellcheck disable=SC2064  # the PIDs are fixed now
  trap "interrupted=1; kill -$signal ${pids[*]} 2>/dev/null" INT TERM
  for spec in "$@"; do
    name=${spec%=*}
    pid=${spec##*=}
    while :; do
      status=0
      wait "$pid" || status=$?
      # The signal ends `wait` early while the run winds down: wait again until it has gone.
      kill -0 "$pid" 2>/dev/null || break
    done
    if [ "$status" -ne 0 ]; then
      echo "$name: exited with status $status" >&2
      failed=1
    fi
  done
  trap - INT TERM
  [ "$interrupted" = 0 ] || return 130
  return "$failed"
}

# The folder scripts/evidence.sh trains MODEL's run of SEED into, with SUFFIX (e.g.
# `-anneal`) after it: runs/evidence-MODEL-seedSEED-anneal (seed 0 has no -seedN).
evidence_run() {
  local run=runs/evidence-$1
  [ "$2" = 0 ] || run+="-seed$2"
  echo "$run${3:-}"
}

# The first kept checkpoint copy of RUN at or past STEPS env steps (checkpoints land a few
# env steps past their multiple: one batch of the worker's envs); empty if none.
first_snapshot_at() {
  ls "$1/snapshots" | sort -n | awk -v s="$2" '$1 >= s { print; exit }'
}
