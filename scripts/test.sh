#!/usr/bin/env bash
# Runs every check: set-up (quick when nothing changed), lint, then the test suites.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
scripts/setup.sh
# shellcheck source=scripts/env.sh
source scripts/env.sh
py=.venv/bin/python
python_code=(envserver analysis scripts)
echo "== ruff check"; $py -m ruff check "${python_code[@]}"
echo "== ruff format --check"; $py -m ruff format --check "${python_code[@]}"
echo "== proto stubs"; $py scripts/protogen.py --check
echo "== cargo fmt --check"; cargo fmt --all --check
echo "== cargo clippy"; cargo clippy --release --locked --all-targets --quiet -- -D warnings
echo "== pytest"; $py -m pytest envserver/tests analysis/tests -q
# Two at a time: each integration test trains against its own worker processes.
echo "== cargo test"; cargo test --release --locked -- --test-threads=2
