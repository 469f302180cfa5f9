#!/usr/bin/env bash
# Runs every check: set-up (quick when nothing changed), lint, then the test suites.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
scripts/setup.sh
py=.venv/bin/python
echo "== ruff check"; $py -m ruff check envserver
echo "== ruff format --check"; $py -m ruff format --check envserver
echo "== proto stubs"; $py -m envserver.protogen --check
echo "== pytest"; $py -m pytest envserver/tests -q "$@"
