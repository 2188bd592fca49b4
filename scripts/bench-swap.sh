#!/usr/bin/env bash
# Model hot-swap timing: a recognizer serving 20 synthetic streams at 30 fps for 40 s while a
# client makes ten swap-model queries, alternating two models; prints the query times as the
# client sees them (load + check + hand-over to the workers + reply, the Zenoh session opened
# beforehand) and the recognizer's counters (frames lost or refused during the swaps).
# Loopback only. Needs Python's eclipse-zenoh (as CI installs it).
# Usage: scripts/bench-swap.sh MODEL_A MODEL_B
set -euo pipefail
cd "$(dirname "$0")/.."
A_MODEL=${1:?give two model files}; B_MODEL=${2:?give two model files}
ASOM=${ASOM:-target/release/asom}
OUT=${OUT:-out/bench-swap}
PORT=${PORT:-17611}
EP=tcp/127.0.0.1:$PORT
PREFIX=asom_swapbench   # one fixed prefix: runs reuse its one iceoryx2 counter file
mkdir -p "$OUT"
"$ASOM" recognizer --model "$A_MODEL" --id bench --listen "$EP" --iceoryx-prefix "$PREFIX" 2> "$OUT/recognizer.log" &
RECOGNIZER=$!
sleep 2
"$ASOM" ingest --source synthetic --streams 20 --duration 40 --iceoryx-prefix "$PREFIX" > /dev/null 2> "$OUT/ingest.log" &
INGEST=$!
sleep 2
python3 - "$EP" "$B_MODEL,$A_MODEL" 10 <<'PY'
import json, sys, time, zenoh
endpoint, files, rounds = sys.argv[1], sys.argv[2].split(","), int(sys.argv[3])
conf = zenoh.Config()
conf.insert_json5("mode", '"client"')
conf.insert_json5("connect/endpoints", json.dumps([endpoint]))
conf.insert_json5("scouting/multicast/enabled", "false")
session = zenoh.open(conf)
time.sleep(1.0)
blobs = [open(f, "rb").read() for f in files]
times = []
for i in range(rounds):
    started = time.perf_counter()
    replies = list(session.get("asom/control/recognizer/bench/swap-model", payload=blobs[i % len(blobs)], timeout=30.0))
    times.append((time.perf_counter() - started) * 1000)
    assert [r for r in replies if r.ok is not None], [r.err.payload.to_string() for r in replies if r.err is not None]
times.sort()
print(json.dumps({"swaps": rounds, "bytes": [len(b) for b in blobs], "ms_min": round(times[0], 1), "ms_median": round(times[len(times) // 2], 1), "ms_max": round(times[-1], 1)}))
session.close()
PY
wait $INGEST
sleep 3
"$ASOM" status --connect "$EP" | python3 -c "import json, sys; c = json.load(sys.stdin)[0]['counters']; print(json.dumps({k: c[k] for k in ['frames_received', 'frames_accepted', 'frames_missing', 'frames_rejected', 'models_swapped', 'model_swaps_refused']}))"
grep "ingest stopped" "$OUT/ingest.log" | tail -1
kill -TERM $RECOGNIZER
wait $RECOGNIZER || true
