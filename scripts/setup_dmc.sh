#!/usr/bin/env bash
# Optional: a second Python environment, .venv-dmc/, that serves DeepMind Control Suite
# tasks from pixels (dm-control through shimmy). dm-control 1.0.50 runs on mujoco 3.17.0
# and the valve env pins mujoco 4.0.1 (envserver/requirements.lock), so the two never share
# a venv: the learner starts DMC workers with VACM_PYTHON pointing here.
#   scripts/setup_dmc.sh
#   VACM_PYTHON=.venv-dmc/bin/python target/release/vacm train --model sac \
#     --env dm_control/cartpole-swingup-v0 --env-option pixels=84 \
#     --env-option frame_stack=3 --env-option action_repeat=8
# Idempotent: a stamp keyed by this file and the lock skips the installs.
set -euo pipefail
root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="$root/.venv-dmc"
stamp="$venv/.vacm-setup-stamp"
python=${PYTHON:-python3}
lock="$root/envserver/requirements-dmc.lock"
want=$(cat "$root/scripts/setup_dmc.sh" "$lock" | sha256sum | cut -d' ' -f1)
if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/python" ]; then
  exit 0
fi
"$python" -c 'import sys; assert sys.version_info[:2] == (3, 11), sys.version' ||
  { echo "setup_dmc: Python 3.11 is required (set PYTHON=...)" >&2; exit 1; }
[ -x "$venv/bin/python" ] || "$python" -m venv "$venv"
pip() { "$venv/bin/python" -m pip --disable-pip-version-check -q "$@"; }
# -r alone would keep a mujoco that an earlier resolution left; the lock's is the one.
pip install -r "$lock"
pip uninstall -y mujoco-core mujoco-studio mujoco-studio-wasm >/dev/null 2>&1 || true
# The service's own code, without its pins (the lock above holds what it imports).
pip install --no-deps -e "$root/envserver" --config-settings editable_mode=compat
MUJOCO_GL=${MUJOCO_GL:-egl} "$venv/bin/python" -c '
import gymnasium as gym, envserver  # noqa: F401
from envserver.wrappers import make_env
env = make_env("dm_control/cartpole-swingup-v0", {"pixels": 84, "frame_stack": 3, "action_repeat": 8})
observation, _ = env.reset(seed=0)
print("setup_dmc: cartpole-swingup from pixels:", getattr(observation, "shape", None) or {k: v.shape for k, v in observation.items()})
'
echo "$want" >"$stamp"
echo "setup_dmc: done ($venv)"
