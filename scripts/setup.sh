#!/usr/bin/env bash
# Idempotent set-up of everything the project needs, on a fresh machine or an old one:
#   - system libraries for headless rendering (Mesa EGL, OSMesa as fallback), and Chromium
#     (the report's test opens the page in it headless), when missing;
#   - .venv/ with the pinned Python packages (envserver/ and analysis/requirements.lock) and libtorch
#     (torch==2.13.0 from PyPI, learner/requirements-torch.lock);
#   - ROBEL's assets (robel==0.1.2, without its obsolete dependencies);
#   - Stable-Baselines3 (envserver.sb3's adapter and its tests), without dependencies;
#   - the envserver and vacm_analysis packages themselves (editable);
#   - the Rust learner (cargo build --release), linked to the .venv's libtorch.
# Quick when nothing changed: a stamp keyed by the hash of its inputs skips the installs,
# and cargo rebuilds nothing.
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
venv="$root/.venv"
stamp="$venv/.vacm-setup-stamp"
python=${PYTHON:-python3}

inputs_hash() {
  cat "$root/scripts/setup.sh" "$root/envserver/requirements.lock" "$root/envserver/pyproject.toml" \
    "$root/analysis/pyproject.toml" "$root/analysis/requirements.lock" \
    "$root/learner/requirements-torch.lock" |
    sha256sum | cut -d' ' -f1
}

have_lib() { /sbin/ldconfig -p 2>/dev/null | grep -q "$1"; }

install_system_packages() {
  local missing=()
  have_lib 'libEGL.so.1' || missing+=(libegl1)
  have_lib 'libEGL_mesa.so.0' || missing+=(libegl-mesa0)
  [ -e /usr/lib/x86_64-linux-gnu/dri/swrast_dri.so ] || ls /usr/lib/*/dri/swrast_dri.so >/dev/null 2>&1 ||
    missing+=(libgl1-mesa-dri)
  have_lib 'libOSMesa.so' || missing+=(libosmesa6)
  have_lib 'libOpenGL.so.0' || missing+=(libopengl0) # PyOpenGL's GL under EGL
  command -v chromium >/dev/null || missing+=(chromium)
  [ ${#missing[@]} -eq 0 ] && return 0
  if [ "$(id -u)" = 0 ] && command -v apt-get >/dev/null; then
    echo "setup: installing system packages: ${missing[*]}"
    apt-get update -qq
    DEBIAN_FRONTEND=noninteractive apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
  else
    echo "setup: warning: missing system packages ${missing[*]}; install them with apt-get (as root)" >&2
  fi
}

want=$(inputs_hash)
build_learner() {
  # shellcheck source=scripts/env.sh
  source "$root/scripts/env.sh"
  (cd "$root" && cargo build --release --locked --quiet)
}

if [ -f "$stamp" ] && [ "$(cat "$stamp")" = "$want" ] && [ -x "$venv/bin/python" ]; then
  build_learner
  exit 0
fi

# The system packages (apt) and the Python ones (pip) download side by side; the learner's
# build starts once libtorch is in, beside the rest of pip. Each background step's output
# goes to a log that is shown if it fails.
logs=$(mktemp -d)
# A failed step leaves nothing running behind it.
trap 'running=$(jobs -pr); [ -z "$running" ] || kill $running 2>/dev/null || true' EXIT
install_system_packages >"$logs/apt" 2>&1 &
apt_pid=$!
finish() {
  local pid=$1 what=$2 log=$3
  if ! wait "$pid"; then
    cat "$log" >&2
    echo "setup: $what failed" >&2
    exit 1
  fi
  grep -v '^debconf: delaying' "$log" || true
}

if [ ! -x "$venv/bin/python" ]; then
  "$python" -c 'import sys; assert sys.version_info[:2] == (3, 11), sys.version' ||
    { echo "setup: Python 3.11 is required (set PYTHON=...)" >&2; exit 1; }
  echo "setup: creating $venv"
  "$python" -m venv "$venv"
fi
# pip warns on every install that robel's metadata is malformed; show everything else.
pip() {
  local log
  log=$(mktemp)
  if ! "$venv/bin/python" -m pip --disable-pip-version-check -q "$@" >"$log" 2>&1; then
    cat "$log" >&2; rm -f "$log"; echo "setup: pip $* failed" >&2; exit 1
  fi
  grep -v -e '^DEPRECATION: robel' "$log" || true
  rm -f "$log"
}
# pip 24.1+ refuses robel 0.1.2's malformed metadata ("transforms3d>=0.3.0<0.4"); 24.0 takes it.
pip install 'pip==24.0'
# libtorch first: the build needs it, and it is most of the download.
pip install -r "$root/learner/requirements-torch.lock"
echo "setup: building the learner (beside the rest of the installs)"
build_learner >"$logs/build" 2>&1 &
build_pid=$!
pip install -r "$root/envserver/requirements.lock"
pip install -r "$root/analysis/requirements.lock"
pip install --no-deps robel==0.1.2
# Stable-Baselines3 for envserver.sb3 (optional for users; its tests run here). Without its
# dependencies: they are all pinned above, torch among them.
pip install --no-deps stable-baselines3==2.9.2
"$venv/bin/python" -c 'import importlib.metadata as m; assert m.version("robel") == "0.1.2"'
# compat mode puts envserver/ on sys.path, so the package wins over the folder of the same
# name when commands run from the repository root.
pip install --no-deps -e "$root/envserver" --config-settings editable_mode=compat
pip install --no-deps -e "$root/analysis" --config-settings editable_mode=compat
finish "$apt_pid" "installing the system packages" "$logs/apt"
finish "$build_pid" "building the learner (cargo build --release)" "$logs/build"
rm -rf "$logs"
echo "$want" >"$stamp"
echo "setup: done"
