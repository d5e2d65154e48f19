#!/usr/bin/env bash
# The GPU benchmark (issue 28): frames per second of the default look at 1024x768 and 256^3 and
# at 3840x2160 and 512^3, the rebake at 256^3, and the viewer orbiting with --frames.
#
#   bench/gpu.sh [FRAMES]        (default 200 frames a case)
#
# Runs in under 4 minutes once built on a machine with a real GPU (the build itself is not
# counted). Prints the adapter first: on a software one (llvmpipe, lavapipe) the figures say
# nothing of a GPU. Copy the output into bench/runs/ and the figures into BENCHMARKS.md.
set -euo pipefail
cd "$(dirname "$0")/.."
frames="${1:-200}"
cargo build --release --locked -q -p nebula-gpu --example gpu_bench
cargo build --release --locked -q -p nebula-cli
export XDG_RUNTIME_DIR="${XDG_RUNTIME_DIR:-/tmp/nebula-xdg}"
mkdir -p "$XDG_RUNTIME_DIR"
echo "== $(date -u +%Y-%m-%dT%H:%MZ), $(nproc) cores, commit $(git rev-parse --short HEAD 2>/dev/null || echo unknown)"
command -v nvidia-smi > /dev/null && nvidia-smi --query-gpu=name,driver_version,memory.total --format=csv,noheader
echo "== the default look on the GPU (generate, bake, frames into a display target, rebake)"
timeout 150 target/release/examples/gpu_bench "$frames" 256:1024x768 512:3840x2160
echo "== nebula render --gpu, the default still, whole command"
timeout 60 target/release/nebula render --gpu -q --timings -o /tmp/nebula-gpu-bench.png 2>&1 | grep -E "gpu|generate|bake|render|total" || true
echo "== the viewer orbiting (--gpu --frames 120 --orbit 3), 1024x768 view beside the panel"
if command -v xvfb-run > /dev/null; then
    timeout 90 xvfb-run -a -s "-screen 0 1400x900x24" target/release/nebula view --gpu --frames 120 --orbit 3 --seed 5 2>&1 | tail -3 || echo "the viewer run failed or timed out"
else
    echo "SKIPPED: no xvfb-run here for the viewer's window (apt-get install xvfb xauth)"
fi
