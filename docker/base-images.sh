#!/usr/bin/env bash
# Makes, without a container registry, the three base images the project's Dockerfiles
# build on, and tags them under the local prefix `vacm-base/`:
#
#   vacm-base/debian:bookworm-slim       a minimal Debian 12 (debootstrap's minbase variant)
#   vacm-base/python:3.11-slim-bookworm  + Debian's CPython 3.11 in a venv at /usr/local/python,
#                                        whose python and pip come first on the PATH, as the
#                                        official image's do
#   vacm-base/rust:1.95-bookworm         + gcc, g++, make, pkg-config, python3-venv and this
#                                        machine's Rust 1.95 toolchain (cargo, rustc; no docs)
#                                        at the official image's paths (/usr/local/cargo/bin)
#
# Debian's packages come from debootstrap's default mirror, on the host (a container may
# not reach the network). The images are `docker import`ed from the folders it makes, so
# nothing is pulled. A base image that exists already is kept (FORCE=1 remakes them).
#
#   docker/base-images.sh                  # all three, then docker/build-images.sh
#   docker/base-images.sh debian python    # only those (build-images.sh asks for what it uses)
set -euo pipefail

suite=bookworm
prefix=${VACM_BASE_PREFIX:-vacm-base}
work=${VACM_BASE_WORK:-${XDG_CACHE_HOME:-$HOME/.cache}/vacm/base-images}
force=${FORCE:-0}

log() { echo "base-images: $*" >&2; }

have_image() { [ "$force" != 1 ] && docker image inspect "$1" >/dev/null 2>&1; }

need_root() {
  [ "$(id -u)" = 0 ] || { log "debootstrap needs root"; exit 1; }
  command -v debootstrap >/dev/null || {
    log "installing debootstrap"
    apt-get update -qq && DEBIAN_FRONTEND=noninteractive apt-get install -y -qq debootstrap >/dev/null
  }
}

# debootstrap into $1 with the extra packages $2 (comma-separated), then trim what an
# image does not need (apt lists, docs, man pages, locales), as the slim images do.
make_rootfs() {
  local root=$1 include=$2
  rm -rf "$root"
  log "debootstrap $suite into $root (+ ${include:-nothing})"
  # One cache of .deb files for the three (debootstrap wants an absolute path).
  mkdir -p "$work/debs"
  debootstrap --variant=minbase --cache-dir="$work/debs" ${include:+--include="$include"} \
    "$suite" "$root" >"$root.log" 2>&1 ||
    { tail -20 "$root.log" >&2; log "debootstrap failed; log: $root.log"; exit 1; }
  rm -rf "$root"/var/lib/apt/lists/* "$root"/var/cache/apt/*.bin "$root"/var/cache/apt/archives/*.deb \
    "$root"/usr/share/doc/* "$root"/usr/share/man/* "$root"/usr/share/info/*
  find "$root"/usr/share/locale -mindepth 1 -maxdepth 1 ! -name 'locale.alias' -exec rm -rf {} +
}

# docker import of folder $1 as image $2, with Dockerfile instructions $3... (ENV, CMD).
import_rootfs() {
  local root=$1 tag=$2
  shift 2
  local changes=()
  for change in "$@"; do changes+=(--change "$change"); done
  log "importing $tag"
  tar -C "$root" --numeric-owner -c . | docker import "${changes[@]}" - "$tag" >/dev/null
}

path_env='ENV PATH=/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin'

debian_image() {
  local tag="$prefix/debian:$suite-slim" root="$work/debian"
  have_image "$tag" && { log "$tag exists"; return; }
  make_rootfs "$root" ""
  import_rootfs "$root" "$tag" "$path_env" 'CMD ["bash"]'
}

python_image() {
  local tag="$prefix/python:3.11-slim-$suite" root="$work/python"
  have_image "$tag" && { log "$tag exists"; return; }
  make_rootfs "$root" "ca-certificates,python3,python3-venv"
  # A venv, so that `pip install` works as in the official image (Debian's own python3
  # refuses system-wide installs, PEP 668).
  chroot "$root" python3 -m venv /usr/local/python
  chroot "$root" /usr/local/python/bin/python -c 'import sys; assert sys.version_info[:2] == (3, 11)'
  import_rootfs "$root" "$tag" \
    'ENV PATH=/usr/local/python/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    'ENV LANG=C.UTF-8' 'CMD ["python3"]'
}

rust_image() {
  local tag="$prefix/rust:1.95-$suite" root="$work/rust"
  have_image "$tag" && { log "$tag exists"; return; }
  local rustc sysroot
  rustc=$(command -v rustc) || { log "no Rust toolchain on this machine"; exit 1; }
  sysroot=$(rustc +1.95.0 --print sysroot 2>/dev/null || rustc --print sysroot)
  "$sysroot/bin/rustc" --version | grep -q '^rustc 1\.95\.' ||
    { log "the toolchain at $sysroot is not Rust 1.95"; exit 1; }
  make_rootfs "$root" "ca-certificates,gcc,g++,libc6-dev,make,pkg-config,python3,python3-venv"
  # The toolchain without its documentation (share/doc is most of its size).
  mkdir -p "$root/usr/local/rustup/toolchains/1.95.0" "$root/usr/local/cargo/bin"
  tar -C "$sysroot" --exclude=./share/doc -c . | tar -C "$root/usr/local/rustup/toolchains/1.95.0" -x
  for tool in cargo rustc rustdoc; do
    ln -sf "/usr/local/rustup/toolchains/1.95.0/bin/$tool" "$root/usr/local/cargo/bin/$tool"
  done
  chroot "$root" /usr/local/cargo/bin/cargo --version >/dev/null
  import_rootfs "$root" "$tag" \
    'ENV PATH=/usr/local/cargo/bin:/usr/local/sbin:/usr/local/bin:/usr/sbin:/usr/bin:/sbin:/bin' \
    'ENV CARGO_HOME=/usr/local/cargo' 'ENV RUSTUP_HOME=/usr/local/rustup' 'CMD ["bash"]'
}

tag_of() {
  case $1 in
  debian) echo "$prefix/debian:$suite-slim" ;;
  python) echo "$prefix/python:3.11-slim-$suite" ;;
  rust) echo "$prefix/rust:1.95-$suite" ;;
  *) log "unknown base image $1 (debian, python or rust)"; exit 2 ;;
  esac
}

wanted=("$@")
[ ${#wanted[@]} -gt 0 ] || wanted=(debian python rust)
missing=()
for base in "${wanted[@]}"; do
  have_image "$(tag_of "$base")" || missing+=("$base")
done
if [ ${#missing[@]} = 0 ]; then
  log "${wanted[*]}: all exist"
  exit 0
fi
need_root
mkdir -p "$work"
for base in "${missing[@]}"; do "${base}_image"; done
docker image ls "$prefix/*"
