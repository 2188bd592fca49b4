"""The asom wire types for Python: SkeletonFrame as a ctypes.Structure (iceoryx2 payload), and
decoders for the bincode-encoded Prediction and SimulatedTrace (docs/wire-format.md)."""

import ctypes
import struct
import zlib

MAX_JOINTS = 70  # version 2 of the frame; version 1 had 33
START, END = 1, 2
# Built-in layouts: name -> (layout_id, joint_count). Joint orders: docs/wire-format.md.
LAYOUTS = {
    "kinect-v1": (1, 20),  # MSR Action3D's file order, mirrored sides
    "kinect-v2": (2, 25),
    "azure-kinect": (3, 32),
    "mediapipe-pose": (4, 33),
    "florence": (5, 15),
    "kinect-v1-sdk": (6, 20),  # the Kinect SDK 1.x order
    "zed-34": (7, 34),  # ZED BODY_34
    "zed-38": (8, 38),  # ZED BODY_38
}
USER_ID_BIT = 0x80000000


def user_layout_id(sides: str, joint_names: list) -> int:
    """The wire id of a layout file's frames (docs/wire-format.md, "Your own layout"); a file
    whose joints and sides are exactly a built-in layout's has the built-in's id instead."""
    text = "asom-layout\nsides " + sides + "\n" + "".join(name + "\n" for name in joint_names)
    return zlib.crc32(text.encode("utf-8")) | USER_ID_BIT
KINDS = ["partial", "final_end", "final_expired", "final_source_stopped", "final_length_cap", "final_segment"]
# Prediction v2: what the stream is doing.
STATES = ["action", "unknown", "no_action"]
MAX_PAYLOAD = 4 << 20


class SkeletonFrame(ctypes.Structure):
    """1,176 bytes, the same layout as the Rust #[repr(C)] struct (asom.SkeletonFrame.v2)."""

    _fields_ = [
        ("stream_id", ctypes.c_uint64),
        ("sequence", ctypes.c_uint64),
        ("capture_time_ns", ctypes.c_uint64),
        ("source_id", ctypes.c_uint64),
        ("body_id", ctypes.c_uint32),
        ("layout_id", ctypes.c_uint32),
        ("joint_count", ctypes.c_uint32),
        ("flags", ctypes.c_uint32),
        ("true_label", ctypes.c_int32),
        ("reserved", ctypes.c_uint32),
        ("positions", (ctypes.c_float * 3) * MAX_JOINTS),
        ("confidence", ctypes.c_float * MAX_JOINTS),
    ]

    @staticmethod
    def type_name() -> str:
        return "asom.SkeletonFrame.v2"


assert ctypes.sizeof(SkeletonFrame) == 1176


class Reader:
    """Reads bincode 2 with fixed-width little-endian integers, refusing what does not fit."""

    def __init__(self, data: bytes):
        if len(data) > MAX_PAYLOAD:
            raise ValueError(f"payload of {len(data)} bytes is over the limit")
        self.data, self.at = data, 0

    def take(self, fmt: str):
        size = struct.calcsize(fmt)
        if self.at + size > len(self.data):
            raise ValueError(f"truncated at byte {self.at}")
        (value,) = struct.unpack_from(fmt, self.data, self.at)
        self.at += size
        return value

    def u32(self): return self.take("<I")
    def i32(self): return self.take("<i")
    def u64(self): return self.take("<Q")
    def f32(self): return self.take("<f")

    def length(self, item_size: int) -> int:
        n = self.u64()
        if n * item_size > len(self.data) - self.at:
            raise ValueError(f"length {n} runs past the payload")
        return n

    def string(self) -> str:
        n = self.length(1)
        raw = self.data[self.at:self.at + n]
        self.at += n
        return raw.decode("utf-8")

    def vec(self, read, item_size: int) -> list:
        return [read() for _ in range(self.length(item_size))]

    def end(self):
        if self.at != len(self.data):
            raise ValueError(f"{len(self.data) - self.at} trailing bytes")


def decode_prediction(data: bytes) -> dict:
    r = Reader(data)
    p = {"stream_id": r.u64(), "body_id": r.u32(), "frame_sequence": r.u64()}
    kind = r.u32()
    if kind >= len(KINDS):
        raise ValueError(f"unknown prediction kind {kind}")
    p["kind"] = KINDS[kind]
    p.update(frames_observed=r.u32(), frames_simulated=r.u32(), simulated_fraction=r.f32(), action=r.u32())
    p["action_name"] = r.string()
    p["scores"] = r.vec(r.f32, 4)
    p.update(true_label=r.i32(), model_id=r.u64(), capture_time_ns=r.u64(), received_time_ns=r.u64(), published_time_ns=r.u64())
    # v2 (asom.Prediction.v2): the stream's state and the segment the prediction belongs to.
    state = r.u32()
    if state >= len(STATES):
        raise ValueError(f"unknown activity state {state}")
    p["state"] = STATES[state]
    p.update(confidence=r.f32(), segment_id=r.u64(), segment_onset_sequence=r.u64(), segment_onset_time_ns=r.u64())
    r.end()
    return p


def decode_trace(data: bytes) -> dict:
    r = Reader(data)
    t = {"stream_id": r.u64(), "frame_sequence": r.u64(), "model_id": r.u64(), "map_rows": r.u32(), "map_cols": r.u32()}
    t["observed"] = r.vec(r.u32, 4)
    t["simulated"] = r.vec(r.u32, 4)
    tag = r.take("<B")
    t["activity"] = r.vec(r.f32, 4) if tag == 1 else None
    if tag not in (0, 1):
        raise ValueError(f"bad option tag {tag}")
    r.end()
    return t


def decode_postures(data: bytes) -> dict:
    """`asom.ModelPostures.v1`: the posture each neuron of a model's first map pictures
    (docs/wire-format.md). `positions[n][j]` is neuron n's joint `joints[j]`, (x, y, z) in the
    body frame: x forward, y towards the left hip, z up."""
    r = Reader(data)
    p = {"model_id": r.u64(), "layout": r.string(), "map_rows": r.u32(), "map_cols": r.u32()}
    p["joints"] = r.vec(r.string, 8)
    p["bones"] = r.vec(lambda: (r.u32(), r.u32()), 8)
    p["neck"] = r.vec(r.u32, 4)
    points = r.vec(lambda: (r.f32(), r.f32(), r.f32()), 12)
    r.end()
    joints, neurons = len(p["joints"]), p["map_rows"] * p["map_cols"]
    if len(points) != neurons * joints:
        raise ValueError(f"{len(points)} points for {neurons} neurons of {joints} joints")
    if any(c >= joints or q >= joints for c, q in p["bones"]) or any(j >= joints for j in p["neck"]):
        raise ValueError("a bone or the neck names a joint beyond those drawn")
    p["positions"] = [points[n * joints:(n + 1) * joints] for n in range(neurons)]
    return p
