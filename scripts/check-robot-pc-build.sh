#!/usr/bin/env bash
# Builds the robot-PC binary without libtorch (`cargo build -p hri --no-default-features`),
# copies it to target/robot-pc/hri, checks that it links no libtorch and refuses the gpu-host
# role, then rebuilds the default `hri` (cargo puts both at target/debug/hri). Not part of
# CI's test run: the second binary takes about 2 minutes when the workspace is built.
set -euo pipefail
cd "$(dirname "$0")/.."
# Cheap check first: the robot-PC dependency graph has neither tch nor torch-sys.
if cargo tree -p hri --no-default-features -e normal --prefix none | grep -E "^(tch|torch-sys) "; then
  echo "FAIL: the robot-PC build depends on libtorch crates" >&2
  exit 1
fi
echo "ok: no tch / torch-sys in the robot-PC dependency graph"
start=$(date +%s)
# Feature unification differs without the torch crates, so this rebuilds zenoh and other
# shared dependencies once (about 20 minutes on the 2-core machine); later runs are quick.
cargo build -p hri --bin hri --no-default-features
mkdir -p target/robot-pc
cp target/debug/hri target/robot-pc/hri
echo "robot-PC build: $(( $(date +%s) - start )) s"
cargo build -p hri --bin hri
bin=target/robot-pc/hri
if ldd "$bin" | grep -i torch; then
  echo "FAIL: the robot-PC build links libtorch" >&2
  exit 1
fi
out=$("$bin" run --role gpu-host 2>&1 || true)
case "$out" in
  *"leaves out"*) echo "ok: $bin links no libtorch and refuses the gpu-host role" ;;
  *) echo "FAIL: expected the gpu-host role to be refused, got: $out" >&2; exit 1 ;;
esac
"$bin" run --role robot-pc --print-config > /dev/null && echo "ok: robot-pc role config loads"
