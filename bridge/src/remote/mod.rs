//! The zenoh side (docs/remote.md): the axis's state (decimated by the daemon's clock),
//! diagnostics and events published under `pneuma/<site>/<axis>/...` in the JSON layout of
//! [`pneuma_logger::remote::wire`], and the queries `status`, `config` and `schema/<name>`
//! answered from what the bridge last saw.
//!
//! Threads: a plain thread of its own ([`RemoteLink::run`]) with its own shared-memory
//! subscriptions (as the Foxglove view has), and zenoh's own runtime threads, all in the bridge
//! process. Nothing here can reach the daemon: its publishers discard instead of waiting for a
//! full subscriber, and zenoh's publishers here drop (congestion control `Drop`) instead of
//! blocking when the network is slow or gone; queries wait in a ring of [`QUERY_RING`] that
//! drops its oldest under a flood, and at most [`QUERIES_PER_TICK`] are answered per
//! millisecond so publishing goes on.

pub mod commands;
pub mod config;

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use pneuma_logger::remote::wire::{
    self, encoding_schema, EffectiveConfig, Envelope, Keys, Published, Status, WIRE_VERSION,
};
use serde::Serialize;
use shm_schema::{
    AxisName, ClientNode, CommandClient, Diagnostics, DiagnosticsSubscriber, EventSubscriber,
    ShmError, StateSample, StateSubscriber,
};
use zenoh::bytes::Encoding;
use zenoh::handlers::{RingChannel, RingChannelHandler};
use zenoh::pubsub::Publisher;
use zenoh::qos::CongestionControl;
use zenoh::query::{Query, Queryable};
use zenoh::{Session, Wait};

pub use config::{RemoteOptions, ZenohConfig};

use crate::foxglove::Decimator;

/// Queries queued per queryable (the oldest dropped beyond).
pub const QUERY_RING: usize = 64;
/// Queries answered per loop tick at most.
pub const QUERIES_PER_TICK: usize = 16;
/// State samples the link's subscriber buffers (1 s at 1 kHz).
pub const STATE_BUFFER: usize = 1024;
/// `status` says the daemon is attached while a state sample arrived within this long (the
/// same 1 s after which the metrics side detaches).
pub const DAEMON_STALE_AFTER: Duration = Duration::from_secs(1);

/// Errors of the zenoh side.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    /// The session could not be opened.
    #[error(transparent)]
    Session(#[from] pneuma_logger::remote::session::SessionError),
    /// A publisher or queryable could not be declared.
    #[error("zenoh: cannot declare {key}: {reason}")]
    Declare {
        /// The key.
        key: String,
        /// zenoh's reason.
        reason: String,
    },
    /// Shared memory.
    #[error(transparent)]
    Shm(#[from] ShmError),
    /// No daemon appeared on the axis within the wait given.
    #[error("daemon not running on axis {axis} (gave up waiting)")]
    GaveUp {
        /// The axis.
        axis: AxisName,
    },
}

/// Counts of one run of the zenoh side.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct RemoteCounts {
    /// State samples received from shared memory.
    pub state_received: u64,
    /// Messages published per key.
    pub published: Published,
    /// Messages the network refused (zenoh errors; congestion drops are not reported by zenoh).
    pub publish_errors: u64,
    /// Queries answered (commands included).
    pub queries: u64,
    /// Remote commands the daemon accepted.
    pub commands_accepted: u64,
    /// Remote commands refused (by the bridge's policy or by the daemon).
    pub commands_refused: u64,
}

struct Subscriptions {
    state: StateSubscriber,
    diagnostics: DiagnosticsSubscriber,
    events: EventSubscriber,
    commands: CommandClient,
    _node: ClientNode,
}

impl Subscriptions {
    fn open(axis: &AxisName) -> Result<Self, ShmError> {
        let node = ClientNode::new(axis, "bridge-zenoh")?;
        Ok(Self {
            state: node.open_state(STATE_BUFFER)?,
            diagnostics: node.open_diagnostics()?,
            events: node.open_events()?,
            commands: node.open_commands()?,
            _node: node,
        })
    }
}

struct Publishers {
    state: Publisher<'static>,
    diagnostics: Publisher<'static>,
    events: Publisher<'static>,
}

struct Queryables {
    status: Queryable<RingChannelHandler<Query>>,
    config: Queryable<RingChannelHandler<Query>>,
    schemas: Queryable<RingChannelHandler<Query>>,
    commands: Queryable<RingChannelHandler<Query>>,
}

fn declare_error(key: &str) -> impl Fn(zenoh::Error) -> RemoteError + '_ {
    move |error| RemoteError::Declare {
        key: key.to_owned(),
        reason: error.to_string(),
    }
}

fn json_encoding(name: &str) -> Encoding {
    Encoding::APPLICATION_JSON.with_schema(encoding_schema(name))
}

fn publisher(
    session: &Session,
    key: String,
    name: &str,
) -> Result<Publisher<'static>, RemoteError> {
    session
        .declare_publisher(key.clone())
        .encoding(json_encoding(name))
        .congestion_control(CongestionControl::Drop)
        .wait()
        .map_err(declare_error(&key))
}

fn queryable(
    session: &Session,
    key: String,
) -> Result<Queryable<RingChannelHandler<Query>>, RemoteError> {
    session
        .declare_queryable(key.clone())
        .with(RingChannel::new(QUERY_RING))
        .wait()
        .map_err(declare_error(&key))
}

/// The zenoh side of one axis: session, publishers, queryables and its shm subscriptions.
pub struct RemoteLink {
    options: RemoteOptions,
    axis: String,
    session: Session,
    publishers: Publishers,
    queryables: Queryables,
    shm: Subscriptions,
    latest_state: Option<StateSample>,
    /// When the latest state sample arrived.
    latest_state_at: Option<Instant>,
    latest_diagnostics: Option<Diagnostics>,
    counts: RemoteCounts,
}

impl RemoteLink {
    /// Opens the session and declares the keys of `axis`.
    pub fn start(axis: &AxisName, options: RemoteOptions) -> Result<Self, RemoteError> {
        Self::start_on(axis, Subscriptions::open(axis)?, options)
    }

    fn start_on(
        axis: &AxisName,
        shm: Subscriptions,
        options: RemoteOptions,
    ) -> Result<Self, RemoteError> {
        let session = options.session.open()?;
        let keys: &Keys = &options.keys;
        let publishers = Publishers {
            state: publisher(&session, keys.state(), "state")?,
            diagnostics: publisher(&session, keys.diagnostics(), "diagnostics")?,
            events: publisher(&session, keys.events(), "events")?,
        };
        let queryables = Queryables {
            status: queryable(&session, keys.status())?,
            config: queryable(&session, keys.config())?,
            schemas: queryable(&session, keys.schemas())?,
            commands: queryable(&session, keys.commands())?,
        };
        tracing::info!(
            keys = keys.prefix(),
            mode = ?options.session.mode,
            listen = ?options.session.listen,
            connect = ?options.session.connect,
            authentication = options.session.auth.dictionary_file.is_some(),
            commands = options.commands.enabled,
            state_rate_hz = options.state_rate_hz,
            zid = %session.zid(),
            "zenoh side up"
        );
        Ok(Self {
            axis: axis.to_string(),
            options,
            session,
            publishers,
            queryables,
            shm,
            latest_state: None,
            latest_state_at: None,
            latest_diagnostics: None,
            counts: RemoteCounts::default(),
        })
    }

    fn put<T: Serialize>(
        publisher: &Publisher<'static>,
        seq: &mut u64,
        errors: &mut u64,
        message: T,
    ) {
        *seq += 1;
        let envelope = Envelope { seq: *seq, message };
        match serde_json::to_vec(&envelope) {
            Ok(bytes) => {
                if publisher.put(bytes).wait().is_err() {
                    *errors += 1;
                }
            }
            Err(_) => *errors += 1,
        }
    }

    fn status(&self) -> Status {
        Status {
            wire_version: WIRE_VERSION,
            site: self.options.site.clone(),
            axis: self.axis.clone(),
            daemon_connected: self
                .latest_state_at
                .is_some_and(|at| at.elapsed() < DAEMON_STALE_AFTER),
            state_received: self.counts.state_received,
            published: self.counts.published,
            state_rate_hz: self.options.state_rate_hz,
            state: self.latest_state,
        }
    }

    /// Answers one query of `kind` (`status`, `config`, `schema`).
    fn answer(&self, kind: &str, query: &Query) {
        let key = query.key_expr().clone();
        let reply = match kind {
            "status" => serde_json::to_vec(&self.status()).map(|b| (b, "status")),
            "config" => match &self.latest_diagnostics {
                Some(d) => {
                    serde_json::to_vec(&EffectiveConfig::from_diagnostics(d)).map(|b| (b, "config"))
                }
                None => {
                    let _ = query
                        .reply_err("no diagnostics from the daemon yet".to_owned())
                        .wait();
                    return;
                }
            },
            _ => {
                let name = key.as_str().rsplit('/').next().unwrap_or("");
                match wire::schema(name) {
                    Some(schema) => serde_json::to_vec(&schema).map(|b| (b, "schema")),
                    None => {
                        let _ = query
                            .reply_err(format!(
                                "no schema {name:?}; one of {:?}",
                                wire::SCHEMA_NAMES
                            ))
                            .wait();
                        return;
                    }
                }
            }
        };
        if let Ok((bytes, name)) = reply {
            let _ = query.reply(key, bytes).encoding(json_encoding(name)).wait();
        }
    }

    /// Handles one command query: the policy, the daemon's command path, the reply.
    fn command(&mut self, query: &Query) {
        let key = query.key_expr().clone();
        let kind = key.as_str().rsplit('/').next().unwrap_or("").to_owned();
        let prefix = self.options.keys.prefix().to_owned();
        // the origin the sender claims (its attachment), beside what zenoh enforced: only a user
        // allowed this kind reaches here (access control at ingress, docs/remote.md#commands)
        let origin = query
            .attachment()
            .and_then(|a| a.try_to_string().ok().map(|s| s.into_owned()))
            .unwrap_or_else(|| "(no attachment)".to_owned());
        let payload = query
            .payload()
            .map(|p| p.to_bytes().into_owned())
            .unwrap_or_default();
        let outcome = commands::decode(&self.options.commands, &prefix, key.as_str(), &payload)
            .and_then(|c| {
                commands::apply(&mut self.shm.commands, &c, self.options.commands.timeout)
                    .map(|reply| (c, reply))
            });
        match outcome {
            Ok((command, reply)) => {
                if reply.accepted {
                    self.counts.commands_accepted += 1;
                } else {
                    self.counts.commands_refused += 1;
                }
                tracing::info!(
                    kind,
                    ?command,
                    origin,
                    accepted = reply.accepted,
                    text = reply.text,
                    "remote command"
                );
                if let Ok(bytes) = serde_json::to_vec(&reply) {
                    let _ = query
                        .reply(key, bytes)
                        .encoding(json_encoding("command_reply"))
                        .wait();
                }
            }
            Err(refusal) => {
                self.counts.commands_refused += 1;
                tracing::warn!(kind, origin, %refusal, "remote command refused");
                let text =
                    serde_json::json!({"refused": refusal.to_string(), "code": refusal.code()})
                        .to_string();
                let _ = query.reply_err(text).wait();
            }
        }
    }

    fn answer_queries(&mut self) {
        let mut answered = 0;
        while answered < QUERIES_PER_TICK {
            let Ok(Some(query)) = self.queryables.commands.try_recv() else {
                break;
            };
            self.command(&query);
            answered += 1;
        }
        for kind in ["status", "config", "schema"] {
            while answered < QUERIES_PER_TICK {
                let queryable = match kind {
                    "status" => &self.queryables.status,
                    "config" => &self.queryables.config,
                    _ => &self.queryables.schemas,
                };
                let Ok(Some(query)) = queryable.try_recv() else {
                    break;
                };
                self.answer(kind, &query);
                answered += 1;
            }
        }
        self.counts.queries += answered as u64;
    }

    /// Runs until `stop` is set; returns the counts.
    pub fn run(mut self, stop: &AtomicBool) -> Result<RemoteCounts, RemoteError> {
        let mut state_gate = Decimator::new(self.options.state_rate_hz);
        let mut diagnostics_gate = Decimator::new(self.options.diagnostics_rate_hz);
        while !stop.load(Ordering::Relaxed) {
            let mut busy = false;
            while let Some(sample) = self.shm.state.receive()? {
                busy = true;
                self.counts.state_received += 1;
                if state_gate.pass(sample.monotonic_ns) {
                    Self::put(
                        &self.publishers.state,
                        &mut self.counts.published.state,
                        &mut self.counts.publish_errors,
                        sample,
                    );
                }
                self.latest_state = Some(sample);
                self.latest_state_at = Some(Instant::now());
            }
            while let Some(diagnostics) = self.shm.diagnostics.receive()? {
                busy = true;
                if diagnostics_gate.pass(diagnostics.monotonic_ns) {
                    Self::put(
                        &self.publishers.diagnostics,
                        &mut self.counts.published.diagnostics,
                        &mut self.counts.publish_errors,
                        diagnostics,
                    );
                }
                self.latest_diagnostics = Some(diagnostics);
            }
            while let Some(event) = self.shm.events.receive()? {
                busy = true;
                Self::put(
                    &self.publishers.events,
                    &mut self.counts.published.events,
                    &mut self.counts.publish_errors,
                    event,
                );
            }
            self.answer_queries();
            if !busy {
                std::thread::sleep(self.options.poll);
            }
        }
        tracing::info!(?self.counts, "zenoh side stopped");
        let _ = self.session.close().wait();
        Ok(self.counts)
    }
}

/// Waits for the daemon on `axis` (up to `wait`, `None`: until stopped), runs the zenoh side
/// until `stop` is set and returns its counts. `Ok(None)`: stopped before the daemon appeared.
pub fn serve(
    axis: &AxisName,
    options: &RemoteOptions,
    wait: Option<Duration>,
    stop: &AtomicBool,
) -> Result<Option<RemoteCounts>, RemoteError> {
    let Some(shm) = shm_schema::wait_for_daemon(|| Subscriptions::open(axis), stop, wait)? else {
        if stop.load(Ordering::Relaxed) {
            return Ok(None);
        }
        return Err(RemoteError::GaveUp { axis: axis.clone() });
    };
    RemoteLink::start_on(axis, shm, options.clone())?
        .run(stop)
        .map(Some)
}
