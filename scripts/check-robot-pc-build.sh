#!/usr/bin/env bash
# Builds the robot-PC binary without libtorch (`cargo build -p hri --no-default-features`),
# copies it to target/robot-pc/hri, checks that it links no libtorch and refuses the gpu-host
# role, then rebuilds the default `hri` (cargo puts both at target/debug/hri). Not part of
# CI's test run: the second binary takes about 2 minutes when the workspace is built.
set -euo pipefail
cd "$(dirname "$0")/.."
start=$(date +%s)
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
