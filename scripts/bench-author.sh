#!/usr/bin/env bash
# Issue 21's benchmark beside the author's code, alternately, in one run on one machine.
# Her code is not in this repository: fetch codes/SOM.py of github.com/zahrag/3DHARSOM into a
# folder of your own and name that folder. Each round times her `SOM` class per training step
# (numpy, float64, one thread; her SNN.py is not published, so the output layer is the paper's
# eqs. 9-10 in numpy), then runs our benchmark fold. Her fold's seconds are her step costs
# times our fold's units of work: FRAMES x 100 phase I steps (30 x 30 map, 12 values) and
# SEQS x 1,000 phase II steps (35 x 35 map, DIM values, CLASSES classes): the defaults are
# MSR(1)'s paper-protocol fold of seed 1 (8,633 frames, 213 sequences, K_max 139).
# Usage: scripts/bench-author.sh AUTHOR_CODES_DIR   (ASOM=path/to/asom, ROUNDS=n, OUT=dir,
#        FRAMES, SEQS, DIM, CLASSES; ASOM_DATA_DIR as for asom itself)
set -euo pipefail
cd "$(dirname "$0")/.."
AUTHOR=${1:?name the folder holding the author\'s SOM.py}
[ -f "$AUTHOR/SOM.py" ] || { echo "no SOM.py in $AUTHOR" >&2; exit 2; }
ASOM=${ASOM:-target/release/asom}
ROUNDS=${ROUNDS:-3}
OUT=${OUT:-out/bench-author}
FRAMES=${FRAMES:-8633} SEQS=${SEQS:-213} DIM=${DIM:-278} CLASSES=${CLASSES:-8}
mkdir -p "$OUT"
export OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 MKL_NUM_THREADS=1

author_round() {
  python3 - "$AUTHOR" "$FRAMES" "$SEQS" "$DIM" "$CLASSES" <<'PY'
import json, sys, time
import numpy as np
folder, frames, seqs, dim, classes = sys.argv[1], *map(int, sys.argv[2:])
sys.path.insert(0, folder)
from SOM import SOM  # her class, unchanged

rng = np.random.default_rng(1)
np.random.seed(1)

def per_step(som, inputs, after=lambda k, activity: None, steps=1000):
    start = time.perf_counter()
    for k in range(steps):
        activity, _ = som.run_SOM(inputs[k % len(inputs)].copy())
        after(k, activity)
    return (time.perf_counter() - start) / steps

# Phase I as her run_architecture.py sets it up: 30 x 30, sigma 1e6, exponent 10.
phase_one = per_step(SOM(True, 30, 30, 12, 10 ** 6, 10, 100), rng.random((1000, 12)), steps=30000)
# Phase II: 35 x 35, sigma 1e3, exponent 10, radius from 35, then eqs. 9-10 (gamma 0.35).
som = SOM(True, 35, 35, dim, 10 ** 3, 10, 1000)
w = np.random.rand(classes, 35 * 35)
def output_layer(k, activity):
    global w
    x = activity.reshape(-1)
    y = (w @ x) / (np.linalg.norm(x) * np.linalg.norm(w, axis=1))
    d = np.zeros(classes)
    d[k % classes] = 1.0
    w += 0.35 * np.outer(y - d, x)
phase_two = per_step(som, rng.random((200, dim)), output_layer)
print(json.dumps({"numpy": np.__version__, "phase1_us": round(phase_one * 1e6, 2), "phase2_ms": round(phase_two * 1e3, 3),
                  "fold_s": round(phase_one * frames * 100 + phase_two * seqs * 1000, 1)}))
PY
}

for round in $(seq 1 "$ROUNDS"); do
  hers=$(author_round)
  start=$EPOCHREALTIME
  "$ASOM" train --config configs/author-som.toml --dataset msr1 --split paper --seed 1 \
    --out "$OUT/fold$round.asom" > "$OUT/fold$round.log" 2>&1
  end=$EPOCHREALTIME
  python3 -c "import json, sys; h = json.loads(sys.argv[1]); o = float(sys.argv[3]) - float(sys.argv[2]); h.update(round=int(sys.argv[4]), ours_s=round(o, 2), ratio=round(h['fold_s'] / o, 1)); print(json.dumps(h))" "$hers" "$start" "$end" "$round"
done
sha256sum "$OUT"/fold*.asom
