//! A live web dashboard over Zenoh.
//!
//! It subscribes to the recognizers' keys like any other consumer and serves one page: the
//! live streams; per stream the predicted intended action, per-class scores over time and the
//! observed fraction; the A-SOM map with the observed winner trajectory and the internally
//! simulated continuation; each recognizer's health from its liveliness token and status
//! queryable. The browser polls a JSON snapshot at display rate (four times a second), never
//! per frame, so the page keeps up however many streams the recognizers serve.
//!
//! Three rooms, kept apart on purpose: [`state`] aggregates without transport or clock (its
//! tests need neither a socket nor a timer), [`http`] routes requests without a socket, and
//! [`service`] is the thin part that wires Zenoh and a listening socket to both. A new input
//! or panel lands in one room.
//!
//! The `cli` feature (on by default) derives [`DashboardArgs`]'s command-line flags with clap and
//! builds the `asom-dashboard` binary; a program embedding the service without it fills the settings
//! itself.

pub mod http;
pub mod service;
pub mod state;

pub use service::{run, DashboardArgs};
pub use state::{Dashboard, DashboardConfig, Snapshot};
