//! The skeleton frame and the ingest event: fixed-size `#[repr(C)]` records that travel as they
//! are through iceoryx2 shared memory, and as the same 1,176 little-endian bytes over Zenoh
//! (where the 584-byte records of version 1, 33 joint slots, are still read).

use iceoryx2::prelude::*;

use crate::layout::LayoutId;

/// Joint capacity of a frame: enough for ZED body tracking's largest format (BODY_70, as a
/// layout file), ZED 38 and 34, MediaPipe Pose (33), Azure Kinect (32), Kinect v2 (25) and
/// Kinect v1 (20). Slots past `joint_count` are ignored. Version 1 of the frame had 33.
pub const MAX_JOINTS: usize = 70;

/// Joint slots of a version 1 frame (`asom.SkeletonFrame.v1`).
pub const V1_MAX_JOINTS: usize = 33;

/// The bit a layout file's derived layout id has set (built-in ids are small numbers).
pub const USER_LAYOUT_BIT: u32 = 0x8000_0000;

/// Size of a [`SkeletonFrame`] in bytes, in memory and on the wire.
pub const FRAME_BYTES: usize = HEADER_BYTES + 16 * MAX_JOINTS;

/// Size of a version 1 frame on the wire; [`SkeletonFrame::from_bytes`] still reads it.
pub const FRAME_V1_BYTES: usize = HEADER_BYTES + 16 * V1_MAX_JOINTS;

/// The fields before `positions`.
pub const HEADER_BYTES: usize = 56;

/// Size of an [`IngestEvent`] in bytes.
pub const INGEST_EVENT_BYTES: usize = 24;

/// One skeleton observation of one body.
///
/// Field order, sizes and offsets are the wire format (`docs/wire-format.md`); the layout has
/// no padding, so a C struct or a Python `ctypes.Structure` with the same fields matches it.
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend)]
#[type_name("asom.SkeletonFrame.v2")]
#[repr(C)]
pub struct SkeletonFrame {
    /// Which stream (camera x body, chosen by the capture side) this frame belongs to.
    pub stream_id: u64,
    /// Frame number within the stream, increasing by one per frame.
    pub sequence: u64,
    /// When the frame was captured, nanoseconds since the Unix epoch.
    pub capture_time_ns: u64,
    /// Identifies the capture process run that sent it (random per run).
    pub source_id: u64,
    /// The tracker's body id.
    pub body_id: u32,
    /// A built-in [`LayoutId`], or a user layout file's derived id (top bit set).
    pub layout_id: u32,
    /// How many leading entries of `positions` and `confidence` are in use.
    pub joint_count: u32,
    /// [`SkeletonFrame::START`] and [`SkeletonFrame::END`] bits.
    pub flags: u32,
    /// Ground truth from a labelled replay, for scoring only; -1 when unknown. The recognizer
    /// never uses it to decide.
    pub true_label: i32,
    /// Must be zero.
    pub reserved: u32,
    /// Joint positions in metres, in the layout's joint order.
    pub positions: [[f32; 3]; MAX_JOINTS],
    /// Tracker confidence per joint in [0, 1] (1 when the tracker gives none).
    pub confidence: [f32; MAX_JOINTS],
}

/// Why a frame was rejected. [`FrameError::code`] is the counter name the recognizer reports.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum FrameError {
    #[error("frame is {got} bytes, expected {expected} (or {FRAME_V1_BYTES}, version 1)")]
    Length { expected: usize, got: usize },
    #[error("layout id {0} is neither a built-in layout's nor a layout file's (top bit set)")]
    UnknownLayout(u32),
    #[error("layout {layout} has {expected} joints but the frame says {got}")]
    JointCount { layout: String, expected: usize, got: u32 },
    #[error("joint_count {0} is outside 1..={MAX_JOINTS}")]
    JointCapacity(u32),
    #[error("every joint is at (0, 0, 0): the tracker lost the body")]
    NotTracked,
    #[error("joint {joint} coordinate {axis} is not finite")]
    NonFinite { joint: usize, axis: usize },
    #[error("joint {joint} confidence {value} is outside [0, 1]")]
    Confidence { joint: usize, value: f32 },
    #[error("unknown flag bits {0:#x}")]
    UnknownFlags(u32),
    #[error("reserved field is {0}, must be 0")]
    Reserved(u32),
}

impl FrameError {
    /// A short stable name, used as a counter key.
    pub fn code(&self) -> &'static str {
        match self {
            FrameError::Length { .. } => "bad_length",
            FrameError::UnknownLayout(_) => "unknown_layout",
            FrameError::JointCount { .. } => "wrong_joint_count",
            FrameError::JointCapacity(_) => "wrong_joint_count",
            FrameError::NotTracked => "not_tracked",
            FrameError::NonFinite { .. } => "non_finite",
            FrameError::Confidence { .. } => "bad_confidence",
            FrameError::UnknownFlags(_) => "unknown_flags",
            FrameError::Reserved(_) => "reserved_set",
        }
    }
}

impl SkeletonFrame {
    /// The first frame of a sequence: the recognizer starts the stream afresh.
    pub const START: u32 = 1;
    /// The last frame of a sequence: the recognizer publishes a final recognition.
    pub const END: u32 = 2;
    const KNOWN_FLAGS: u32 = Self::START | Self::END;

    /// An empty frame of a built-in layout (all joints at the origin, confidence 1).
    pub fn new(stream_id: u64, sequence: u64, layout: LayoutId) -> Self {
        Self::of_layout(stream_id, sequence, layout as u32, layout.joint_count() as u32)
    }

    /// An empty frame of any layout, built-in or a user file's, by its id and joint count.
    pub fn of_layout(stream_id: u64, sequence: u64, layout_id: u32, joint_count: u32) -> Self {
        SkeletonFrame {
            stream_id,
            sequence,
            capture_time_ns: 0,
            source_id: 0,
            body_id: 0,
            layout_id,
            joint_count,
            flags: 0,
            true_label: -1,
            reserved: 0,
            positions: [[0.0; 3]; MAX_JOINTS],
            confidence: [1.0; MAX_JOINTS],
        }
    }

    pub fn is_start(&self) -> bool {
        self.flags & Self::START != 0
    }

    pub fn is_end(&self) -> bool {
        self.flags & Self::END != 0
    }

    /// The joints in use.
    pub fn joints(&self) -> &[[f32; 3]] {
        &self.positions[..(self.joint_count as usize).min(MAX_JOINTS)]
    }

    /// Checks everything that can be checked without a model: a layout id, a joint count that
    /// fits (a built-in layout's exactly), finite coordinates, not every joint at the origin
    /// (trackers send that for a lost body), confidences in [0, 1], known flags. Returns the
    /// layout id; whether a model reads that layout is the recognizer's to check.
    pub fn validate(&self) -> Result<u32, FrameError> {
        if let Some(layout) = LayoutId::from_u32(self.layout_id) {
            if self.joint_count as usize != layout.joint_count() {
                return Err(FrameError::JointCount { layout: layout.name().into(), expected: layout.joint_count(), got: self.joint_count });
            }
        } else if self.layout_id & USER_LAYOUT_BIT == 0 {
            return Err(FrameError::UnknownLayout(self.layout_id));
        } else if self.joint_count == 0 || self.joint_count as usize > MAX_JOINTS {
            return Err(FrameError::JointCapacity(self.joint_count));
        }
        if self.flags & !Self::KNOWN_FLAGS != 0 {
            return Err(FrameError::UnknownFlags(self.flags & !Self::KNOWN_FLAGS));
        }
        if self.reserved != 0 {
            return Err(FrameError::Reserved(self.reserved));
        }
        for (joint, p) in self.joints().iter().enumerate() {
            if let Some(axis) = p.iter().position(|v| !v.is_finite()) {
                return Err(FrameError::NonFinite { joint, axis });
            }
        }
        if self.joints().iter().all(|p| *p == [0.0; 3]) {
            return Err(FrameError::NotTracked);
        }
        for (joint, &value) in self.confidence[..self.joint_count as usize].iter().enumerate() {
            if !(0.0..=1.0).contains(&value) {
                return Err(FrameError::Confidence { joint, value });
            }
        }
        Ok(self.layout_id)
    }

    /// The wire bytes: the struct's memory image on a little-endian machine.
    pub fn to_bytes(&self) -> [u8; FRAME_BYTES] {
        let mut out = [0u8; FRAME_BYTES];
        let mut w = Writer { out: &mut out, at: 0 };
        w.put(&self.stream_id.to_le_bytes());
        w.put(&self.sequence.to_le_bytes());
        w.put(&self.capture_time_ns.to_le_bytes());
        w.put(&self.source_id.to_le_bytes());
        w.put(&self.body_id.to_le_bytes());
        w.put(&self.layout_id.to_le_bytes());
        w.put(&self.joint_count.to_le_bytes());
        w.put(&self.flags.to_le_bytes());
        w.put(&self.true_label.to_le_bytes());
        w.put(&self.reserved.to_le_bytes());
        for p in &self.positions {
            for v in p {
                w.put(&v.to_le_bytes());
            }
        }
        for v in &self.confidence {
            w.put(&v.to_le_bytes());
        }
        debug_assert_eq!(w.at, FRAME_BYTES);
        out
    }

    /// Parses wire bytes: a version 2 record, or a version 1 one (33 joint slots, the rest
    /// read as unused). Only the length, and a version 1 record's joint count against its
    /// slots, are checked here; call [`SkeletonFrame::validate`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, FrameError> {
        let slots = match bytes.len() {
            FRAME_BYTES => MAX_JOINTS,
            FRAME_V1_BYTES => V1_MAX_JOINTS,
            got => return Err(FrameError::Length { expected: FRAME_BYTES, got }),
        };
        let mut r = Reader { bytes, at: 0 };
        let mut frame = SkeletonFrame {
            stream_id: r.u64(),
            sequence: r.u64(),
            capture_time_ns: r.u64(),
            source_id: r.u64(),
            body_id: r.u32(),
            layout_id: r.u32(),
            joint_count: r.u32(),
            flags: r.u32(),
            true_label: r.u32() as i32,
            reserved: r.u32(),
            positions: [[0.0; 3]; MAX_JOINTS],
            confidence: [0.0; MAX_JOINTS],
        };
        if slots == V1_MAX_JOINTS && frame.joint_count as usize > slots {
            // A version 1 record has no room for more joints than its slots.
            return Err(FrameError::JointCapacity(frame.joint_count));
        }
        for p in frame.positions[..slots].iter_mut() {
            for v in p.iter_mut() {
                *v = f32::from_bits(r.u32());
            }
        }
        for v in frame.confidence[..slots].iter_mut() {
            *v = f32::from_bits(r.u32());
        }
        Ok(frame)
    }
}

/// What an ingest process announces on the control service.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum IngestEventKind {
    Started,
    Stopped,
}

/// "A capture source started / stopped": lets the recognizer close a source's open streams
/// at once instead of waiting for them to expire.
#[derive(Debug, Clone, Copy, PartialEq, Eq, ZeroCopySend)]
#[type_name("asom.IngestEvent.v1")]
#[repr(C)]
pub struct IngestEvent {
    pub source_id: u64,
    pub time_ns: u64,
    pub pid: u32,
    /// 1 started, 2 stopped.
    pub kind: u32,
}

impl IngestEvent {
    pub fn new(source_id: u64, kind: IngestEventKind) -> Self {
        IngestEvent {
            source_id,
            time_ns: crate::now_ns(),
            pid: std::process::id(),
            kind: match kind {
                IngestEventKind::Started => 1,
                IngestEventKind::Stopped => 2,
            },
        }
    }

    pub fn kind(&self) -> Option<IngestEventKind> {
        match self.kind {
            1 => Some(IngestEventKind::Started),
            2 => Some(IngestEventKind::Stopped),
            _ => None,
        }
    }
}

struct Writer<'a> {
    out: &'a mut [u8],
    at: usize,
}

impl Writer<'_> {
    fn put(&mut self, bytes: &[u8]) {
        self.out[self.at..self.at + bytes.len()].copy_from_slice(bytes);
        self.at += bytes.len();
    }
}

struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl Reader<'_> {
    // Callers check the total length first, so these slices are in bounds.
    fn take<const N: usize>(&mut self) -> [u8; N] {
        let mut out = [0u8; N];
        out.copy_from_slice(&self.bytes[self.at..self.at + N]);
        self.at += N;
        out
    }

    fn u64(&mut self) -> u64 {
        u64::from_le_bytes(self.take())
    }

    fn u32(&mut self) -> u32 {
        u32::from_le_bytes(self.take())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::mem::{offset_of, size_of};

    #[test]
    fn layout_is_the_documented_one() {
        assert_eq!(size_of::<SkeletonFrame>(), FRAME_BYTES);
        assert_eq!(std::mem::align_of::<SkeletonFrame>(), 8);
        let offsets = [
            offset_of!(SkeletonFrame, stream_id),
            offset_of!(SkeletonFrame, sequence),
            offset_of!(SkeletonFrame, capture_time_ns),
            offset_of!(SkeletonFrame, source_id),
            offset_of!(SkeletonFrame, body_id),
            offset_of!(SkeletonFrame, layout_id),
            offset_of!(SkeletonFrame, joint_count),
            offset_of!(SkeletonFrame, flags),
            offset_of!(SkeletonFrame, true_label),
            offset_of!(SkeletonFrame, reserved),
            offset_of!(SkeletonFrame, positions),
            offset_of!(SkeletonFrame, confidence),
        ];
        assert_eq!(offsets, [0, 8, 16, 24, 32, 36, 40, 44, 48, 52, 56, 896]);
        assert_eq!(FRAME_BYTES, 1176);
        assert_eq!(FRAME_V1_BYTES, 584);
        assert_eq!(size_of::<IngestEvent>(), INGEST_EVENT_BYTES);
        assert_eq!(
            [offset_of!(IngestEvent, source_id), offset_of!(IngestEvent, time_ns), offset_of!(IngestEvent, pid), offset_of!(IngestEvent, kind)],
            [0, 8, 16, 20]
        );
    }

    fn sample() -> SkeletonFrame {
        let mut f = SkeletonFrame::new(7, 42, LayoutId::KinectV1);
        f.capture_time_ns = 1_700_000_000_123_456_789;
        f.source_id = 0xdead_beef;
        f.body_id = 3;
        f.flags = SkeletonFrame::START;
        f.true_label = 4;
        for (j, p) in f.positions.iter_mut().enumerate().take(20) {
            *p = [j as f32 * 0.1, -(j as f32), 2.5];
        }
        f.confidence[5] = 0.25;
        f
    }

    #[test]
    fn bytes_round_trip_and_match_the_memory_image() {
        let f = sample();
        let bytes = f.to_bytes();
        assert_eq!(SkeletonFrame::from_bytes(&bytes).unwrap(), f);
        // Pinned offsets, as a C or Python reader sees them.
        assert_eq!(&bytes[0..8], &7u64.to_le_bytes());
        assert_eq!(&bytes[8..16], &42u64.to_le_bytes());
        assert_eq!(&bytes[36..40], &1u32.to_le_bytes());
        assert_eq!(&bytes[40..44], &20u32.to_le_bytes());
        assert_eq!(&bytes[48..52], &4i32.to_le_bytes());
        let joint1_y = 56 + 12 + 4;
        assert_eq!(&bytes[joint1_y..joint1_y + 4], &(-1.0f32).to_le_bytes());
        assert_eq!(&bytes[896 + 20..896 + 24], &0.25f32.to_le_bytes());
        #[cfg(target_endian = "little")]
        {
            // SAFETY: SkeletonFrame is repr(C) plain data without padding (checked above).
            let image = unsafe { std::slice::from_raw_parts(&f as *const SkeletonFrame as *const u8, FRAME_BYTES) };
            assert_eq!(image, &bytes[..]);
        }
    }

    #[test]
    fn the_worked_example_of_docs_wire_format_is_these_bytes() {
        let hex = |text: &str| -> Vec<u8> { text.split_whitespace().map(|b| u8::from_str_radix(b, 16).unwrap()).collect() };
        let bytes = sample().to_bytes();
        let header = hex(
            "07 00 00 00 00 00 00 00 2a 00 00 00 00 00 00 00 15 cd 85 3d fe 9c 97 17 ef be ad de 00 00 00 00 \
             03 00 00 00 01 00 00 00 14 00 00 00 01 00 00 00 04 00 00 00 00 00 00 00",
        );
        assert_eq!(&bytes[..56], &header[..]);
        assert_eq!(&bytes[68..80], &hex("cd cc cc 3d 00 00 80 bf 00 00 20 40")[..]);
    }

    #[test]
    fn a_version_1_record_reads_as_the_same_frame() {
        // A v1 record: the same header, then positions and confidences of 33 slots.
        let f = sample();
        let v2 = f.to_bytes();
        let mut v1 = v2[..HEADER_BYTES].to_vec();
        v1.extend_from_slice(&v2[HEADER_BYTES..HEADER_BYTES + 12 * V1_MAX_JOINTS]);
        v1.extend_from_slice(&v2[896..896 + 4 * V1_MAX_JOINTS]);
        assert_eq!(v1.len(), FRAME_V1_BYTES);
        let read = SkeletonFrame::from_bytes(&v1).unwrap();
        assert_eq!(read.joints(), f.joints());
        assert_eq!(read.confidence[..20], f.confidence[..20]);
        assert_eq!((read.stream_id, read.sequence, read.layout_id, read.flags, read.true_label), (7, 42, 1, SkeletonFrame::START, 4));
        assert_eq!(read.validate(), Ok(LayoutId::KinectV1 as u32));
        // More joints than a v1 record has slots for.
        v1[40..44].copy_from_slice(&34u32.to_le_bytes());
        assert_eq!(SkeletonFrame::from_bytes(&v1), Err(FrameError::JointCapacity(34)));
    }

    #[test]
    fn wrong_lengths_are_rejected() {
        let bytes = sample().to_bytes();
        for len in [0, 1, FRAME_V1_BYTES - 1, FRAME_V1_BYTES + 1, FRAME_BYTES - 1, FRAME_BYTES + 1] {
            let mut v = bytes.to_vec();
            v.resize(len, 0);
            assert_eq!(SkeletonFrame::from_bytes(&v), Err(FrameError::Length { expected: FRAME_BYTES, got: len }));
        }
    }

    #[test]
    fn validation_names_what_is_wrong() {
        assert_eq!(sample().validate(), Ok(LayoutId::KinectV1 as u32));
        let mut f = sample();
        f.layout_id = 0;
        assert_eq!(f.validate().unwrap_err().code(), "unknown_layout");
        f.layout_id = 99;
        assert_eq!(f.validate().unwrap_err().code(), "unknown_layout");
        // A user layout's id: any joint count that fits.
        let mut f = sample();
        f.layout_id = 0x8000_1234;
        f.joint_count = 17;
        assert_eq!(f.validate(), Ok(0x8000_1234));
        f.joint_count = 70;
        assert_eq!(f.validate(), Ok(0x8000_1234));
        f.joint_count = 71;
        assert_eq!(f.validate(), Err(FrameError::JointCapacity(71)));
        // A lost body: every joint at the origin.
        let mut f = sample();
        f.positions = [[0.0; 3]; MAX_JOINTS];
        assert_eq!(f.validate().unwrap_err().code(), "not_tracked");
        let mut f = sample();
        f.joint_count = 25;
        assert_eq!(f.validate(), Err(FrameError::JointCount { layout: "kinect-v1".into(), expected: 20, got: 25 }));
        let mut f = sample();
        f.positions[3][2] = f32::NAN;
        assert_eq!(f.validate(), Err(FrameError::NonFinite { joint: 3, axis: 2 }));
        let mut f = sample();
        f.positions[19][0] = f32::INFINITY;
        assert_eq!(f.validate(), Err(FrameError::NonFinite { joint: 19, axis: 0 }));
        // Unused slots may hold anything.
        let mut f = sample();
        f.positions[25][0] = f32::NAN;
        f.confidence[30] = -4.0;
        assert!(f.validate().is_ok());
        let mut f = sample();
        f.confidence[2] = 1.5;
        assert_eq!(f.validate().unwrap_err().code(), "bad_confidence");
        let mut f = sample();
        f.flags = 8;
        assert_eq!(f.validate(), Err(FrameError::UnknownFlags(8)));
        let mut f = sample();
        f.reserved = 1;
        assert_eq!(f.validate().unwrap_err().code(), "reserved_set");
    }
}
