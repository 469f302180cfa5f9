# Sourced by the scripts that read run folders.

# Whether RUN (a run folder) keeps a running average of its policy (`sac.policy_average`
# above 0 in its config.toml), so that `vacm eval --averaged` can score it.
keeps_policy_average() {
  python3 -c 'import sys, tomllib; sys.exit(tomllib.load(open(sys.argv[1], "rb"))["sac"].get("policy_average", 0) <= 0)' "$1/config.toml"
}
