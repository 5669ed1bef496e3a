//! The `events` service: state changes, faults and command outcomes, numbered, with a history
//! so that a late supervisor still sees the recent ones.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::names::SCHEMA_VERSION;
use crate::text::FixedText;

/// What an [`EventRecord`] reports. `code` and `detail` depend on it (see each variant).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum EventKind {
    /// State machine transition: `code` = new [`crate::MachineState`], `detail` = old one.
    StateChange = 1,
    /// Fault raised: `code` = the [`crate::FaultFlags`] bits newly set.
    FaultRaised = 2,
    /// Faults cleared by a reset: `code` = the bits cleared.
    FaultCleared = 3,
    /// Command accepted: `code` = [`crate::CommandKind`].
    CommandAccepted = 4,
    /// Command rejected: `code` = [`crate::CommandKind`], `detail` = [`crate::RejectReason`].
    CommandRejected = 5,
    /// Free-form information (start, stop, configuration).
    Info = 6,
}

impl EventKind {
    /// The kind with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        [
            Self::StateChange,
            Self::FaultRaised,
            Self::FaultCleared,
            Self::CommandAccepted,
            Self::CommandRejected,
            Self::Info,
        ]
        .into_iter()
        .find(|kind| *kind as u32 == code)
    }

    /// Short name, e.g. `state_change`.
    pub fn name(self) -> &'static str {
        match self {
            Self::StateChange => "state_change",
            Self::FaultRaised => "fault_raised",
            Self::FaultCleared => "fault_cleared",
            Self::CommandAccepted => "command_accepted",
            Self::CommandRejected => "command_rejected",
            Self::Info => "info",
        }
    }
}

/// One event.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.EventRecord.v1")]
pub struct EventRecord {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// [`EventKind`] code.
    pub kind: u32,
    /// Sequence number, +1 per event since the daemon's start (gaps mean lost events).
    pub sequence: u64,
    /// Cycle number at which it happened.
    pub cycle: u64,
    /// CLOCK_MONOTONIC when it happened [ns].
    pub monotonic_ns: u64,
    /// Controller time when it happened [s].
    pub t_s: f64,
    /// Kind-specific code (see [`EventKind`]).
    pub code: u32,
    /// Kind-specific detail (see [`EventKind`]).
    pub detail: u32,
    /// Human-readable description.
    pub text: FixedText,
}

impl Default for EventRecord {
    fn default() -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            kind: EventKind::Info as u32,
            sequence: 0,
            cycle: 0,
            monotonic_ns: 0,
            t_s: 0.0,
            code: 0,
            detail: 0,
            text: FixedText::EMPTY,
        }
    }
}

impl EventRecord {
    /// The decoded kind, `None` for an unknown code.
    pub fn event_kind(&self) -> Option<EventKind> {
        EventKind::from_code(self.kind)
    }
}
