//! [`ShmError`]: what can go wrong attaching to, publishing on or receiving from the services.

use crate::names::AxisName;

/// An error of the shared-memory layer. iceoryx2's own error values are kept as text (their
/// types differ per operation); the variants here are the cases callers act on.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum ShmError {
    /// No daemon serves this axis (its services do not exist, or nobody publishes on them).
    #[error("daemon not running: no publisher on pneuma/{axis}/ (schema v{expected})", expected = crate::SCHEMA_VERSION)]
    DaemonNotRunning {
        /// The axis looked for.
        axis: AxisName,
    },
    /// The axis is served, but with another schema version than this program's.
    #[error(
        "schema version mismatch on axis {axis}: the daemon publishes schema v{found:?}, this program speaks v{expected}; use tools of the same release"
    )]
    SchemaMismatch {
        /// The axis.
        axis: AxisName,
        /// Versions found in service names under `pneuma/<axis>/`.
        found: Vec<u32>,
        /// This crate's version.
        expected: u32,
    },
    /// A received payload carries another schema version than expected.
    #[error("received a {payload} with schema version {got}, expected {expected}")]
    PayloadVersion {
        /// Payload type.
        payload: &'static str,
        /// Version in the payload.
        got: u32,
        /// This crate's version.
        expected: u32,
    },
    /// Another daemon already publishes on this axis.
    #[error("axis {axis} is already served by another running daemon")]
    AlreadyServed {
        /// The axis.
        axis: AxisName,
    },
    /// The shm files or iceoryx2's directories belong to another user.
    #[error(
        "permission denied on {resource}: run as the daemon's user (the `pneuma` user, e.g. `sudo -u pneuma ...`; see the supervisor's README)"
    )]
    PermissionDenied {
        /// The service name or directory refused.
        resource: String,
    },
    /// No answer within the timeout.
    #[error("no answer from the daemon within {timeout_ms} ms")]
    Timeout {
        /// The timeout [ms].
        timeout_ms: u64,
    },
    /// Any other iceoryx2 failure, with the operation and iceoryx2's error.
    #[error("{operation} failed: {detail}")]
    Iceoryx {
        /// What was being done, e.g. `open service pneuma/axis0/v2/state`.
        operation: String,
        /// iceoryx2's error value.
        detail: String,
    },
}

impl ShmError {
    /// An [`ShmError::Iceoryx`] for `operation` failing with `error`.
    pub fn iceoryx(operation: impl Into<String>, error: impl std::fmt::Debug) -> Self {
        Self::Iceoryx {
            operation: operation.into(),
            detail: format!("{error:?}"),
        }
    }

    /// Whether the error means "no daemon (yet)": waiting and retrying makes sense.
    pub fn is_daemon_not_running(&self) -> bool {
        matches!(self, Self::DaemonNotRunning { .. })
    }
}
