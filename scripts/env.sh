# Sourced by the scripts: the build environment of the Rust learner.
# tch finds libtorch through the .venv's torch==2.13.0 (LIBTORCH_USE_PYTORCH); the binary
# gets an rpath to it (learner/build.rs), so running it needs none of this.
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export LIBTORCH_USE_PYTORCH=1
export PATH="$root/.venv/bin:$PATH"
export VACM_PYTHON="$root/.venv/bin/python"
# This tree's env server before the editable install's: a tree set aside for long runs
# (scripts/aside.sh) then serves its own copy, which no edit here can change.
export PYTHONPATH="$root/envserver${PYTHONPATH:+:$PYTHONPATH}"
