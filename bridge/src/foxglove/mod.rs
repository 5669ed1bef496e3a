//! The Foxglove live view: a WebSocket server of the official Foxglove SDK (crate `foxglove`)
//! with the axis's `state`, `diagnostics` and `events` as JSON channels on the MCAP log's topics
//! and JSON schemas (`pneuma_logger::state_topic`, `pneuma_logger::schemas`), so the layout
//! `logger/foxglove-layout.json` serves a live run and a recording alike; and the gains, the law
//! and the adaptation switch as Foxglove parameters ([`params`]), written through the daemon's
//! validated command path ([`commands`]).
//!
//! Threads: the SDK's WebSocket server runs on a tokio runtime of [`WS_WORKER_THREADS`] worker
//! thread that this module builds, in the bridge process only (the daemon links no tokio). The
//! bridge's own loop ([`LiveView::run`]) is a plain thread that polls shared memory (the
//! daemon's publishers never wait for it), decimates and hands the JSON to the SDK, which queues
//! it per client: a client's queue holds [`LiveOptions::backlog`] messages and drops its oldest
//! when full, so a slow viewer loses its own messages and slows neither the bridge nor the
//! daemon.

pub mod commands;
pub mod params;

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{mpsc, Arc, Mutex};
use std::time::Duration;

use foxglove::websocket::Capability;
use foxglove::{ChannelBuilder, RawChannel, Schema, WebSocketServer, WebSocketServerHandle};
use pneuma_logger::schemas;
use serde_json::Value;
use shm_schema::{
    AxisName, ClientNode, CommandClient, DiagnosticsSubscriber, EventSubscriber, ShmError,
    StateSubscriber,
};

use commands::{CommandRunner, Handler, SetRequest};
use params::{ParamNames, Snapshot};

/// Worker threads of the WebSocket server's tokio runtime.
pub const WS_WORKER_THREADS: usize = 1;
/// State samples the bridge's subscriber buffers (1 s at 1 kHz: covers a command round trip).
pub const STATE_BUFFER: usize = 1024;

/// How the live view is served.
#[derive(Debug, Clone, PartialEq)]
pub struct LiveOptions {
    /// Address to bind (127.0.0.1 by default: the view carries parameter writes).
    pub host: String,
    /// Port (8765, Foxglove's default; 0 picks a free one).
    pub port: u16,
    /// State messages per second at most (the daemon publishes every cycle).
    pub state_rate_hz: f64,
    /// Diagnostics messages per second at most.
    pub diagnostics_rate_hz: f64,
    /// Messages queued per client before its oldest are dropped (the SDK's message backlog).
    pub backlog: usize,
    /// Offer arm, disarm and reset as the `machine` parameter (off by default, see the README).
    pub operator_commands: bool,
    /// How long a parameter write waits for the daemon's answer.
    pub command_timeout: Duration,
}

impl Default for LiveOptions {
    fn default() -> Self {
        Self {
            host: "127.0.0.1".to_owned(),
            port: 8765,
            state_rate_hz: 200.0,
            diagnostics_rate_hz: 10.0,
            backlog: 1024,
            operator_commands: false,
            command_timeout: Duration::from_millis(500),
        }
    }
}

/// Errors of the live view.
#[derive(Debug, thiserror::Error)]
pub enum LiveError {
    /// The SDK refused a channel or the server.
    #[error("foxglove: {0}")]
    Foxglove(#[from] foxglove::FoxgloveError),
    /// The tokio runtime could not start.
    #[error("cannot start the WebSocket server's runtime: {0}")]
    Runtime(std::io::Error),
    /// Shared memory.
    #[error(transparent)]
    Shm(#[from] shm_schema::ShmError),
    /// A rate that is not a positive number.
    #[error("{name} must be > 0 Hz, got {value}")]
    Rate {
        /// The option.
        name: &'static str,
        /// Its value.
        value: f64,
    },
    /// No daemon appeared on the axis within the wait given.
    #[error("daemon not running on axis {axis} (gave up waiting)")]
    GaveUp {
        /// The axis.
        axis: AxisName,
    },
    /// A message that does not serialize.
    #[error("cannot encode a message as JSON: {0}")]
    Json(#[from] serde_json::Error),
}

/// Passes one message per `interval_ns` of daemon time (its CLOCK_MONOTONIC stamp): decimation
/// by the daemon's clock, not by when the bridge happens to poll. The passes keep to a grid of
/// one interval, and a message up to an eighth of an interval early for its slot passes: a
/// source at the decimated rate itself (the daemon's ~1 Hz diagnostics at `diagnostics_hz = 1`)
/// passes whole despite its jitter. Two passes are at least 3/4 of an interval apart, and over
/// time there is never more than one per interval.
#[derive(Debug, Clone, Copy)]
pub struct Decimator {
    interval_ns: u64,
    next_due_ns: Option<u64>,
}

impl Decimator {
    /// At most `rate_hz` messages per second.
    pub fn new(rate_hz: f64) -> Self {
        Self {
            // at most a day: no overflow adding it to a stamp
            interval_ns: (1e9 / rate_hz).round().min(86_400e9) as u64,
            next_due_ns: None,
        }
    }

    /// Whether the message stamped `stamp_ns` passes.
    pub fn pass(&mut self, stamp_ns: u64) -> bool {
        let interval = self.interval_ns;
        let slack = interval / 8;
        let next_due = match self.next_due_ns {
            None => stamp_ns.saturating_add(interval),
            Some(due) => {
                // a stamp before the last slot: a restarted daemon, its clock behind
                let went_back = stamp_ns.saturating_add(interval + slack) < due;
                if !went_back && stamp_ns.saturating_add(slack) < due {
                    return false;
                }
                if went_back || stamp_ns > due.saturating_add(slack) {
                    // late for its slot (a silence, missed cycles): a new grid from here, so
                    // the next one cannot follow at once
                    stamp_ns.saturating_add(interval)
                } else {
                    due.saturating_add(interval)
                }
            }
        };
        self.next_due_ns = Some(next_due);
        true
    }
}

/// The three channels, on the MCAP log's topics and schemas.
struct Channels {
    state: Arc<RawChannel>,
    diagnostics: Arc<RawChannel>,
    events: Arc<RawChannel>,
}

fn json_channel(topic: String, name: &str, schema: Value) -> Result<Arc<RawChannel>, LiveError> {
    Ok(ChannelBuilder::new(topic)
        .message_encoding("json")
        .schema(Schema::new(
            name,
            "jsonschema",
            serde_json::to_vec(&schema)?,
        ))
        .build_raw()?)
}

impl Channels {
    fn new(axis: &str) -> Result<Self, LiveError> {
        Ok(Self {
            state: json_channel(
                pneuma_logger::state_topic(axis),
                schemas::STATE_SCHEMA_NAME,
                schemas::state_schema(),
            )?,
            diagnostics: json_channel(
                pneuma_logger::diagnostics_topic(axis),
                schemas::DIAGNOSTICS_SCHEMA_NAME,
                schemas::diagnostics_schema(),
            )?,
            events: json_channel(
                pneuma_logger::events_topic(axis),
                schemas::EVENTS_SCHEMA_NAME,
                schemas::events_schema(),
            )?,
        })
    }
}

/// Serializes `message` onto `channel` when someone is subscribed (no JSON work otherwise).
fn publish<T: serde::Serialize>(channel: &RawChannel, message: &T) -> Result<bool, LiveError> {
    if !channel.has_sinks() {
        return Ok(false);
    }
    channel.log(&serde_json::to_vec(message)?);
    Ok(true)
}

/// Counts of one run of the live view.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct LiveCounts {
    /// State samples received from shared memory.
    pub state_received: u64,
    /// State messages handed to the server.
    pub state_sent: u64,
    /// Diagnostics records handed to the server.
    pub diagnostics_sent: u64,
    /// Events handed to the server.
    pub events_sent: u64,
    /// Parameter writes handled.
    pub parameter_writes: u64,
}

/// The live view of one axis: server, channels, subscriptions and the command path.
pub struct LiveView {
    options: LiveOptions,
    channels: Channels,
    server: WebSocketServerHandle,
    // dropped after the server handle: the runtime runs the server's tasks
    _runtime: tokio::runtime::Runtime,
    shm: Subscriptions,
    runner: CommandRunner,
    requests: mpsc::Receiver<SetRequest>,
    snapshot: Arc<Mutex<Snapshot>>,
    counts: LiveCounts,
}

/// The axis's services the live view uses, opened together.
pub struct Attached {
    subscriptions: Subscriptions,
    commands: CommandClient,
}

struct Subscriptions {
    state: StateSubscriber,
    diagnostics: DiagnosticsSubscriber,
    events: EventSubscriber,
    // the node the ports were opened on
    node: ClientNode,
}

impl Attached {
    /// Opens `state`, `diagnostics`, `events` and a `command` client on `axis`.
    pub fn open(axis: &AxisName) -> Result<Self, ShmError> {
        let node = ClientNode::new(axis, "bridge-foxglove")?;
        Ok(Self {
            commands: node.open_commands()?,
            subscriptions: Subscriptions {
                state: node.open_state(STATE_BUFFER)?,
                diagnostics: node.open_diagnostics()?,
                events: node.open_events()?,
                node,
            },
        })
    }
}

impl LiveView {
    /// Starts the server over the services in `shm`.
    pub fn start(shm: Attached, options: LiveOptions) -> Result<Self, LiveError> {
        for (name, value) in [
            ("state rate", options.state_rate_hz),
            ("diagnostics rate", options.diagnostics_rate_hz),
        ] {
            if !(value.is_finite() && value > 0.0) {
                return Err(LiveError::Rate { name, value });
            }
        }
        let Attached {
            subscriptions,
            commands,
        } = shm;
        let axis = subscriptions.node.axis().to_string();
        let runner = CommandRunner::new(
            commands,
            ParamNames::new(&axis, options.operator_commands),
            options.command_timeout,
        );
        let channels = Channels::new(&axis)?;
        let snapshot = Arc::new(Mutex::new(Snapshot::default()));
        let (sender, requests) = mpsc::channel();
        let handler = Handler::new(
            ParamNames::new(&axis, options.operator_commands),
            snapshot.clone(),
            sender,
        );
        let runtime = tokio::runtime::Builder::new_multi_thread()
            .worker_threads(WS_WORKER_THREADS)
            .thread_name("bridge-ws")
            .enable_all()
            .build()
            .map_err(LiveError::Runtime)?;
        let server = runtime.block_on(
            WebSocketServer::new()
                .name(format!("pneuma-bridge {axis}"))
                .bind(options.host.clone(), options.port)
                .capabilities([Capability::Parameters])
                .parameter_handler(Arc::new(handler))
                .message_backlog_size(options.backlog)
                .start(),
        )?;
        tracing::info!(
            axis,
            host = options.host,
            port = server.port(),
            backlog = options.backlog,
            state_rate_hz = options.state_rate_hz,
            "Foxglove WebSocket server listening"
        );
        Ok(Self {
            options,
            channels,
            server,
            _runtime: runtime,
            shm: subscriptions,
            runner,
            requests,
            snapshot,
            counts: LiveCounts::default(),
        })
    }

    /// The port the server listens on.
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// Runs until `stop` is set, polling every `poll`; returns the counts.
    pub fn run(mut self, stop: &AtomicBool, poll: Duration) -> Result<LiveCounts, LiveError> {
        let mut state_gate = Decimator::new(self.options.state_rate_hz);
        let mut diagnostics_gate = Decimator::new(self.options.diagnostics_rate_hz);
        while !stop.load(Ordering::Relaxed) {
            let mut latest = None;
            while let Some(sample) = self.shm.state.receive()? {
                self.counts.state_received += 1;
                if state_gate.pass(sample.monotonic_ns) && publish(&self.channels.state, &sample)? {
                    self.counts.state_sent += 1;
                }
                latest = Some(sample);
            }
            while let Some(diagnostics) = self.shm.diagnostics.receive()? {
                self.lock_snapshot().update_diagnostics(&diagnostics);
                if diagnostics_gate.pass(diagnostics.monotonic_ns)
                    && publish(&self.channels.diagnostics, &diagnostics)?
                {
                    self.counts.diagnostics_sent += 1;
                }
            }
            while let Some(event) = self.shm.events.receive()? {
                if publish(&self.channels.events, &event)? {
                    self.counts.events_sent += 1;
                }
            }
            if let Some(sample) = latest {
                self.lock_snapshot().update_state(&sample);
            }
            while let Ok(request) = self.requests.try_recv() {
                self.counts.parameter_writes += request.parameters.len() as u64;
                self.runner.handle(request, &self.snapshot, &self.server);
            }
            std::thread::sleep(poll);
        }
        tracing::info!(?self.counts, "live view stopped");
        Ok(self.counts)
    }

    fn lock_snapshot(&self) -> std::sync::MutexGuard<'_, Snapshot> {
        // a panic elsewhere while holding it leaves a snapshot that is still whole
        self.snapshot
            .lock()
            .unwrap_or_else(std::sync::PoisonError::into_inner)
    }
}

/// Waits for the daemon on `axis` (up to `wait`, `None`: until stopped), serves the live view
/// until `stop` is set and returns its counts; `on_listening` gets the port once the server
/// listens. `Ok(None)`: stopped before the daemon appeared.
pub fn serve(
    axis: &AxisName,
    options: &LiveOptions,
    wait: Option<Duration>,
    stop: &AtomicBool,
    on_listening: impl FnOnce(u16),
) -> Result<Option<LiveCounts>, LiveError> {
    let Some(shm) = shm_schema::wait_for_daemon(|| Attached::open(axis), stop, wait)? else {
        if stop.load(Ordering::Relaxed) {
            return Ok(None);
        }
        return Err(LiveError::GaveUp { axis: axis.clone() });
    };
    let view = LiveView::start(shm, options.clone())?;
    on_listening(view.port());
    view.run(stop, Duration::from_millis(1)).map(Some)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_decimator_passes_one_message_per_interval_of_daemon_time() {
        let mut gate = Decimator::new(200.0);
        // 1 kHz for one second: 200 pass
        let passed = (0..1000u64).filter(|k| gate.pass(k * 1_000_000)).count();
        assert_eq!(passed, 200);
        // a restarted daemon (clock behind) passes at once
        assert!(gate.pass(5));
        assert!(!gate.pass(6));
    }

    #[test]
    fn a_source_at_the_decimated_rate_passes_whole_despite_jitter() {
        let mut gate = Decimator::new(1.0);
        // the daemon's diagnostics about once a second, up to 3 ms early or late
        let jitter_ms = [0i64, -3, 2, -1, 3, -3, -2, 1, 0, -3];
        let stamps: Vec<u64> = (0..10i64)
            .map(|k| ((5_000 + 1_000 * k + jitter_ms[k as usize]) * 1_000_000) as u64)
            .collect();
        assert!(stamps.iter().all(|&t| gate.pass(t)));
        // and twice as fast a source still gets one a second
        let mut gate = Decimator::new(1.0);
        let passed = (0..20u64).filter(|k| gate.pass(k * 500_000_000)).count();
        assert_eq!(passed, 10);
        // after a silence, a new grid from the first message
        assert!(gate.pass(60_000_000_000));
        assert!(!gate.pass(60_500_000_000));
        assert!(gate.pass(61_000_000_000));
        // missed cycles: a late pass starts a new grid, the next one waits a whole interval
        let mut gate = Decimator::new(200.0);
        assert!(gate.pass(0));
        assert!(gate.pass(9_000_000)); // cycles 5-8 missing
        assert!(!gate.pass(10_000_000));
        assert!(gate.pass(14_000_000));
        // a rate of nearly nothing neither overflows nor passes twice
        let mut gate = Decimator::new(1e-12);
        assert!(gate.pass(u64::MAX / 2));
        assert!(!gate.pass(u64::MAX / 2 + 1));
    }

    #[test]
    fn the_channels_carry_the_logs_topics_and_schemas() {
        let channels = Channels::new("dec").unwrap();
        assert_eq!(channels.state.topic(), "/pneuma/dec/state");
        assert_eq!(channels.diagnostics.topic(), "/pneuma/dec/diagnostics");
        assert_eq!(channels.events.topic(), "/pneuma/dec/events");
        let schema = channels.state.schema().unwrap();
        assert_eq!(schema.name, schemas::STATE_SCHEMA_NAME);
        assert_eq!(schema.encoding, "jsonschema");
        let parsed: Value = serde_json::from_slice(&schema.data).unwrap();
        assert_eq!(parsed, schemas::state_schema());
        assert_eq!(channels.state.message_encoding(), "json");
    }
}
