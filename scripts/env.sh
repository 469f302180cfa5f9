# Sourced by the scripts: the build environment of the Rust learner.
# tch finds libtorch through the .venv's torch==2.13.0 (LIBTORCH_USE_PYTORCH); the binary
# gets an rpath to it (learner/build.rs), so running it needs none of this.
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
export LIBTORCH_USE_PYTORCH=1
# first_on VAR DIR: DIR at the front of the colon-separated VAR, and nowhere else in it, so
# that sourcing this twice (a script that sources it calls another that does), or from two
# trees, leaves one entry each and this tree's first.
first_on() {
  local rest=":${!1:-}:"
  while [[ $rest == *":$2:"* ]]; do rest=${rest//":$2:"/:}; done
  rest=${rest#:}
  rest=${rest%:}
  export "$1=$2${rest:+:$rest}"
}
first_on PATH "$root/.venv/bin"
export VACM_PYTHON="$root/.venv/bin/python"
# This tree's env server and analysis package before the editable installs': a tree set
# aside for long runs (scripts/aside.sh) then serves and scores with its own copies (the
# screening table's rows are written by the analysis package), which no edit here can change.
first_on PYTHONPATH "$root/analysis"
first_on PYTHONPATH "$root/envserver"
