#!/usr/bin/env bash
# Set up iscm_torchrl on a Debian 12/13 machine: a Vulkan driver SAPIEN can render with, and a
# virtual environment at .venv in the repo root with the package installed (extras `dev`, `slurm`).
# Idempotent: a second run checks and returns quickly. Exits non-zero with one line naming what
# is missing when it cannot install it.
set -euo pipefail
cd "$(dirname "$0")/.."
say() { printf 'setup: %s\n' "$*" >&2; }
die() { say "error: $*"; exit 1; }

MIN_MESA=24.3

# --- 1. Vulkan: SAPIEN needs a Vulkan device; on a machine without a GPU that is Mesa's llvmpipe,
# and only llvmpipe >= 24.3 works (22.3 fails with "failed to find a rendering device").
mesa_version() { dpkg-query -W -f='${Version}' mesa-vulkan-drivers 2>/dev/null | sed -E 's/^[0-9]+://; s/[-+~].*//' || true; }
version_ge() { [ "$(printf '%s\n%s\n' "$2" "$1" | sort -V | head -n1)" = "$2" ]; }
has_gpu_icd() {
  # A vendor ICD other than Mesa's (e.g. NVIDIA's) means a real Vulkan device.
  ls /usr/share/vulkan/icd.d/ /etc/vulkan/icd.d/ 2>/dev/null | grep -v -E 'lvp|radeon|intel|virtio|nouveau|asahi|freedreno|broadcom|panfrost|powervr|gfxstream|dzn' | grep -q json
}
as_root() { if [ "$(id -u)" = 0 ]; then "$@"; elif command -v sudo >/dev/null; then sudo "$@"; else return 1; fi; }

ensure_vulkan() {
  if has_gpu_icd; then say "vendor Vulkan driver found; not installing llvmpipe"; return; fi
  local v; v=$(mesa_version)
  if [ -n "$v" ] && version_ge "$v" "$MIN_MESA" && dpkg-query -W libvulkan1 >/dev/null 2>&1; then return; fi
  command -v apt-get >/dev/null || die "no Vulkan device and no apt-get: install Mesa's llvmpipe Vulkan driver (mesa-vulkan-drivers) >= $MIN_MESA and libvulkan1 by hand"
  . /etc/os-release
  local target=()
  if [ "${VERSION_CODENAME:-}" = bookworm ]; then
    # Debian 12 ships Mesa 22.3: take Mesa from bookworm-backports, using the mirror this machine
    # already uses for bookworm (its URIs and keyring), never a host name of our own.
    local src=/etc/apt/sources.list.d/iscm-bookworm-backports.sources
    if ! grep -rqs 'bookworm-backports' /etc/apt/sources.list /etc/apt/sources.list.d/; then
      local uris keyring
      uris=$(awk '/^URIs:/{u=$2} /^Suites:/{ for(i=2;i<=NF;i++) if($i=="bookworm") print u }' /etc/apt/sources.list.d/*.sources 2>/dev/null | head -n1)
      keyring=$(awk '/^Signed-By:/{print $2; exit}' /etc/apt/sources.list.d/*.sources 2>/dev/null || true)
      if [ -z "$uris" ] && [ -f /etc/apt/sources.list ]; then
        uris=$(awk '$1=="deb" && $0 ~ / bookworm / { for(i=2;i<=NF;i++) if($i ~ /^[a-z]+:\/\//) { print $i; exit } }' /etc/apt/sources.list)
      fi
      [ -n "$uris" ] || die "no bookworm apt source found to derive bookworm-backports from; add bookworm-backports and install mesa-vulkan-drivers >= $MIN_MESA"
      { echo "Types: deb"; echo "URIs: $uris"; echo "Suites: bookworm-backports"; echo "Components: main";
        [ -n "$keyring" ] && echo "Signed-By: $keyring"; } > /tmp/iscm-backports.sources
      as_root install -m 644 /tmp/iscm-backports.sources "$src" || die "cannot write $src (not root, no sudo): add bookworm-backports and install mesa-vulkan-drivers >= $MIN_MESA and libvulkan1"
      say "added $src from $uris"
    fi
    target=(-t bookworm-backports)
  fi
  as_root apt-get update -qq || die "apt-get update failed (not root, no sudo?): install mesa-vulkan-drivers >= $MIN_MESA and libvulkan1"
  DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq "${target[@]}" mesa-vulkan-drivers libvulkan1 >/dev/null \
    || die "could not install mesa-vulkan-drivers >= $MIN_MESA and libvulkan1 with apt-get"
  v=$(mesa_version)
  version_ge "$v" "$MIN_MESA" || die "Mesa Vulkan driver is $v after install; SAPIEN needs >= $MIN_MESA"
  say "Mesa llvmpipe Vulkan driver $v installed"
}

# --- 2. A C++ compiler: torch.compile writes C++ on the CPU (the cpu preset compiles fine-tuning's
# frozen encoder, preset.compile_frozen_encoder).
ensure_cxx() {
  if [ -n "${CXX:-}" ] || command -v g++ >/dev/null || command -v c++ >/dev/null || command -v clang++ >/dev/null; then return; fi
  command -v apt-get >/dev/null || die "no C++ compiler and no apt-get: install g++ (torch.compile needs it), or train with preset.compile_frozen_encoder=false"
  as_root apt-get update -qq && DEBIAN_FRONTEND=noninteractive as_root apt-get install -y -qq g++ >/dev/null \
    || die "could not install g++ with apt-get (not root, no sudo?): install it, or train with preset.compile_frozen_encoder=false"
  say "g++ installed"
}

# --- 3. Python: a venv at .venv with a CPU build of torch where one lies on this machine.
ensure_venv() {
  local py=${PYTHON:-python3}
  command -v "$py" >/dev/null || die "python3 not found: install python3 (>= 3.10) with venv"
  [ -x .venv/bin/python ] || "$py" -m venv .venv || die "python3 -m venv failed: install python3-venv"
  local stamp=.venv/.iscm-installed
  if [ -f "$stamp" ] && [ "$stamp" -nt pyproject.toml ]; then return; fi
  local torch_pin=()
  # A local CPU wheel (pip's find-links) avoids pulling several GB of CUDA libraries from PyPI.
  local whl
  for dir in ${PIP_FIND_LINKS:-} /opt/wheels; do
    whl=$(ls "$dir"/torch-*+cpu-*.whl 2>/dev/null | sort -V | tail -n1 || true)
    [ -n "$whl" ] && break
  done
  if [ -n "$whl" ]; then torch_pin=("$whl"); say "using local CPU torch $(basename "$whl")"; fi
  .venv/bin/pip install -q "${torch_pin[@]}" -e ".[dev,slurm]" || die "pip install -e .[dev,slurm] failed"
  touch "$stamp"
}

ensure_vulkan
ensure_cxx
ensure_venv
say "ready: .venv/bin/python"
