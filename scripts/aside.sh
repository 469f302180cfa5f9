#!/usr/bin/env bash
# A copy of the committed tree set aside for long runs: HEAD's files, this checkout's
# built learner and links to its .venv (and .venv-dmc), in DIR. Run the experiment scripts
# from there (cd DIR && scripts/budget.sh ...; also select_policy.sh, screen.sh,
# evidence.sh, dmc_check.sh; not setup.sh or what calls it, main.sh and reproduce.sh, which
# would build the learner again in DIR) and no edit or rebuild here can reach them: bash
# reads a script as it runs it, a rebuild replaces target/release/vacm, and the env workers
# and the row writer import the env server and the analysis package that scripts/env.sh
# puts first on PYTHONPATH, DIR's (the .venv's editable installs would otherwise give them
# this checkout's). The venvs themselves are shared: run scripts/setup_dmc.sh here before
# dmc_check.sh there. Runs land in DIR/runs, rows in DIR/docs/experiments/; copy the rows back when the
# runs end.
#   scripts/aside.sh /work/x          # refuses a DIR that exists (it may hold runs)
set -euo pipefail
dir=${1:?usage: scripts/aside.sh DIR}
[ ! -e "$dir" ] || { echo "aside: $dir exists (it may hold runs); choose another" >&2; exit 1; }
dir=$(realpath -m "$dir")
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
bin=target/release/vacm
[ -x "$bin" ] || { echo "aside: $bin is not built (scripts/setup.sh builds it)" >&2; exit 1; }
# The binary records the version it was built from (learner/build.rs: git describe), and
# a run records the binary's: it must be a clean build of what is copied.
head=$(git describe --always --tags)
built=$("$bin" --version)
case "$built" in
  *"($head)") ;;
  *) echo "aside: $bin says '$built', not a clean build of HEAD ($head): commit, rebuild, then set aside" >&2
     exit 1 ;;
esac
mkdir -p "$dir/target/release"
# A copy that failed half way would hold the name and refuse the next try.
trap '[ -n "${complete:-}" ] || rm -rf "$dir"' EXIT
git archive HEAD | tar -x -C "$dir"
cp "$bin" "$dir/$bin"
ln -s "$root/.venv" "$dir/.venv"
[ ! -d .venv-dmc ] || ln -s "$root/.venv-dmc" "$dir/.venv-dmc"
complete=1
echo "aside: $dir holds $head ($built); run from there, e.g. cd $dir && scripts/budget.sh SEED"
