#!/usr/bin/env bash
# Limits that hold (issue 20): the load's latency while one input of the recognizer is
# flooded, one run after the other on the same machine, and the dashboard's answers to a
# client while HTTP clients flood it. Loopback only.
#   1. `asom loadtest` of STREAMS synthetic streams at 30 fps for SECS s: alone, then beside
#      one stream of 100,000 frames/s over iceoryx2, the same over Zenoh, and 20,000 status
#      queries/s; prints latency, frames lost / shed and the recognizer's peak memory.
#   2. A recognizer with STREAMS streams and a dashboard on it: a client asks /api/state
#      400 times (a new connection each), alone, then while 300 connections that send
#      nothing and 4 clients asking as fast as they are answered flood the dashboard.
# Usage: scripts/bench-flood.sh [MODEL]   (ASOM=path/to/asom, OUT=dir, STREAMS=n, SECS=s)
set -euo pipefail
cd "$(dirname "$0")/.."
MODEL=${1:-out/demo/asom-synthetic.asom}
ASOM=${ASOM:-target/release/asom}
OUT=${OUT:-out/bench-flood}
STREAMS=${STREAMS:-100}
SECS=${SECS:-20}
mkdir -p "$OUT"

for flood in none iceoryx zenoh status; do
    extra=()
    [ "$flood" != none ] && extra=(--flood "$flood")
    "$ASOM" loadtest --model "$MODEL" --streams "$STREAMS" --seconds "$SECS" --port 17621 \
        --out-dir "$OUT/$flood" --json "${extra[@]}" > "$OUT/$flood.json" 2> "$OUT/$flood.log"
    python3 - "$flood" "$OUT/$flood.json" <<'PY'
import json, sys
flood, r = sys.argv[1], json.load(open(sys.argv[2]))
h, l, f = r["hops"], r["latency_ms"], r.get("flood") or {}
print(json.dumps({
    "flood": flood, "flood_sent": f.get("sent", 0), "flood_answered": f.get("answered", 0),
    "load_frames_sent": h["frames_sent_by_ingest"], "predictions_received": h["predictions_received"],
    "frames_shed": h["frames_shed_by_recognizer"],
    "p50_ms": round(l["p50"], 2), "p99_ms": round(l["p99"], 2), "max_ms": round(l["max"], 2),
    "recognizer_peak_mib": round(r["recognizer"]["peak_rss_mib"], 1),
    "recognizer_cpu_s": round(r["recognizer"]["cpu_seconds"], 1),
}))
PY
done

# The dashboard: a recognizer with the streams, the dashboard on it, then the client alone
# and beside the HTTP flood.
EP=tcp/127.0.0.1:17622
PREFIX=asom_floodbench
"$ASOM" recognizer --model "$MODEL" --id flood --listen "$EP" --iceoryx-prefix "$PREFIX" 2> "$OUT/recognizer.log" &
RECOGNIZER=$!
"$ASOM" dashboard --connect "$EP" --http 127.0.0.1:17623 > /dev/null 2> "$OUT/dashboard.log" &
DASHBOARD=$!
sleep 2
"$ASOM" ingest --source synthetic --streams "$STREAMS" --duration 60 --iceoryx-prefix "$PREFIX" > /dev/null 2> "$OUT/ingest.log" &
INGEST=$!
sleep 3
python3 - 127.0.0.1:17623 "$DASHBOARD" <<'PY'
import json, socket, sys, threading, time
addr, pid = sys.argv[1], int(sys.argv[2])
host, port = addr.split(":"); port = int(port)

def get(path):
    s = socket.create_connection((host, port), timeout=60)
    s.sendall(f"GET {path} HTTP/1.1\r\nHost: {addr}\r\nConnection: close\r\n\r\n".encode())
    data = b""
    while chunk := s.recv(65536):
        data += chunk
    s.close()
    return data.split(b"\r\n", 1)[0]

def client(n=400):
    times = []
    for _ in range(n):
        t = time.perf_counter()
        assert b" 200 " in get("/api/state")
        times.append((time.perf_counter() - t) * 1000)
        time.sleep(0.01)
    times.sort()
    return {"p50_ms": round(times[len(times) // 2], 2), "p99_ms": round(times[int(len(times) * 0.99)], 2), "max_ms": round(times[-1], 2)}

def status():
    fields = dict(l.split(":", 1) for l in open(f"/proc/{pid}/status") if ":" in l)
    return {"threads": int(fields["Threads"]), "rss_mib": round(int(fields["VmRSS"].split()[0]) / 1024, 1)}

print(json.dumps({"http_flood": "none", **client(), **status()}))
silent = [socket.create_connection((host, port)) for _ in range(300)]
stop, answered = threading.Event(), [0]
def hammer():
    while not stop.is_set():
        if b" 200 " in get("/api/state"):
            answered[0] += 1
threads = [threading.Thread(target=hammer) for _ in range(4)]
for t in threads: t.start()
time.sleep(0.5)
during = client()
print(json.dumps({"http_flood": "300 silent + 4 hammering", **during, **status(), "hammer_answers": answered[0]}))
stop.set()
for t in threads: t.join()
for s in silent: s.close()
PY
kill -TERM "$INGEST" "$DASHBOARD" 2>/dev/null || true
wait "$INGEST" "$DASHBOARD" 2>/dev/null || true
kill -TERM "$RECOGNIZER"
wait "$RECOGNIZER" || true
