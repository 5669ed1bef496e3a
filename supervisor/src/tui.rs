//! `pneuma-supervisor watch`: the operator's terminal UI.
//!
//! [`App`] is the pure model: it takes samples, diagnostics and events, keeps the last
//! [`WINDOW_S`] seconds at about 100 Hz for the charts, and draws a frame. [`run`] is the shell:
//! terminal setup, keys, and a [`Feed`]: the daemon's shared memory ([`LocalFeed`]) or a
//! bridge's zenoh keys (`crate::remote::RemoteFeed`, `--remote`). The daemon never notices the
//! UI: subscriptions do not slow its publisher, and detaching only removes a subscriber.

mod keys;
mod render;
mod shell;

pub use keys::{key_action, KeyAction};
pub use shell::{run, Feed, LocalFeed};

use std::collections::VecDeque;

use shm_schema::{ControlLaw, Diagnostics, EventRecord, StateSample};

use crate::status::EventLine;

/// Time span of the charts [s].
pub const WINDOW_S: f64 = 10.0;
/// Spacing of the chart points [s] (100 Hz is plenty for a terminal).
const POINT_SPACING_S: f64 = 0.01;
/// Events listed.
const EVENT_LINES: usize = 8;

/// One chart point, in display units.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Point {
    t_s: f64,
    y_m: f64,
    y_d_m: f64,
    error_mm: f64,
    u: f64,
    p1_bar: f64,
    p2_bar: f64,
    q_hat_g_s: [f64; 4],
}

/// The UI model.
#[derive(Debug, Clone)]
pub struct App {
    axis: String,
    history: VecDeque<Point>,
    latest: Option<StateSample>,
    diagnostics: Option<Diagnostics>,
    events: VecDeque<EventLine>,
    attached: bool,
    message: String,
    samples_seen: u64,
    /// What the waiting screen says: its headline (before the axis), the line below, and the
    /// header's badge.
    waiting: Waiting,
}

/// What the waiting screen says: headline (before the axis), the line below, header badge.
pub type Waiting = (&'static str, &'static str, &'static str);

/// The waiting screen of a local UI.
pub const WAITING_LOCAL: Waiting = (
    "daemon not running on axis",
    "waiting for it to start... (q quits)",
    " daemon not running ",
);
/// The waiting screen of a remote UI (`--remote`).
pub const WAITING_REMOTE: Waiting = (
    "no state from the bridge for",
    "daemon stopped, bridge unreachable or link down: waiting... (q quits)",
    " no state ",
);

impl App {
    /// A model for `axis`, not attached yet.
    pub fn new(axis: &str) -> Self {
        Self {
            axis: axis.to_owned(),
            history: VecDeque::new(),
            latest: None,
            diagnostics: None,
            events: VecDeque::new(),
            attached: false,
            message: String::new(),
            samples_seen: 0,
            waiting: WAITING_LOCAL,
        }
    }

    /// What the waiting screen says ([`WAITING_LOCAL`], [`WAITING_REMOTE`]).
    pub fn with_waiting(mut self, waiting: Waiting) -> Self {
        self.waiting = waiting;
        self
    }

    /// Takes one state sample.
    pub fn on_state(&mut self, sample: StateSample) {
        self.samples_seen += 1;
        if self
            .history
            .back()
            .is_some_and(|last| sample.t_s < last.t_s)
        {
            self.history.clear(); // the daemon restarted
        }
        let due = self
            .history
            .back()
            .is_none_or(|last| sample.t_s - last.t_s >= POINT_SPACING_S);
        if due {
            self.history.push_back(Point {
                t_s: sample.t_s,
                y_m: sample.y,
                y_d_m: sample.y_d,
                error_mm: sample.tracking_error * 1e3,
                u: sample.u,
                p1_bar: sample.p1 * 1e-5,
                p2_bar: sample.p2 * 1e-5,
                q_hat_g_s: sample.q_hat.map(|q| q * 1e3),
            });
            while self
                .history
                .front()
                .is_some_and(|first| sample.t_s - first.t_s > WINDOW_S)
            {
                self.history.pop_front();
            }
        }
        self.latest = Some(sample);
    }

    /// Takes a diagnostics record.
    pub fn on_diagnostics(&mut self, diagnostics: Diagnostics) {
        self.diagnostics = Some(diagnostics);
    }

    /// Takes an event.
    pub fn on_event(&mut self, event: &EventRecord) {
        self.events.push_back(EventLine::from(event));
        while self.events.len() > EVENT_LINES {
            self.events.pop_front();
        }
    }

    /// Marks the daemon as attached or gone.
    pub fn set_attached(&mut self, attached: bool) {
        self.attached = attached;
    }

    /// Whether the daemon is attached.
    pub fn is_attached(&self) -> bool {
        self.attached
    }

    /// Sets the status line (command answers, errors).
    pub fn set_message(&mut self, message: impl Into<String>) {
        self.message = message.into();
    }

    /// The status line.
    pub fn message(&self) -> &str {
        &self.message
    }

    /// The control law of the latest sample.
    pub fn current_law(&self) -> Option<ControlLaw> {
        self.latest.and_then(|s| s.law())
    }

    /// Samples received so far.
    pub fn samples_seen(&self) -> u64 {
        self.samples_seen
    }
}
