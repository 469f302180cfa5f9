# Sourced by the scripts that read run folders.

# Whether RUN (a run folder) keeps a running average of its policy (`sac.policy_average`
# above 0 in its config.toml), so that `vacm eval --averaged` can score it.
keeps_policy_average() {
  python3 -c 'import sys, tomllib; sys.exit(tomllib.load(open(sys.argv[1], "rb"))["sac"].get("policy_average", 0) <= 0)' "$1/config.toml"
}

# Waits for every background run named by NAME=PID (each argument) and reports each that
# failed by its name on stderr; returns 1 after all have ended if any failed. A bare
# `wait PID...` returns only the last PID's status, so a run that crashed beside one that
# finished would pass unseen. The callers' traps must not `wait` themselves: a run reaped
# there is no longer this shell's child to report.
wait_named() {
  local failed=0 spec name pid status
  for spec in "$@"; do
    name=${spec%=*}
    pid=${spec##*=}
    while :; do
      status=0
      wait "$pid" || status=$?
      # A signal to this shell (its trap passes it on) ends `wait` early while the run
      # winds down: wait again until the run has gone.
      kill -0 "$pid" 2>/dev/null || break
    done
    if [ "$status" -ne 0 ]; then
      echo "$name: exited with status $status" >&2
      failed=1
    fi
  done
  return "$failed"
}
