"""Publishes skeleton frames to an asom recognizer over iceoryx2 shared memory (iceoryx2 from
PyPI), the way a Python capture process would: one START..END sequence per stream of a simple
procedural figure raising and lowering both arms (Kinect v1 joint order).

    python3 publisher.py --prefix-iceoryx asom_demo --stream 5 --frames 40
"""

import argparse
import math
import sys
import time

import iceoryx2 as iox2

from asom_wire import END, LAYOUTS, START, SkeletonFrame

# Kinect v1 joints (MSR Action3D order) of a standing figure, metres, camera space.
REST = [
    (-0.18, 0.45, 2.5), (0.18, 0.45, 2.5), (0.0, 0.5, 2.5), (0.0, 0.2, 2.5), (-0.1, 0.0, 2.5),
    (0.1, 0.0, 2.5), (0.0, 0.02, 2.52), (-0.22, 0.2, 2.5), (0.22, 0.2, 2.5), (-0.24, -0.05, 2.5),
    (0.24, -0.05, 2.5), (-0.25, -0.12, 2.5), (0.25, -0.12, 2.5), (-0.1, -0.45, 2.5), (0.1, -0.45, 2.5),
    (-0.1, -0.85, 2.5), (0.1, -0.85, 2.5), (-0.1, -0.9, 2.4), (0.1, -0.9, 2.4), (0.0, 0.7, 2.5),
]


def pose(t: float):
    """Both arms swing up to the side and back (t in [0, 1])."""
    lift = math.sin(math.pi * t) * 2.4  # shoulder elevation in radians
    joints = [list(p) for p in REST]
    for shoulder, elbow, wrist, hand, side in ((0, 7, 9, 11, -1), (1, 8, 10, 12, 1)):
        sx, sy, sz = REST[shoulder]
        for joint, length in ((elbow, 0.27), (wrist, 0.52), (hand, 0.6)):
            joints[joint] = [sx + side * length * math.sin(lift), sy - length * math.cos(lift), sz]
    return joints


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--prefix-iceoryx", default=None, help="iceoryx2 file prefix (the recognizer's --iceoryx-prefix)")
    ap.add_argument("--service", default="asom/frames")
    ap.add_argument("--stream", type=int, default=1)
    ap.add_argument("--frames", type=int, default=40)
    ap.add_argument("--fps", type=float, default=30.0)
    args = ap.parse_args()

    iox2.set_log_level_from_env_or(iox2.LogLevel.Warn)
    config = iox2.config.default()
    if args.prefix_iceoryx:
        config.global_cfg.prefix = iox2.FileName.new(args.prefix_iceoryx)
    node = iox2.NodeBuilder.new().config(config).create(iox2.ServiceType.Ipc)
    # The recognizer created the service with its settings; we only open it.
    service = node.service_builder(iox2.ServiceName.new(args.service)).publish_subscribe(SkeletonFrame).open()
    publisher = service.publisher_builder().create()
    # After each send, tell the recognizer there is something to read: it sleeps until told
    # (a publisher that does not notify is still read, up to 5 ms late).
    wake = node.service_builder(iox2.ServiceName.new(args.service + "-ready")).event().open()
    notifier = wake.notifier_builder().create()

    layout_id, joint_count = LAYOUTS["kinect-v1"]
    source_id = (time.time_ns() ^ 0x5EED) | 1
    for i in range(args.frames):
        frame = SkeletonFrame()
        frame.stream_id = args.stream
        frame.sequence = i
        frame.capture_time_ns = time.time_ns()
        frame.source_id = source_id
        frame.layout_id = layout_id
        frame.joint_count = joint_count
        frame.flags = (START if i == 0 else 0) | (END if i == args.frames - 1 else 0)
        frame.true_label = -1
        for j, p in enumerate(pose(i / (args.frames - 1))):
            frame.positions[j][0], frame.positions[j][1], frame.positions[j][2] = p
        for j in range(joint_count):
            frame.confidence[j] = 1.0
        publisher.send_copy(frame)
        notifier.notify()
        time.sleep(1.0 / args.fps)
    print(f"sent {args.frames} frames on stream {args.stream}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
