//! pneuma-supervisor: operator TUI and one-shot commands over shm.
//!
//! - [`commands`]: the one-shot commands' argument parsing and exit codes.
//! - [`status`]: the `status` report (text or JSON) from the latest state, diagnostics and
//!   events.
//! - [`remote`]: `--remote ENDPOINT`, `watch`, `status` and the commands through a bridge's
//!   zenoh keys on another machine (docs/remote.md).
//! - [`tui`]: the `watch` terminal UI; [`tui::App`] is the pure model (history, what to draw),
//!   [`tui::run`] the shell (terminal, keys) on a [`tui::Feed`]: shared memory or zenoh.
//!
//! Access control: the shared-memory files are the daemon user's, mode 0600 (iceoryx2's
//! default); only processes of that user can attach. Operators in the `pneuma` group run the
//! supervisor as that user through a sudo rule, see README.md beside this crate.

pub mod commands;
pub mod remote;
pub mod status;
pub mod tui;

// The exit codes: pneuma_cli's convention, shared by every pneuma binary.
/// Exit code: the command was accepted / the status was read.
pub const EXIT_OK: u8 = pneuma_cli::ExitKind::Ok as u8;
/// Exit code: the daemon rejected the command.
pub const EXIT_REJECTED: u8 = pneuma_cli::ExitKind::Failure as u8;
/// Exit code: bad arguments (also clap's).
pub const EXIT_USAGE: u8 = pneuma_cli::ExitKind::BadInput as u8;
/// Exit code: no daemon, no answer in time, or a shared-memory failure.
pub const EXIT_NO_DAEMON: u8 = pneuma_cli::ExitKind::Unavailable as u8;
