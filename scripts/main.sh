#!/usr/bin/env bash
# The main job. Until the learner lands (issue 4) it renders the environment preview
# (the paper's fig. 5) to runs/preview.png.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
scripts/setup.sh
.venv/bin/python -m envserver.preview --out runs/preview.png "$@"
