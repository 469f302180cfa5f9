#!/usr/bin/env bash
# Runs every check: set-up (quick when nothing changed), lint, the test suites, and the
# images (docker/build-images.sh, built beside them) with the compose test against the
# real containers.
# VACM_TEST_DOCKER=0 leaves out the last two, on a machine without a Docker Engine; CI
# runs everything.
set -euo pipefail
# Each stage's wall time, printed as a summary at the end (and on failure): CI's budget is
# 45 minutes, and these say where it goes.
timings=()
stage_started=$SECONDS
stage_name=setup
end_stage() { timings+=("$(printf '%5d s  %s' $((SECONDS - stage_started)) "$stage_name")"); }
stage() {
  end_stage
  stage_name=$1
  stage_started=$SECONDS
  echo "== $1"
}
summary() {
  # A failed stage leaves no build running behind it.
  local running
  running=$(jobs -pr)
  [ -z "$running" ] || kill $running 2>/dev/null || true
  end_stage
  echo "== stage times (total $SECONDS s)"
  printf '%s\n' "${timings[@]}"
}
trap summary EXIT
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
scripts/setup.sh
# shellcheck source=scripts/env.sh
source scripts/env.sh
py=.venv/bin/python
python_code=(envserver analysis scripts tests/compose)
stage "ruff check"; $py -m ruff check "${python_code[@]}"
stage "ruff format --check"; $py -m ruff format --check "${python_code[@]}"
stage "proto stubs"; $py scripts/protogen.py --check
stage "cargo fmt --check"; cargo fmt --all --check
stage "learner layers"; $py scripts/check_layers.py --self-test && $py scripts/check_layers.py learner/src
# The images build waits mostly on the network and on dpkg, so it runs beside the checks
# and suites below (its log in $images_log); the compose test waits for it at the end.
docker_tests=${VACM_TEST_DOCKER:-1}
images_log=$(mktemp)
images_pid=
if [ "$docker_tests" = 1 ]; then
  docker info >/dev/null 2>&1 ||
    { echo "test: the Docker Engine does not answer; VACM_TEST_DOCKER=0 leaves its tests out" >&2; exit 1; }
  echo "== images: building beside the next stages (docker/build-images.sh)"
  docker/build-images.sh >"$images_log" 2>&1 &
  images_pid=$!
fi
stage "cargo clippy"; cargo clippy --release --locked --all-targets --quiet -- -D warnings
# The test build (both cores at first, one at the link) runs beside the Python suites,
# which spread over two processes.
stage "pytest, beside the test build"
build_log=$(mktemp)
cargo test --release --locked --no-run >"$build_log" 2>&1 &
build_pid=$!
$py -m pytest envserver/tests analysis/tests -q -n 2
wait "$build_pid" || { cat "$build_log" >&2; echo "test: cargo test --no-run failed" >&2; exit 1; }
# The unit tests in one process each binary (a process of its own per test, as nextest
# runs them, spends ~1 s each loading libtorch). Then the integration tests, two at a
# time: each trains against its own worker processes. cargo-nextest, where the machine has
# it, runs them and prints each one's time (the learner has no doc tests for it to miss).
stage "cargo test (unit)"; cargo test --release --locked --lib --bins -- --test-threads=2
if cargo nextest --version >/dev/null 2>&1; then
  stage "cargo nextest (integration)"
  cargo nextest run --release --locked --test integration --test-threads 2 --no-fail-fast
else
  stage "cargo test (integration)"; cargo test --release --locked --test integration -- --test-threads=2
fi
if [ "$docker_tests" = 1 ]; then
  stage "images (the rest of the build)"
  wait "$images_pid" || { cat "$images_log" >&2; echo "test: docker/build-images.sh failed" >&2; exit 1; }
  grep '^build-images: .*: [0-9]* s$' "$images_log" || true
  stage "compose"; $py -m pytest tests/compose -q
else
  echo "== images and compose: left out (VACM_TEST_DOCKER=0)"
fi
