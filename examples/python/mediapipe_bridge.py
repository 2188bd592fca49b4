"""Turns MediaPipe Pose world landmarks into asom frames: JSON Lines for `asom ingest --source
stdin` on stdout (layout `mediapipe-pose`, docs/wire-format.md).

MediaPipe's world landmarks are metres about the hips' midpoint with y pointing down; asom's
frames have y up, so each landmark (x, y, z) becomes (x, -y, -z), a half turn about x (the body
stays the same body, not its mirror image). Each landmark's visibility becomes its confidence.

Where the landmarks come from:
  --landmarks FILE   JSON Lines, one frame per line: {"landmarks": [[x, y, z, visibility], ...]}
                     (33 of them, or {"x":, "y":, "z":, "visibility":} objects), optionally with
                     "time_ns" (capture time) and "stream" (else --stream); "-" reads stdin.
  --video FILE       a video through the `mediapipe` package's Pose solution (its model ships
                     with the package; needs `pip install mediapipe opencv-python`).

    python3 mediapipe_bridge.py --video clip.mp4 | asom ingest --source stdin --paced
    python3 mediapipe_bridge.py --landmarks dump.jsonl --marked | asom ingest --source stdin

Without --marked the frames carry no START / END: a continuous stream, which the recognizer cuts
into actions itself. With --marked each stream's first frame starts a sequence and its last
ends it. A model trained on another layout reads these frames when the recognizer is started
with `--accept-layout mediapipe-pose`.
"""

import argparse
import json
import sys
import time

LANDMARKS = 33


def to_asom(landmarks):
    """MediaPipe world landmarks -> (joints with y up, confidences)."""
    if len(landmarks) != LANDMARKS:
        raise ValueError(f"{len(landmarks)} landmarks, MediaPipe Pose has {LANDMARKS}")
    joints, confidence = [], []
    for lm in landmarks:
        if isinstance(lm, dict):
            x, y, z, visibility = lm["x"], lm["y"], lm["z"], lm.get("visibility", 1.0)
        else:
            x, y, z = lm[0], lm[1], lm[2]
            visibility = lm[3] if len(lm) > 3 else 1.0
        joints.append([x, -y, -z])
        confidence.append(min(1.0, max(0.0, float(visibility))))
    return joints, confidence


def from_landmark_lines(source, default_stream):
    """(stream, time_ns, landmarks) per line of a landmark dump."""
    for number, line in enumerate(source, 1):
        if not line.strip():
            continue
        try:
            record = json.loads(line)
            yield record.get("stream", default_stream), record.get("time_ns"), record["landmarks"]
        except (ValueError, KeyError) as e:
            raise ValueError(f"landmarks line {number}: {e}") from None


def from_video(path, stream):
    """(stream, time_ns, landmarks) per frame of a video in which MediaPipe found a person."""
    import cv2  # noqa: PLC0415 (optional dependencies, only for --video)
    import mediapipe as mp  # noqa: PLC0415

    capture = cv2.VideoCapture(path)
    fps = capture.get(cv2.CAP_PROP_FPS) or 30.0
    start = time.time_ns()
    with mp.solutions.pose.Pose(static_image_mode=False) as pose:
        index = 0
        while True:
            ok, image = capture.read()
            if not ok:
                break
            result = pose.process(cv2.cvtColor(image, cv2.COLOR_BGR2RGB))
            if result.pose_world_landmarks is not None:
                lms = [[p.x, p.y, p.z, p.visibility] for p in result.pose_world_landmarks.landmark]
                yield stream, start + int(index * 1e9 / fps), lms
            index += 1


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    src = ap.add_mutually_exclusive_group(required=True)
    src.add_argument("--landmarks", help="JSON Lines of MediaPipe world landmarks ('-': stdin)")
    src.add_argument("--video", help="a video file, read with the mediapipe package")
    ap.add_argument("--stream", type=int, default=1, help="stream id of frames that name none")
    ap.add_argument("--marked", action="store_true", help="START / END each stream (one sequence per stream)")
    args = ap.parse_args()

    if args.landmarks:
        source = sys.stdin if args.landmarks == "-" else open(args.landmarks, encoding="utf-8")
        frames = from_landmark_lines(source, args.stream)
    else:
        frames = from_video(args.video, args.stream)

    # With --marked a stream's last frame is only known when the next stream (or the end)
    # comes: hold one frame back.
    held = None
    out = sys.stdout
    try:
        for stream, time_ns, landmarks in frames:
            joints, confidence = to_asom(landmarks)
            line = {"stream": stream, "layout": "mediapipe-pose", "joints": joints, "confidence": confidence}
            if time_ns is not None:
                line["time_ns"] = int(time_ns)
            if args.marked:
                line["start"] = held is None or held["stream"] != stream
                if held is not None:
                    held["end"] = held["stream"] != stream
                    out.write(json.dumps(held) + "\n")
                held = line
            else:
                out.write(json.dumps(line) + "\n")
        if held is not None:
            held["end"] = True
            out.write(json.dumps(held) + "\n")
        out.flush()
    except ValueError as e:
        print(f"mediapipe_bridge: {e}", file=sys.stderr)
        return 1
    except BrokenPipeError:
        return 0
    return 0


if __name__ == "__main__":
    sys.exit(main())
