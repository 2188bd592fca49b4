#!/usr/bin/env bash
# Streaming benchmark: N synthetic streams at FPS through the real processes (ingest ->
# iceoryx2 -> recognizer -> Zenoh -> record), a prediction on every frame (or every K).
# Prints the recognizer's counters and the subscriber's latency percentiles (capture
# timestamp to subscriber). Loopback only. Usage: scripts/bench-streaming.sh N FPS SECONDS [K]
set -euo pipefail
cd "$(dirname "$0")/.."
N=${1:-100}; FPS=${2:-30}; SECONDS_=${3:-20}; K=${4:-1}
ASOM=${ASOM:-target/release/asom}
OUT=${OUT:-out/bench-streaming}
PORT=${PORT:-17600}
mkdir -p "$OUT"
[ -f "$OUT/asom-synthetic.asom" ] || "$ASOM" demo --no-live --out-dir "$OUT" > /dev/null
PREFIX="asom_bench_$$"
EP="tcp/127.0.0.1:$PORT"
"$ASOM" recognizer --model "$OUT/asom-synthetic.asom" --id bench --listen "$EP" --iceoryx-prefix "$PREFIX" \
  --predict-every "$K" 2> "$OUT/recognizer.log" &
REC=$!
sleep 1
"$ASOM" record --connect "$EP" --exit-with-recognizer --out "${RECORD_OUT:-/dev/null}" 2> "$OUT/record.log" &
RECORD=$!
sleep 1
/usr/bin/time -v "$ASOM" ingest --source synthetic --streams "$N" --fps "$FPS" --duration "$SECONDS_" \
  --iceoryx-prefix "$PREFIX" 2> "$OUT/ingest.log"
sleep 1
"$ASOM" status --connect "$EP" > "$OUT/status.json"
PEAK=$(grep VmHWM /proc/$REC/status | awk '{print $2}')
CPU=$(awk '{print ($14+$15)/100}' /proc/$REC/stat)
kill -TERM $REC; wait $REC || true; wait $RECORD || true
python3 - "$OUT" "$N" "$FPS" "$SECONDS_" "$K" "$PEAK" "$CPU" <<'PY'
import json, sys
out, n, fps, secs, k, peak, cpu = sys.argv[1:]
status = json.load(open(f"{out}/status.json"))[0]["counters"]
summary = [json.loads(l)["record_summary"] for l in open(f"{out}/record.log") if l.startswith('{"record_summary"')][0]
print(json.dumps({"streams": int(n), "fps": float(fps), "seconds": float(secs), "predict_every": int(k),
                  "frames_accepted": status["frames_accepted"], "frames_missing": status["frames_missing"],
                  "frames_rejected": status["frames_rejected"], "predictions_published": status["predictions_published"],
                  "predictions_received": summary["predictions"], "latency_ms": summary["latency_ms"],
                  "recognizer_cpu_seconds": float(cpu), "recognizer_peak_rss_kib": int(peak)}))
PY
