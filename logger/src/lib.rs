//! pneuma-logger: records pneuma's shm streams to MCAP, exports CSV, plots.
//!
//! - [`record`]: attaches to an axis's `state`, `diagnostics`, `events`, `inputs` and
//!   `keyframes` services and writes every message to MCAP (the last two make the log
//!   replayable, docs/replay.md; the config of the run goes in as metadata and attachment) ([`mcap_sink`]: JSON messages with a JSON schema per channel, zstd
//!   chunks, rotation by size or time), counting gaps in the cycle numbers ([`gaps`]).
//! - [`export`]: the state channel of an MCAP file as CSV.
//! - [`plot`]: the state channel as a PNG of stacked time plots.
//! - [`remote`] (feature `remote`, on by default): the axis over zenoh (docs/remote.md): the
//!   wire layout the bridge publishes, and `record --remote`, the same recording from another
//!   machine.
//!
//! The logger never holds the daemon back: the daemon's publisher discards (and counts) when
//! the logger's buffer is full instead of waiting, and the logger sees that as a gap.

pub mod export;
pub mod gaps;
pub mod mcap_sink;
pub mod plot;
pub mod record;
#[cfg(feature = "remote")]
pub mod remote;
pub mod schemas;

/// MCAP topic of the state channel of `axis`.
pub fn state_topic(axis: &str) -> String {
    format!("/pneuma/{axis}/state")
}

/// MCAP topic of the diagnostics channel of `axis`.
pub fn diagnostics_topic(axis: &str) -> String {
    format!("/pneuma/{axis}/diagnostics")
}

/// MCAP topic of the events channel of `axis`.
pub fn events_topic(axis: &str) -> String {
    format!("/pneuma/{axis}/events")
}

/// MCAP topic of the loop-inputs channel of `axis` (docs/replay.md).
pub fn inputs_topic(axis: &str) -> String {
    format!("/pneuma/{axis}/inputs")
}

/// MCAP topic of the keyframes channel of `axis` (docs/replay.md).
pub fn keyframes_topic(axis: &str) -> String {
    format!("/pneuma/{axis}/keyframes")
}

/// The failure of a tool on an axis's shared memory (logged first): no daemon on the axis
/// (within `--wait`) or no answer is unavailable (exit 3), as for every pneuma binary; a
/// `--remote` endpoint or name zenoh refuses is bad input (exit 2); the rest a runtime failure.
pub fn shm_failure(error: anyhow::Error) -> pneuma_cli::Failure {
    tracing::error!("{error:#}");
    let unavailable = matches!(
        error.downcast_ref::<shm_schema::ShmError>(),
        Some(shm_schema::ShmError::DaemonNotRunning { .. } | shm_schema::ShmError::Timeout { .. })
    ) || remote_is_unavailable(&error);
    if remote_is_bad_input(&error) {
        pneuma_cli::Failure::bad_input(error)
    } else if unavailable {
        pneuma_cli::Failure::unavailable(error)
    } else {
        pneuma_cli::Failure::runtime(error)
    }
}

#[cfg(feature = "remote")]
use remote::{is_bad_input as remote_is_bad_input, is_unavailable as remote_is_unavailable};

#[cfg(not(feature = "remote"))]
fn remote_is_unavailable(_: &anyhow::Error) -> bool {
    false
}

#[cfg(not(feature = "remote"))]
fn remote_is_bad_input(_: &anyhow::Error) -> bool {
    false
}
