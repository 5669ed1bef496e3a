//! The systemd notify protocol (sd_notify(3)), written out: each message is one datagram of
//! `KEY=VALUE` lines sent to the Unix datagram socket named by `$NOTIFY_SOCKET` (a path, or an
//! abstract name when it starts with `@`). Without `$NOTIFY_SOCKET` every call is a no-op.
//!
//! What pneumad sends (from its service thread, never from the RT thread):
//! - `READY=1` once the control loop has completed its first cycle;
//! - `WATCHDOG=1` every half `$WATCHDOG_USEC`, but only when the RT loop's cycle counter advanced
//!   since the previous ping ([`WatchdogGate`]): a stalled loop stops the pings and systemd's
//!   `WatchdogSec=` restarts the service;
//! - `STATUS=...` on state changes and about once a second;
//! - `STOPPING=1` when a stop signal arrives (SIGTERM, SIGINT, SIGHUP, SIGQUIT, SIGABRT).

use std::os::unix::net::{SocketAddr, UnixDatagram};
use std::time::Duration;

/// A connection to the service manager's notify socket (or nothing, when not run by one).
#[derive(Debug)]
pub struct Notifier {
    target: Option<(UnixDatagram, SocketAddr)>,
    watchdog_interval: Option<Duration>,
}

/// Why `$NOTIFY_SOCKET` could not be used (logged; the daemon runs on without notifying).
#[derive(Debug, thiserror::Error)]
pub enum NotifyError {
    /// The address is neither an absolute path nor `@abstract`.
    #[error("NOTIFY_SOCKET={0:?} is neither an absolute path nor an @abstract name")]
    BadAddress(String),
    /// The socket could not be created or addressed.
    #[error("notify socket {address}: {source}")]
    Io {
        /// The address.
        address: String,
        /// The cause.
        source: std::io::Error,
    },
}

fn socket_address(text: &str) -> Result<SocketAddr, NotifyError> {
    let io = |source| NotifyError::Io {
        address: text.to_string(),
        source,
    };
    if let Some(name) = text.strip_prefix('@') {
        use std::os::linux::net::SocketAddrExt;
        SocketAddr::from_abstract_name(name.as_bytes()).map_err(io)
    } else if text.starts_with('/') {
        SocketAddr::from_pathname(text).map_err(io)
    } else {
        Err(NotifyError::BadAddress(text.to_string()))
    }
}

/// The watchdog interval systemd asks for: `$WATCHDOG_USEC` when `$WATCHDOG_PID` is unset or
/// names this process (as sd_watchdog_enabled(3)).
pub fn watchdog_interval_from(usec: Option<&str>, pid: Option<&str>) -> Option<Duration> {
    let usec: u64 = usec?.trim().parse().ok().filter(|&u| u > 0)?;
    if let Some(pid) = pid {
        if pid.trim().parse::<u32>().ok() != Some(std::process::id()) {
            return None;
        }
    }
    Some(Duration::from_micros(usec))
}

impl Notifier {
    /// From the environment (`$NOTIFY_SOCKET`, `$WATCHDOG_USEC`, `$WATCHDOG_PID`).
    pub fn from_env() -> Result<Self, NotifyError> {
        let socket = std::env::var("NOTIFY_SOCKET").ok();
        let usec = std::env::var("WATCHDOG_USEC").ok();
        let pid = std::env::var("WATCHDOG_PID").ok();
        let watchdog_interval = watchdog_interval_from(usec.as_deref(), pid.as_deref());
        match socket {
            None => Ok(Self::disabled()),
            Some(address) => Self::connect(&address, watchdog_interval),
        }
    }

    /// A notifier sending to `address` (a path or `@abstract`).
    pub fn connect(
        address: &str,
        watchdog_interval: Option<Duration>,
    ) -> Result<Self, NotifyError> {
        let target = socket_address(address)?;
        let socket = UnixDatagram::unbound().map_err(|source| NotifyError::Io {
            address: address.to_string(),
            source,
        })?;
        Ok(Self {
            target: Some((socket, target)),
            watchdog_interval,
        })
    }

    /// A notifier that sends nothing.
    pub fn disabled() -> Self {
        Self {
            target: None,
            watchdog_interval: None,
        }
    }

    /// Whether messages go anywhere.
    pub fn is_enabled(&self) -> bool {
        self.target.is_some()
    }

    /// The watchdog interval asked for, if any.
    pub fn watchdog_interval(&self) -> Option<Duration> {
        self.watchdog_interval
    }

    /// Sends one message (`KEY=VALUE` lines); `false` if it could not be sent (logged once at
    /// debug level; the daemon never stops for this).
    pub fn notify(&self, message: &str) -> bool {
        let Some((socket, target)) = &self.target else {
            return false;
        };
        match socket.send_to_addr(message.as_bytes(), target) {
            Ok(_) => true,
            Err(error) => {
                tracing::debug!(%error, message, "sd_notify failed");
                false
            }
        }
    }
}

/// Decides the watchdog pings: ping only when the RT cycle counter moved since the last ping.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct WatchdogGate {
    last_counter: Option<u64>,
}

impl WatchdogGate {
    /// Whether to ping now, given the RT loop's cycle counter.
    pub fn should_ping(&mut self, counter: u64) -> bool {
        let advanced = self.last_counter.is_none_or(|last| counter > last) && counter > 0;
        self.last_counter = Some(counter);
        advanced
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn watchdog_pings_only_while_the_counter_advances() {
        let mut gate = WatchdogGate::default();
        assert!(!gate.should_ping(0), "no ping before the first cycle");
        assert!(gate.should_ping(10));
        assert!(gate.should_ping(500));
        assert!(!gate.should_ping(500), "stalled");
        assert!(!gate.should_ping(500));
        assert!(gate.should_ping(501));
    }

    #[test]
    fn watchdog_interval_follows_sd_watchdog_enabled() {
        let me = std::process::id().to_string();
        assert_eq!(
            watchdog_interval_from(Some("200000"), None),
            Some(Duration::from_millis(200))
        );
        assert_eq!(
            watchdog_interval_from(Some("200000"), Some(&me)),
            Some(Duration::from_millis(200))
        );
        assert_eq!(watchdog_interval_from(Some("200000"), Some("1")), None);
        assert_eq!(watchdog_interval_from(Some("0"), None), None);
        assert_eq!(watchdog_interval_from(Some("x"), None), None);
        assert_eq!(watchdog_interval_from(None, None), None);
    }

    #[test]
    fn messages_arrive_as_datagrams_on_path_and_abstract_sockets() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("notify.sock");
        let receiver = UnixDatagram::bind(&path).unwrap();
        let notifier = Notifier::connect(path.to_str().unwrap(), None).unwrap();
        assert!(notifier.notify("READY=1\nSTATUS=up"));
        let mut buffer = [0u8; 256];
        let n = receiver.recv(&mut buffer).unwrap();
        assert_eq!(&buffer[..n], b"READY=1\nSTATUS=up");

        use std::os::linux::net::SocketAddrExt;
        let name = format!("pneumad-notify-test-{}", std::process::id());
        let abstract_address = SocketAddr::from_abstract_name(name.as_bytes()).unwrap();
        let receiver = UnixDatagram::bind_addr(&abstract_address).unwrap();
        let notifier = Notifier::connect(&format!("@{name}"), None).unwrap();
        assert!(notifier.notify("WATCHDOG=1"));
        let n = receiver.recv(&mut buffer).unwrap();
        assert_eq!(&buffer[..n], b"WATCHDOG=1");

        assert!(matches!(
            Notifier::connect("relative/path", None),
            Err(NotifyError::BadAddress(_))
        ));
        assert!(!Notifier::disabled().notify("READY=1"));
    }
}
