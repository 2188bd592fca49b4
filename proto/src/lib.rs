//! The one vocabulary the asom processes share.
//!
//! Data flows one way: a capture process (`asom-ingest`, or your own C++ / Python program)
//! publishes [`SkeletonFrame`]s over iceoryx2 shared memory, or over Zenoh from another
//! machine; the recognizer daemon publishes [`Prediction`]s and [`SimulatedTrace`]s over Zenoh
//! to any number of consumers, and answers status queries with a [`RecognizerStatus`].
//!
//! Everything that crosses a process boundary is defined here, with a byte layout that other
//! languages can decode without Rust: `docs/wire-format.md` is the written contract and the
//! tests in this crate pin it.
//!
//! * [`frame`]: the fixed-size `#[repr(C)]` frame and ingest event, identical on both transports.
//! * [`message`]: predictions, traces and status, serialised with [`codec`].
//! * [`keys`]: Zenoh key expressions and iceoryx2 service names, in one place.

pub mod codec;
pub mod frame;
pub mod keys;
pub mod layout;
pub mod message;
pub mod wide_id;

pub use codec::{decode, encode, DecodeError, WireFormat};
pub use frame::{FrameError, IngestEvent, IngestEventKind, SkeletonFrame, FRAME_BYTES, FRAME_V1_BYTES, HEADER_BYTES, MAX_JOINTS, V1_MAX_JOINTS};
pub use keys::{KeyError, Keys};
pub use layout::LayoutId;
pub use message::{
    ActivityState,
    Counters, ModelInfo, ModelPostures, ModelSwap, Prediction, PredictionKind, RecognizerStatus, SimulatedTrace, StreamStatus,
};

/// Nanoseconds since the Unix epoch, the clock every timestamp on the wire uses.
pub fn now_ns() -> u64 {
    std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map(|d| d.as_nanos() as u64)
        .unwrap_or(0)
}
