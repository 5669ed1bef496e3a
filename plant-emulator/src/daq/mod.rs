//! The reference DAQ firmware: the plant as a CANopen-style DAQ node on the bus (`pneuma-plant
//! serve`), a pure state machine over the plant, its sensors and the DAQ protocol of
//! `io-drivers/pneuma-daq.dbc` (docs/design.md#the-can-protocol). No sockets, no clock: the
//! caller passes each received frame and the wall time to [`DaqNode::on_frame`], calls
//! [`DaqNode::on_tick`] for timed work (heartbeat, delayed frames) and, in realtime mode,
//! [`DaqNode::advance_wall_clock`]; each returns the [`Actions`] to carry out (frames to send,
//! a finished trace row). The binary's `serve` module is the imperative shell around it.
//!
//! # Node behaviour (CiA 301 style)
//! - Boot and NMT (`node/nmt.rs`): boot-up message (heartbeat with state 0x00), then
//!   pre-operational (or operational at once with `start_operational`); a heartbeat with the
//!   NMT state every `heartbeat_interval_s` of wall time (default 100 ms).
//! - SYNC (E2E-checked: length, counter 1..=240): the sample instant ([`clock`]); in
//!   operational the node answers TPDO1 and TPDO2 (`node/tpdo.rs`).
//! - RPDO1 and its deadline, the safe state (`node/safety.rs`, docs/design.md#safety-state-machine).
//! - Faults ([`fault_spec`], [`fault_control`], [`schedule`]) switch on at their start in node
//!   time, or at run time by the fault control frame or [`DaqNode::switch_fault_on`].
//!
//! # Trace
//! Each valid SYNC's sampled state becomes a [`TraceRow`] (the columns of
//! [`crate::offline::CSV_HEADER`]) once the command applied after it is known: at the next
//! SYNC, or at [`DaqNode::finish`]. In sync-stepped mode the trace equals `pneuma-plant
//! offline`'s rows for the same command sequence.
//!
//! # Modules
//! - [`node`]: [`DaqNode`] (state, entry points, frame dispatch) and, in its child modules,
//!   what each frame does: NMT and boot-up, the SYNC and the wall clock, RPDO1 with its
//!   deadline and the latched safe state, TPDO1/TPDO2 with the five frame faults (one function
//!   each), faults switched on and off;
//! - [`settings`][]: [`NodeSettings`];
//! - [`clock`]: [`ClockMode`] and the sync-stepped period;
//! - [`fault_spec`]: [`FaultKind`], [`FaultSpec`] and the `--fault` SPEC grammar;
//! - [`fault_control`]: the fault control frame and the typed kind codes [`FaultCode`];
//! - [`schedule`]: the fault schedule;
//! - [`actions`]: [`Actions`] and [`TraceRow`]; [`summary`]: [`NodeSummary`];
//! - [`serve_config`]: the serve config file (`[daq]` + the plant).
//!
//! Layering (no import circles): `node` imports everything below it; its child modules import
//! `node` and below; nothing below imports `node`.

pub mod actions;
pub mod clock;
pub mod fault_control;
pub mod fault_spec;
pub mod node;
pub mod schedule;
pub mod serve_config;
pub mod settings;
pub mod summary;

#[cfg(test)]
mod tests;

pub use actions::{Actions, TraceRow, MAX_ACTION_FRAMES, MAX_DELAYED_FRAMES};
pub use clock::ClockMode;
pub use fault_control::{
    fault_control_cob_id, FaultCode, FaultControl, FaultControlError, FAULT_CONTROL_BASE,
    FAULT_OP_CLEAR_ALL, FAULT_OP_OFF, FAULT_OP_ON,
};
pub use fault_spec::{parse_duration_s, FaultKind, FaultSpec, FaultSpecError, MAX_TPDO_DELAY_S};
pub use node::DaqNode;
pub use serve_config::{DaqConfig, ServeConfig, ServeConfigError};
pub use settings::NodeSettings;
pub use summary::{nmt_name, FaultActivation, FaultEffects, NodeSummary, RejectCounts};

/// Nanoseconds per second.
const NS_PER_S: f64 = 1e9;
