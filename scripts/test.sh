#!/usr/bin/env bash
# The whole test suite: sets everything up (idempotent), then runs every crate's tests.
# Extra arguments go to `cargo test` (e.g. `-p hri-bus`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
cargo test --workspace --no-fail-fast "$@"
