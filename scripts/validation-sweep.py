#!/usr/bin/env python3
"""Choose a config setting on held-out *training* people, never on test people (issue 17's rule).

For each setting, each validation person V and each seed S, it trains on the training people
less V (`asom train --split cross-subject --test-subjects V,TEST...`) and reads V alone
(`asom eval --test-subjects V --simulated SHARES --json`), or with `--continuous` reads V's
continuous streams (`asom eval --continuous --segment-config FILE --json`). It prints, per
setting, the decisions pooled over every model (% right at each share), or for continuous
streams the means over the models of frame accuracy, segment F1, background false alarm and
the rule of docs/results.md run 22 (frame accuracy + F1).

MSR(2) validation people are the odd subjects (each held out of the other four; the even ones
are the test people); Florence's are actors 1-7 (each held out of the other six; 8-10 test).

A setting is NAME=EDITS, EDITS being `section:key = value` lines separated by `;`: the key is
replaced where that section of the base config sets it, or else added at the top of the
section. NAME= with no
edits is the base config itself.

  ASOM_DATA_DIR=../shared/data scripts/validation-sweep.py msr2 configs/recommended.toml \
      "shipped=" "l2=output:softmax_l2 = 3e-2" "l2-long=output:softmax_l2 = 3e-2;output:softmax_epochs = 1000"

Environment: ASOM (the binary, default target/release/asom), SEEDS (default 1,2,3), SHARES
(default 0,30,50), OUT (scratch folder for configs and models, default out/validation-sweep).
Flags: --continuous FILE (read continuous streams with that segment file), --keep (keep the
models, named OUT/NAME-V-S.asom, and reuse them when run again).
"""
import argparse
import json
import os
import re
import subprocess
import sys

PEOPLE = {
    "msr2": ([1, 3, 5, 7, 9], [2, 4, 6, 8, 10]),
    "florence": ([1, 2, 3, 4, 5, 6, 7], [8, 9, 10]),
}


def with_edits(text, edits):
    """The config text with each `section:key = value` edit applied."""
    for edit in edits:
        section, sep, line = edit.partition(":")
        key = line.split("=")[0].strip()
        if not sep or not key or "=" not in line:
            sys.exit(f"an edit is section:key = value, not {edit!r}")
        header = re.compile(r"^\[%s\]\n" % re.escape(section), flags=re.M)
        if not header.search(text):
            text += f"\n[{section}]\n"
        # The section runs from its header to the next one: a key of the same name in another
        # section (`epochs` in [asom] and [som]) is not this one.
        start = header.search(text).end()
        following = re.compile(r"^\[", flags=re.M).search(text, start)
        end = following.start() if following else len(text)
        body = text[start:end]
        pattern = re.compile(r"^%s\s*=.*$" % re.escape(key), flags=re.M)
        if pattern.search(body):
            body = pattern.sub(line.strip(), body, count=1)
        else:
            body = line.strip() + "\n" + body
        text = text[:start] + body + text[end:]
    return text


def asom(*args):
    binary = os.environ.get("ASOM", "target/release/asom")
    done = subprocess.run([binary, *args], capture_output=True, text=True)
    if done.returncode != 0:
        sys.exit(f"asom {' '.join(args)} failed:\n{done.stderr}")
    return done.stdout


def sweep(dataset, config, name, args):
    validation, test = PEOPLE[dataset]
    seeds = os.environ.get("SEEDS", "1,2,3").split(",")
    pooled, continuous = {}, []
    for person in validation:
        for seed in seeds:
            model = os.path.join(args.out, f"{name}-{person}-{seed}.asom")
            if not (args.keep and os.path.exists(model)):
                held_out = ",".join(str(p) for p in [person, *test])
                asom("train", "--config", config, "--dataset", dataset, "--split", "cross-subject",
                     "--test-subjects", held_out, "--seed", seed, "--out", model)
            read = ["eval", "--model", model, "--dataset", dataset, "--split", "cross-subject",
                    "--test-subjects", str(person), "--json"]
            if args.continuous:
                continuous.append(json.loads(asom(*read, "--continuous", "--segment-config", args.continuous)))
            else:
                for k, entry in enumerate(json.loads(asom(*read, "--simulated", os.environ.get("SHARES", "0,30,50")))):
                    right, seen = pooled.get(k, (0, 0))
                    pooled[k] = (right + entry["correct"], seen + entry["sequences"])
            if not args.keep:
                os.remove(model)
    if args.continuous:
        mean = {key: sum(e[key] for e in continuous) / len(continuous) for key in ("frame_accuracy", "segment_f1", "background_false_alarm")}
        print(f"{name}: frame accuracy {100 * mean['frame_accuracy']:.2f} %, segment F1 {mean['segment_f1']:.3f}, "
              f"background false alarm {mean['background_false_alarm']:.3f}, sum {mean['frame_accuracy'] + mean['segment_f1']:.3f} "
              f"({len(continuous)} models)", flush=True)
    else:
        shares = " / ".join(f"{100 * right / seen:.2f}" for right, seen in (pooled[k] for k in sorted(pooled)))
        print(f"{name}: {shares} % ({len(validation) * len(seeds)} models)", flush=True)


def main():
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("dataset", choices=sorted(PEOPLE))
    parser.add_argument("config")
    parser.add_argument("settings", nargs="+", metavar="NAME=EDITS")
    parser.add_argument("--continuous", metavar="SEGMENT_FILE")
    parser.add_argument("--keep", action="store_true")
    args = parser.parse_args()
    args.out = os.environ.get("OUT", "out/validation-sweep")
    os.makedirs(args.out, exist_ok=True)
    base = open(args.config).read()
    for setting in args.settings:
        name, _, edits = setting.partition("=")
        config = os.path.join(args.out, f"{args.dataset}-{name}.toml")
        with open(config, "w") as f:
            f.write(with_edits(base, [e for e in edits.split(";") if e.strip()]))
        sweep(args.dataset, config, f"{args.dataset}-{name}", args)


if __name__ == "__main__":
    main()
