#!/usr/bin/env bash
# The whole test suite: sets everything up (idempotent), then runs every crate's tests.
# Extra arguments go to `cargo test` (e.g. `-p hri-bus`).
set -euo pipefail
cd "$(dirname "$0")/.."
bash scripts/setup.sh

# The VGG-16 equality test runs torchvision's features[:30] in Python beside the Rust trunk;
# `import torch` needs torch's whole CUDA library set even on a CPU (about 1.7 GB from PyPI).
if ! .venv/bin/python -c 'import torchvision' >/dev/null 2>&1; then
  echo "[test] pip: torchvision 0.26.0 and the CUDA libraries that torch's Python module links" >&2
  .venv/bin/python -m pip -q --disable-pip-version-check install --no-deps torchvision==0.26.0 numpy==2.4.6 \
    pillow==13.0.0 safetensors==0.8.0 \
    "cuda-toolkit[cublas,cufft,cufile,curand,cusparse,nvjitlink]==13.0.2" nvidia-cublas==13.1.0.3 \
    nvidia-cufft==12.0.0.61 nvidia-cufile==1.15.1.6 nvidia-curand==10.4.0.35 nvidia-cusparse==12.6.3.3 \
    nvidia-nvjitlink==13.0.88 nvidia-cudnn-cu13==9.19.0.56 nvidia-cusparselt-cu13==0.8.0 \
    nvidia-nccl-cu13==2.28.9 nvidia-nvshmem-cu13==3.4.5
fi
# The recorder's test reads its MCAP file with the Python reader too.
.venv/bin/python -c 'import mcap' >/dev/null 2>&1 || .venv/bin/python -m pip -q --disable-pip-version-check install mcap==1.6.0
# libgomp's spinning worker threads collapse under CPU contention (measured 12x slower).
export OMP_WAIT_POLICY=PASSIVE
if [ $# -gt 0 ]; then
  exec cargo test --workspace --no-fail-fast "$@"
fi

# The scenario dialogues (deploy/tests/scenarios.rs, each a whole `hri demo` that mostly waits
# on the simulated person and the arm, about one core) run beside the rest of the suite: built
# first, then that binary alone in the background while cargo runs everything else with those
# tests skipped. This halves the test phase on 2 cores.
mkdir -p target  # a fresh clone has none yet, and the redirection comes before cargo
cargo test --workspace --no-run --message-format=json-render-diagnostics > target/test-targets.json
SCENARIOS=$(python3 - target/test-targets.json <<'PY'
import json, sys
for line in open(sys.argv[1]):
    try:
        m = json.loads(line)
    except ValueError:
        continue
    if m.get("reason") == "compiler-artifact" and m.get("executable") and m["profile"]["test"] and m["target"]["name"] == "scenarios":
        print(m["executable"])
PY
)
[ -x "$SCENARIOS" ] || { echo "[test] the scenarios test binary was not built" >&2; exit 1; }
SCEN_LOG=target/scenarios-test.log
( cd deploy && exec "$SCENARIOS" ) > "$SCEN_LOG" 2>&1 &
SCEN_PID=$!
trap 'kill "$SCEN_PID" 2>/dev/null || true' EXIT
rc=0
cargo test --workspace --no-fail-fast -- --skip scenario_dialogues:: || rc=$?
scen_rc=0
wait "$SCEN_PID" || scen_rc=$?
echo "[test] scenario dialogues (deploy/tests/scenarios.rs, run beside the rest):" >&2
cat "$SCEN_LOG"
if [ "$scen_rc" -ne 0 ]; then
  echo "[test] scenario dialogues FAILED (exit $scen_rc)" >&2
  rc=1
fi
exit "$rc"
