//! iceoryx2 payload types and service names of pneuma, versioned; shared by every process.
//!
//! The daemon publishes, the logger and the supervisor attach. Every payload is a fixed-size
//! `#[repr(C)]` struct without heap data ([`iceoryx2::prelude::ZeroCopySend`]), so it lives in
//! shared memory as is. Seven services per axis, all under `pneuma/<axis>/v<SCHEMA_VERSION>/`:
//!
//! | service | pattern | payload | module |
//! |---|---|---|---|
//! | `state` | publish/subscribe, every cycle | [`StateSample`] | [`state`] |
//! | `diagnostics` | publish/subscribe, about 1 Hz | [`Diagnostics`] | [`diagnostics`] |
//! | `events` | publish/subscribe with history | [`EventRecord`] | [`events`] |
//! | `command` | request/response | [`CommandRequest`] / [`CommandResponse`] | [`command`] |
//! | `inputs` | publish/subscribe, every cycle | [`LoopInput`] | [`replay`] |
//! | `keyframes` | publish/subscribe with history, about 1 Hz | [`Keyframe`] | [`replay`] |
//! | `state_ready` | event, after each batch of `state` samples | (none) | [`node`], [`client`] |
//!
//! Versioning, three layers: the schema version is part of every service name (a v1 tool does
//! not find a v2 daemon's services and says so, see [`ShmError::SchemaMismatch`]); each payload
//! carries `schema_version` and receivers refuse a mismatch; and iceoryx2 itself refuses to open
//! a service whose payload type name (`pneuma.StateSample.v1`, ...) or size differs.
//!
//! The iceoryx2 side: [`ShmNode`] is what the daemon's service thread owns (creates every
//! service before the loop, publishes without ever blocking, serves commands); [`ClientNode`] is
//! what the logger and the supervisor use. The synthetic daemon of the tests is the `pneuma-testpub` crate (testpub/).
//!
//! Use iceoryx2 only through this crate (`shm_schema::iceoryx2`): it is built with the
//! `tracing` logger, and a second copy with iceoryx2's default `console` logger would not link.

pub mod client;
pub mod command;
pub mod diagnostics;
pub mod error;
pub mod events;
pub mod names;
pub mod node;
pub mod replay;
mod serde_arrays;
pub mod services;
pub mod state;
pub mod text;

pub use iceoryx2;

pub use client::{
    wait_for_daemon, ClientNode, CommandClient, DiagnosticsSubscriber, EventSubscriber,
    InputSubscriber, KeyframeSubscriber, StateReadyListener, StateSubscriber,
};
pub use command::{
    AdaptationMode, Command, CommandKind, CommandLimits, CommandRequest, CommandResponse,
    DecodeError, GainKey, GainRanges, GainSet, RejectReason, Rejection, Violation,
};
pub use diagnostics::{Diagnostics, LATENCY_BUCKETS};
pub use error::ShmError;
pub use events::{EventKind, EventRecord};
pub use names::{AxisName, ServiceNames, SCHEMA_VERSION};
pub use node::{
    CommandDisposition, PublishStats, ReceivedCommand, ShmNode, ShmNodeOptions, MAX_DEFERRED,
};
pub use replay::{AppliedCommand, Keyframe, KeyframeMessage, LoopInput};
pub use state::{ControlLaw, FaultFlags, MachineState, StateSample};
pub use text::FixedText;

/// CLOCK_MONOTONIC now [ns]: the clock of `StateSample::monotonic_ns` and the diagnostics.
pub fn monotonic_now_ns() -> u64 {
    let mut now = libc::timespec {
        tv_sec: 0,
        tv_nsec: 0,
    };
    // SAFETY: clock_gettime writes into the valid timespec we pass.
    unsafe { libc::clock_gettime(libc::CLOCK_MONOTONIC, &mut now) };
    now.tv_sec as u64 * 1_000_000_000 + now.tv_nsec as u64
}
