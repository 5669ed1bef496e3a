//! [`BridgeError`]: what can go wrong in the bridge, by kind (the binary maps each kind to
//! pneuma_cli's exit code).

use std::net::SocketAddr;
use std::path::PathBuf;

use shm_schema::{AxisName, ShmError};

/// An error of the bridge library.
#[derive(Debug, thiserror::Error)]
pub enum BridgeError {
    /// The config file could not be read.
    #[error("reading {}: {source}", path.display())]
    ReadConfig {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// The config file is not valid TOML for [`crate::config::BridgeConfig`].
    #[error("{}: {source}", path.display())]
    ParseConfig {
        /// The file.
        path: PathBuf,
        /// Why (names the key).
        source: Box<toml::de::Error>,
    },
    /// A config value out of its range.
    #[error("{field}: {reason}")]
    Invalid {
        /// The key, e.g. `rates.state_hz`.
        field: &'static str,
        /// What is wrong with it.
        reason: String,
    },
    /// The metrics listener could not be bound.
    #[error("listening on {addr}: {source}")]
    Bind {
        /// The address asked for.
        addr: SocketAddr,
        /// Why.
        source: std::io::Error,
    },
    /// The metrics server thread could not be started.
    #[error("starting the metrics server thread: {0}")]
    Thread(std::io::Error),
    /// Shared memory: no daemon, another schema version, permissions, iceoryx2.
    #[error(transparent)]
    Shm(#[from] ShmError),
    /// No daemon appeared on the axis within the wait given.
    #[error("daemon not running on axis {axis} (gave up waiting)")]
    GaveUp {
        /// The axis.
        axis: AxisName,
    },
}

impl BridgeError {
    /// Whether this is bad configuration (the message names the key).
    pub fn is_bad_input(&self) -> bool {
        matches!(
            self,
            Self::ReadConfig { .. } | Self::ParseConfig { .. } | Self::Invalid { .. }
        )
    }

    /// Whether what the bridge needs is not there (no daemon on the axis).
    pub fn is_unavailable(&self) -> bool {
        matches!(
            self,
            Self::GaveUp { .. }
                | Self::Shm(ShmError::DaemonNotRunning { .. } | ShmError::Timeout { .. })
        )
    }
}
