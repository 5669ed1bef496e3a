//! The shared-memory side: attach to the axis's `state` and `diagnostics` services as the
//! logger and the supervisor do ([`ClientNode`], role `bridge`), drain both every tick, and
//! hand on [`Update`]s at the decimated rates: the latest state sample once per state period
//! (default 200 Hz), the latest diagnostics record at most once per diagnostics period
//! (default 10 Hz; they arrive about 1 Hz). Every consumer of the process (today the metrics
//! store) takes its data from this one loop through the `on_update` callback of [`run`].
//!
//! Draining every tick keeps the bridge's subscriber buffer nearly empty; a stalled bridge
//! loses its own samples (the daemon's publisher discards, never waits), seen here as gaps in
//! the cycle numbers. When the daemon goes away the subscriptions are dropped, the last
//! figures stay with the consumers, and the loop waits for the daemon to come back.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use shm_schema::{
    wait_for_daemon, ClientNode, Diagnostics, DiagnosticsSubscriber, ShmError, StateSample,
    StateSubscriber,
};

use crate::config::Settings;
use crate::error::BridgeError;
use crate::metrics::BridgeCounters;

/// How long the state publisher may be gone, with nothing received, before the bridge detaches.
pub const DAEMON_GONE_AFTER: Duration = Duration::from_secs(1);

/// One hand-on of the loop.
#[derive(Debug, Clone, Copy)]
pub enum Update<'a> {
    /// The latest state sample of this period and the bridge's counters after it.
    State {
        /// The sample.
        sample: &'a StateSample,
        /// Received / missed so far, connected.
        counters: &'a BridgeCounters,
    },
    /// The latest diagnostics record.
    Diagnostics(&'a Diagnostics),
    /// The daemon attached or went away (`counters.daemon_connected`).
    Connection(&'a BridgeCounters),
}

/// Hands on at most one value per period: the latest, when the period has passed.
#[derive(Debug, Clone)]
pub struct Decimator {
    period: Duration,
    last: Option<Instant>,
}

impl Decimator {
    /// At most one per `period`.
    pub fn new(period: Duration) -> Self {
        Self { period, last: None }
    }

    /// Whether one is due at `now` (and if so, the period restarts at `now`).
    pub fn due(&mut self, now: Instant) -> bool {
        if self
            .last
            .is_some_and(|last| now.duration_since(last) < self.period)
        {
            return false;
        }
        self.last = Some(now);
        true
    }
}

/// Counts the state samples received and the ones missing between them.
#[derive(Debug, Clone, Default)]
pub struct StateCounter {
    counters: BridgeCounters,
    last_cycle: Option<u64>,
}

impl StateCounter {
    /// Notes a received sample of cycle `cycle` (a cycle number that goes back is a restarted
    /// daemon: counting goes on from it).
    pub fn observe(&mut self, cycle: u64) {
        self.counters.state_received += 1;
        if let Some(last) = self.last_cycle {
            if cycle > last {
                self.counters.state_missed += cycle - last - 1;
            }
        }
        self.last_cycle = Some(cycle);
    }

    /// The counters so far.
    pub fn counters(&self) -> &BridgeCounters {
        &self.counters
    }

    fn set_connected(&mut self, connected: bool) {
        self.counters.daemon_connected = connected;
        if !connected {
            self.last_cycle = None;
        }
    }
}

struct Subscriptions {
    state: StateSubscriber,
    diagnostics: DiagnosticsSubscriber,
}

fn open(client: &ClientNode, settings: &Settings) -> Result<Subscriptions, ShmError> {
    Ok(Subscriptions {
        state: client.open_state(settings.state_buffer)?,
        diagnostics: client.open_diagnostics()?,
    })
}

/// Why [`follow`] returned.
enum Ended {
    Stopped,
    DaemonGone,
}

/// Runs until `stop` is set: attaches (waiting up to `settings.wait_for_daemon` the first
/// time, then as long as it takes), follows the daemon, re-attaches after it went away.
pub fn run(
    settings: &Settings,
    stop: &AtomicBool,
    mut on_update: impl FnMut(Update<'_>),
) -> Result<(), BridgeError> {
    let client = ClientNode::new(&settings.axis, "bridge")?;
    let mut counter = StateCounter::default();
    let mut limit = settings.wait_for_daemon;
    loop {
        let Some(subscriptions) = wait_for_daemon(|| open(&client, settings), stop, limit)? else {
            if stop.load(Ordering::Relaxed) {
                return Ok(());
            }
            return Err(BridgeError::GaveUp {
                axis: settings.axis.clone(),
            });
        };
        limit = None;
        tracing::info!(axis = %settings.axis, "attached to the daemon");
        counter.set_connected(true);
        on_update(Update::Connection(counter.counters()));
        let ended = follow(&subscriptions, settings, stop, &mut counter, &mut on_update)?;
        drop(subscriptions);
        counter.set_connected(false);
        on_update(Update::Connection(counter.counters()));
        match ended {
            Ended::Stopped => return Ok(()),
            Ended::DaemonGone => {
                tracing::warn!("daemon gone; keeping its last figures and waiting for it")
            }
        }
    }
}

/// Drains both services every state period and hands on the latest values.
fn follow(
    subscriptions: &Subscriptions,
    settings: &Settings,
    stop: &AtomicBool,
    counter: &mut StateCounter,
    on_update: &mut impl FnMut(Update<'_>),
) -> Result<Ended, BridgeError> {
    let mut diagnostics_due = Decimator::new(settings.diagnostics_period);
    let mut pending_diagnostics: Option<Diagnostics> = None;
    let mut last_received = Instant::now();
    let mut next_tick = Instant::now();
    loop {
        let mut latest: Option<StateSample> = None;
        while let Some(sample) = subscriptions.state.receive()? {
            counter.observe(sample.cycle);
            latest = Some(sample);
        }
        while let Some(record) = subscriptions.diagnostics.receive()? {
            pending_diagnostics = Some(record);
        }
        let now = Instant::now();
        if let Some(sample) = &latest {
            last_received = now;
            on_update(Update::State {
                sample,
                counters: counter.counters(),
            });
        }
        let stopping = stop.load(Ordering::Relaxed);
        let gone = latest.is_none()
            && now.duration_since(last_received) >= DAEMON_GONE_AFTER
            && !subscriptions.state.publisher_connected();
        if pending_diagnostics.is_some() && (stopping || gone || diagnostics_due.due(now)) {
            if let Some(record) = pending_diagnostics.take() {
                on_update(Update::Diagnostics(&record));
            }
        }
        if stopping {
            return Ok(Ended::Stopped);
        }
        if gone {
            return Ok(Ended::DaemonGone);
        }
        next_tick += settings.state_period;
        let now = Instant::now();
        match next_tick.checked_duration_since(now) {
            Some(wait) => std::thread::sleep(wait),
            // behind (a stall): start the periods again from now
            None => next_tick = now,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_decimator_hands_on_at_most_once_a_period() {
        let start = Instant::now();
        let mut decimator = Decimator::new(Duration::from_millis(100));
        let at = |ms| start + Duration::from_millis(ms);
        let due: Vec<u64> = [0, 10, 99, 100, 150, 199, 200, 450]
            .into_iter()
            .filter(|ms| decimator.due(at(*ms)))
            .collect();
        assert_eq!(due, [0, 100, 200, 450]);
    }

    #[test]
    fn the_counter_counts_gaps_and_survives_a_restart() {
        let mut counter = StateCounter::default();
        for cycle in [5, 6, 7, 10, 11, 20] {
            counter.observe(cycle);
        }
        assert_eq!(counter.counters().state_received, 6);
        assert_eq!(counter.counters().state_missed, 2 + 8);
        // a restarted daemon counts from 0 again: no gap
        counter.observe(0);
        counter.observe(1);
        assert_eq!(counter.counters().state_missed, 10);
        // after a detach the next sample starts afresh
        counter.set_connected(false);
        counter.observe(500);
        assert_eq!(counter.counters().state_missed, 10);
        assert_eq!(counter.counters().state_received, 9);
    }
}
