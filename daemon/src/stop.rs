//! How `pneumad run` is asked to stop, every way ending in the RT loop's safe command
//! (docs/design.md#processes-and-threads): the stop signals ([`STOP_SIGNALS`], each handled
//! like SIGTERM), a panic on any thread ([`stop_on_any_panic`]) and a panic of the service
//! side in particular ([`serve_guarded`], which keeps the process alive until the RT thread
//! has sent the safe RPDO and let go of the bus).
//!
//! The systemd watchdog's SIGABRT is one of the stop signals: while the RT loop still cycles
//! it ends through the safe command; a hung RT loop (what the watchdog is for) cannot, and
//! there the DAQ's own RPDO deadline closes the valve (docs/design.md#the-can-protocol).

use std::panic::AssertUnwindSafe;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Duration;

use signal_hook::consts::{SIGABRT, SIGHUP, SIGINT, SIGQUIT, SIGTERM};

use crate::service::SharedStatus;

/// The signals that stop the loop like SIGTERM: SIGTERM (systemd's stop), SIGINT (Ctrl-C),
/// SIGHUP (a closed terminal; no config reload: restart the unit), SIGQUIT (Ctrl-\, without
/// the core dump) and SIGABRT (systemd's watchdog abort).
pub const STOP_SIGNALS: [libc::c_int; 5] = [SIGTERM, SIGINT, SIGHUP, SIGQUIT, SIGABRT];

/// Sets `stop` on each of [`STOP_SIGNALS`] (replacing their default actions: no core dump,
/// no immediate exit).
pub fn install_stop_signals(stop: &Arc<AtomicBool>) -> std::io::Result<()> {
    for signal in STOP_SIGNALS {
        signal_hook::flag::register(signal, Arc::clone(stop))?;
    }
    Ok(())
}

/// A panic hook (chained before the one in place) that sets `stop`: a panic on any thread of
/// the daemon - one of iceoryx2's, the join thread, the service - ends the RT loop through its
/// safe command. The RT thread's own panic is caught there as well (`run::rt_loop`).
pub fn stop_on_any_panic(stop: Arc<AtomicBool>) {
    let previous = std::panic::take_hook();
    std::panic::set_hook(Box::new(move |info| {
        stop.store(true, Ordering::SeqCst);
        previous(info);
    }));
}

/// Runs the service side `serve` on this thread. If it panics, the RT loop is told to stop
/// and this waits until the RT thread has finished (the safe RPDO sent, the bus let go):
/// unwinding the main thread further would end the process under the running loop. Returns
/// the panic's message.
pub fn serve_guarded(status: &SharedStatus, serve: impl FnOnce()) -> Option<String> {
    let payload = std::panic::catch_unwind(AssertUnwindSafe(serve)).err()?;
    status.stop.store(true, Ordering::SeqCst);
    while !status.rt_finished.load(Ordering::Acquire) {
        std::thread::sleep(Duration::from_millis(1));
    }
    Some(panic_text(payload.as_ref()))
}

/// The message of a panic's payload.
pub fn panic_text(payload: &(dyn std::any::Any + Send)) -> String {
    if let Some(text) = payload.downcast_ref::<&str>() {
        (*text).to_string()
    } else if let Some(text) = payload.downcast_ref::<String>() {
        text.clone()
    } else {
        "unknown panic".to_string()
    }
}
