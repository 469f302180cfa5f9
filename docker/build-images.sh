#!/usr/bin/env bash
# Builds vacm/envserver:latest and vacm/learner:latest on a machine without a container
# registry:
#   1. the base images, made locally (docker/base-images.sh: debootstrap, docker import);
#   2. what the builds install from PyPI and crates.io, fetched here on the host, into
#      docker/offline/ (build containers reach Debian's mirror, but not PyPI or crates.io
#      over TLS: they lack the host's CA certificates, and no file of the project names a
#      registry host or carries them);
#   3. the two images, each sent only the files it needs, with PIP_OFFLINE=1 / OFFLINE=1.
#
# On a Debian bookworm host (the images' own release) the learner image takes the host's
# release build (cargo build --release, a no-op after scripts/setup.sh) with the libtorch
# files it loads (docker/Dockerfile.learner-host): the same code compiled once, not twice,
# which is most of the images' build time. VACM_LEARNER_FROM_SOURCE=1, or any other host,
# compiles it inside docker/Dockerfile.learner as a registry build does.
#
# With a registry, `docker compose -f docker/compose.yaml build` builds the same Dockerfiles
# on the official base images, online, and this script is not needed.
#
#   docker/build-images.sh [envserver|learner]...     (default: both)
set -euo pipefail

root=$(cd "$(dirname "${BASH_SOURCE[0]}")/.." && pwd)
cd "$root"
prefix=${VACM_BASE_PREFIX:-vacm-base}
offline=docker/offline
python=${VACM_PYTHON:-$root/.venv/bin/python}
images=("$@")
[ ${#images[@]} -gt 0 ] || images=(envserver learner)

log() { echo "build-images: $*" >&2; }
timed() {
  local what=$1 started=$SECONDS
  shift
  "$@"
  log "$what: $((SECONDS - started)) s"
}

logs=${XDG_CACHE_HOME:-$HOME/.cache}/vacm/build-logs
mkdir -p "$logs"
[ -x "$python" ] || { log "no $python: run scripts/setup.sh first"; exit 1; }
docker info >/dev/null 2>&1 || { log "the Docker Engine does not answer (docker info)"; exit 1; }

# pip download of exactly the pins (for linux x86_64, CPython 3.11, as the images).
download_wheels() {
  local into=$1
  shift
  mkdir -p "$into"
  local out
  out=$(mktemp)
  "$python" -m pip download --disable-pip-version-check -q --no-deps -d "$into" "$@" >"$out" 2>&1 ||
    { cat "$out" >&2; rm -f "$out"; log "pip download failed"; exit 1; }
  # pip warns that robel's metadata is malformed (see scripts/setup.sh); show the rest.
  grep -v '^DEPRECATION: pip has selected robel' "$out" >&2 || true
  rm -f "$out"
}

envserver_inputs() {
  download_wheels "$offline/wheels-envserver" -r envserver/requirements.lock pip==24.0 robel==0.1.2 \
    setuptools wheel
}

learner_inputs() {
  local pins
  pins=$(grep -E '^(torch|nvidia-cuda-runtime|nvidia-cuda-cupti)==' learner/requirements-torch.lock)
  # shellcheck disable=SC2086
  download_wheels "$offline/wheels-learner" $pins
  # Every crate of Cargo.lock, as a directory source (the Dockerfile points cargo at it).
  cargo vendor --locked --quiet "$offline/cargo-vendor" >/dev/null
  touch "$offline/cargo-vendor/.keep"
}

# Whether this host's binary runs in the bookworm images as it is.
learner_from_host() {
  [ "${VACM_LEARNER_FROM_SOURCE:-0}" != 1 ] &&
    grep -qx 'VERSION_CODENAME=bookworm' /etc/os-release 2>/dev/null
}

# docker/offline/learner-host/: the host's binary at /usr/local/bin/vacm and every file
# under the .venv that it loads, at the same absolute path (its rpath points there).
learner_host_inputs() {
  local into=$offline/learner-host binary=$root/target/release/vacm lib
  # In scripts/setup.sh's environment, so that cargo finds its own build up to date.
  (source "$root/scripts/env.sh" && cd "$root" && cargo build --release --locked --quiet --bin vacm)
  rm -rf "$into"
  mkdir -p "$into/usr/local/bin"
  cp "$binary" "$into/usr/local/bin/vacm"
  # What the rpath resolves (libtorch_cpu, libc10, libgomp, libcudart, libcupti); the
  # system's own (libc, libstdc++) are the image's. Each file is copied to its real path
  # and, where ldd found it through a link (the name the binary asks for), linked there.
  ldd "$binary" | awk -v venv="$root/.venv/" 'index($3, venv) == 1 {print $3}' | while read -r lib; do
    cp --parents "$(realpath "$lib")" "$into"
    mkdir -p "$(dirname "$into$lib")"
    [ -e "$into$lib" ] || ln -s "$(realpath "$lib")" "$into$lib"
  done
  log "learner from the host build: $(du -sh "$into" | cut -f1)"
}

# `docker build` with a context of just the paths given (tar on stdin).
build() {
  local dockerfile=$1 tag=$2
  shift 2
  local args=()
  while [ "$1" != "--" ]; do args+=("$1"); shift; done
  shift
  local build_log
  build_log="$logs/$(basename "$dockerfile").log"
  # The full output goes to a log; the terminal sees one line per Dockerfile step.
  if ! tar -c --exclude='__pycache__' --exclude='*.egg-info' --exclude='.pytest_cache' "$dockerfile" "$@" |
    docker build -f "$dockerfile" -t "$tag" "${args[@]}" - 2>&1 | tee "$build_log" |
    { grep --line-buffered -E '^Step [0-9]+/[0-9]+ : ' || true; } | cut -c1-100 | sed 's/^/  /' >&2; then
    tail -40 "$build_log" >&2
    log "building $tag failed; the whole log: $build_log"
    exit 1
  fi
  log "$tag: $(docker image inspect -f '{{.Size}}' "$tag" | awk '{printf "%.0f MB", $1 / 1e6}')"
}

# Only the base images these builds start from.
bases=()
for image in "${images[@]}"; do
  case $image in
  envserver) bases+=(python) ;;
  learner) if learner_from_host; then bases+=(debian); else bases+=(rust debian); fi ;;
  *) log "unknown image $image (envserver or learner)"; exit 2 ;;
  esac
done
timed "base images" docker/base-images.sh "${bases[@]}"

for image in "${images[@]}"; do
  case $image in
  envserver)
    timed "envserver wheels" envserver_inputs
    timed "vacm/envserver image" build docker/Dockerfile.envserver vacm/envserver:latest \
      --build-arg "PYTHON_IMAGE=$prefix/python:3.11-slim-bookworm" --build-arg PIP_OFFLINE=1 -- \
      envserver proto "$offline/wheels-envserver"
    ;;
  learner)
    if learner_from_host; then
      timed "learner host build" learner_host_inputs
      timed "vacm/learner image" build docker/Dockerfile.learner-host vacm/learner:latest \
        --build-arg "RUNTIME_IMAGE=$prefix/debian:bookworm-slim" -- "$offline/learner-host"
      continue
    fi
    timed "learner wheels and crates" learner_inputs
    timed "vacm/learner image" build docker/Dockerfile.learner vacm/learner:latest \
      --build-arg "RUST_IMAGE=$prefix/rust:1.95-bookworm" \
      --build-arg "RUNTIME_IMAGE=$prefix/debian:bookworm-slim" --build-arg OFFLINE=1 \
      --build-arg "VACM_GIT_DESCRIBE=$(git describe --always --dirty --tags 2>/dev/null || echo unknown)" -- \
      Cargo.toml Cargo.lock proto learner tests "$offline/wheels-learner" "$offline/cargo-vendor"
    ;;
  *)
    log "unknown image $image (envserver or learner)"
    exit 2
    ;;
  esac
done
