#!/usr/bin/env bash
# The main job: sets everything up (idempotent), then runs the dialogue of Fig. 1 of the paper
# in the simulator, every actor live on an in-process Zenoh bus. Extra arguments go to `hri demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo build -p hri --bin hri
exec ./target/debug/hri demo "$@"
