//! Record, replay, what-if (docs/replay.md): the loop's inputs and keyframes as the daemon
//! publishes them ([`record`]), and `pneumad replay`, which feeds a log's inputs back through
//! the same [`crate::control_loop::ControlLoop`] with a replay port and clock.

pub mod capture;
pub mod closed_loop;
pub mod engine;
pub mod log;
pub mod output;
pub mod port;
pub mod record;

pub use engine::{replay, Replay, ReplayError, ReplayOptions, ReplayRow, ReplaySummary};
pub use log::{LogError, RunLog};
pub use port::{ReplayClock, ReplayDaq};
