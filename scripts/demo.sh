#!/usr/bin/env bash
# The main job: sets everything up (idempotent), then runs the dialogue of Fig. 1 of the paper
# in the simulator, every actor live on an in-process Zenoh bus. Extra arguments go to `hri demo`.
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh
# The same build as scripts/test.sh's `cargo test --workspace` (test targets and examples too):
# building only `-p hri --bin hri` unifies the dependencies' features without the tests'
# dev-dependencies, and test.sh then recompiled 65 crates (zenoh among them) after demo.sh.
cargo build --workspace --bins --tests --examples
exec ./target/debug/hri demo "$@"
