#!/usr/bin/env bash
# Streaming benchmark: N synthetic streams at FPS through the real processes, a prediction on
# every frame (or every K). Kept for the invocation docs/performance.md's first tables were
# measured with; it is now `asom loadtest`, which measures every hop (loss, latency
# percentiles, CPU and memory of each process) and plots latency over time. Loopback only.
# Usage: scripts/bench-streaming.sh N FPS SECONDS [K]
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-100}; FPS=${2:-30}; SECONDS_=${3:-20}; K=${4:-1}
ASOM=${ASOM:-target/release/asom}
OUT=${OUT:-out/bench-streaming}
PORT=${PORT:-17600}
mkdir -p "$OUT"
[ -f "$OUT/asom-synthetic.asom" ] || "$ASOM" demo --no-live --out-dir "$OUT" > /dev/null
exec "$ASOM" loadtest --model "$OUT/asom-synthetic.asom" --streams "$N" --fps "$FPS" --seconds "$SECONDS_" \
  --predict-every "$K" --port "$PORT" --out-dir "$OUT"
