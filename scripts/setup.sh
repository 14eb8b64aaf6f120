#!/usr/bin/env bash
# Installs everything hri needs on a Debian machine and builds it. Idempotent: each step
# checks before it acts, so a second run only rebuilds what changed.
#   - Debian packages: PocketSphinx (+ en-us model, dev headers, sphinxtrain and sphinxbase-utils for `hri adapt`), Festival (+ three voices), espeak-ng, sox, iproute2
#   - .venv with torch==2.11.0 (the libtorch that tch 0.24 needs). Without a GPU: --no-deps plus
#     torch's pure-Python needs and the two CUDA runtime libraries that libtorch_cpu.so links.
# The Rust build itself is done by scripts/demo.sh and scripts/test.sh (dev profile, optimised;
# binaries find libtorch through the rpath set in .cargo/config.toml).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$(pwd)
export DEBIAN_FRONTEND=noninteractive

log() { printf '\033[1m[setup]\033[0m %s\n' "$*" >&2; }

# festvox-us-slt-hts and festvox-kdlpc16k are the voices of `hri bench speech`, which no test uses.
APT_PACKAGES=(pocketsphinx pocketsphinx-en-us libpocketsphinx-dev libsphinxbase-dev sphinxbase-utils sphinxtrain festival festlex-cmu
  festvox-kallpc16k festvox-us-slt-hts festvox-kdlpc16k espeak-ng sox alsa-utils iproute2
  pkg-config build-essential ca-certificates)
missing=()
for p in "${APT_PACKAGES[@]}"; do
  dpkg-query -W -f='${Status}' "$p" 2>/dev/null | grep -q "install ok installed" || missing+=("$p")
done
if ! command -v python3 >/dev/null; then missing+=(python3 python3-venv); fi
if [ ${#missing[@]} -gt 0 ]; then
  SUDO=""; [ "$(id -u)" -ne 0 ] && SUDO=sudo
  log "apt: installing ${missing[*]}"
  $SUDO apt-get update -qq
  $SUDO apt-get install -y -qq --no-install-recommends "${missing[@]}" >/dev/null
fi

if ! command -v cargo >/dev/null; then
  log "cargo not found: install a Rust toolchain (rustup, Rust >= 1.85) and run this again"
  exit 1
fi

# A clean build plus the venv take about 10 GB (target/ 5-6 GB with the dev profile's line
# tables and no incremental caches, .venv 3.7 GB with the test suite's torchvision). Said
# before the build rather than found as rustc's "No space left on device" 15 minutes later.
FREE_KB=$(df -Pk . | awk 'NR == 2 {print $4}')
if [ -n "$FREE_KB" ] && [ "$FREE_KB" -lt $((10 * 1024 * 1024)) ]; then
  log "warning: $((FREE_KB / 1024)) MB free on $(df -P . | awk 'NR == 2 {print $6}'); a clean build and .venv need about 10 GB"
fi

TORCH_VERSION=2.11.0
if [ ! -x .venv/bin/python ]; then
  log "creating .venv"
  python3 -m venv .venv || { log "python3 -m venv failed: apt-get install python3-venv"; exit 1; }
fi
PIP=(.venv/bin/python -m pip -q --disable-pip-version-check)
# The version is read into a variable first: `pip show | grep -q` under pipefail fails when grep
# exits at its first match and pip dies of SIGPIPE, which reinstalled torch on every run.
TORCH_INSTALLED=$(.venv/bin/python -m pip show torch 2>/dev/null | sed -n 's/^Version: //p' || true)
if [ "$TORCH_INSTALLED" != "$TORCH_VERSION" ]; then
  if command -v nvidia-smi >/dev/null && nvidia-smi >/dev/null 2>&1; then
    log "pip: torch==${TORCH_VERSION} with its CUDA libraries (GPU found)"
    "${PIP[@]}" install "torch==${TORCH_VERSION}"
  else
    log "pip: torch==${TORCH_VERSION} --no-deps (no GPU)"
    "${PIP[@]}" install --no-deps "torch==${TORCH_VERSION}"
    # libtorch_cpu.so is linked against libcudart and libcupti even in CPU use.
    "${PIP[@]}" install filelock "typing-extensions>=4.10" "sympy>=1.13.3" "networkx>=2.5.1" jinja2 "fsspec>=0.8.5" \
      "cuda-toolkit[cudart,cupti]==13.0.2"
  fi
fi
SITE=$(.venv/bin/python -c 'import sysconfig; print(sysconfig.get_paths()["purelib"])')
ln -sfn "$SITE/torch" .venv/libtorch
if [ -d "$SITE/nvidia/cu13/lib" ]; then ln -sfn "$SITE/nvidia/cu13/lib" .venv/cuda-lib; fi
[ -f .venv/libtorch/lib/libtorch_cpu.so ] || { log "libtorch missing under $SITE/torch"; exit 1; }
log "environment ready in $ROOT (first cargo build takes 15-25 minutes on 2 cores)"
