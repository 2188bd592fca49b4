"""Subscribes to an asom recognizer's predictions over Zenoh (eclipse-zenoh from PyPI) and prints
each as a JSON line. Loopback by default, multicast scouting off. With --postures it also asks
for the postures of the model the first prediction names (what each neuron pictures, to draw
imagined continuations) and prints a summary line of them.

    python3 subscriber.py --connect tcp/127.0.0.1:7447 --finals 3 --timeout 30 [--postures]
"""

import argparse
import json
import sys
import threading
import time

import zenoh

from asom_wire import decode_postures, decode_prediction


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--connect", default="tcp/127.0.0.1:7447")
    ap.add_argument("--prefix", default="asom")
    ap.add_argument("--finals", type=int, default=0, help="exit after this many final recognitions")
    ap.add_argument("--timeout", type=float, default=0, help="exit after this many seconds")
    ap.add_argument("--postures", action="store_true", help="also fetch and summarise the model's postures")
    args = ap.parse_args()

    config = zenoh.Config()
    config.insert_json5("mode", '"peer"')
    config.insert_json5("scouting/multicast/enabled", "false")
    config.insert_json5("listen/endpoints", "[]")
    config.insert_json5("connect/endpoints", json.dumps([args.connect]))
    done = threading.Event()
    finals = 0
    bad = 0
    models = []  # the model ids predictions named, in order

    def on_sample(sample):
        nonlocal finals, bad
        try:
            p = decode_prediction(bytes(sample.payload.to_bytes()))
        except ValueError as e:
            bad += 1
            print(f"undecodable prediction on {sample.key_expr}: {e}", file=sys.stderr)
            return
        print(json.dumps(p), flush=True)
        if p["model_id"] not in models:
            models.append(p["model_id"])
        if p["kind"] != "partial":
            finals += 1
            if args.finals and finals >= args.finals:
                done.set()

    with zenoh.open(config) as session:
        session.declare_subscriber(f"{args.prefix}/prediction/*", on_sample)
        deadline = time.monotonic() + args.timeout if args.timeout else None
        while not done.is_set():
            if deadline and time.monotonic() > deadline:
                print(f"timeout after {finals} final recognitions", file=sys.stderr)
                return 1
            done.wait(0.1)
        if args.postures and models:
            for reply in session.get(f"{args.prefix}/postures/model/{models[0]:016x}", timeout=10):
                if reply.ok is None:
                    continue
                p = decode_postures(bytes(reply.ok.payload.to_bytes()))
                summary = {k: p[k] for k in ("model_id", "layout", "map_rows", "map_cols", "joints")}
                summary["bones"] = len(p["bones"])
                print(json.dumps({"postures": summary}), flush=True)
                break
            else:
                print("no postures came for the model", file=sys.stderr)
                return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
