//! [`ClientNode`]: the logger's and the supervisor's end of the services of one axis.
//!
//! Clients only ever *open* services (never create them), so a tool started before the daemon
//! gets [`ShmError::DaemonNotRunning`] and can wait; a tool of another schema version gets
//! [`ShmError::SchemaMismatch`] naming the version the daemon speaks. Attaching or detaching a
//! client never disturbs the daemon: its publishers discard instead of waiting.

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use iceoryx2::node::Node;
use iceoryx2::port::client::Client;
use iceoryx2::port::listener::Listener;
use iceoryx2::port::subscriber::Subscriber;
use iceoryx2::prelude::{CallbackProgression, Config};
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenError;
use iceoryx2::service::builder::request_response::RequestResponseOpenError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::port_factory::request_response::PortFactory as ReqResFactory;
use iceoryx2::service::port_factory::PortFactory as _;
use iceoryx2::service::Service as _;

use crate::command::{Command, CommandRequest, CommandResponse};
use crate::diagnostics::Diagnostics;
use crate::error::ShmError;
use crate::events::EventRecord;
use crate::names::{axis_prefix, version_of_service_name, AxisName, ServiceNames, SCHEMA_VERSION};
use crate::node::{
    build_node, command_service_builder, diagnostics_service_builder, event_service_builder,
    inputs_service_builder, keyframe_service_builder, state_ready_service_builder,
    state_service_builder, ShmNodeOptions, ShmService, INPUT_BUFFER_MAX, INPUT_HISTORY,
    KEYFRAME_HISTORY,
};
use crate::replay::{Keyframe, LoopInput};
use crate::state::StateSample;

/// A client process's node on one axis.
pub struct ClientNode {
    axis: AxisName,
    names: ServiceNames,
    options: ShmNodeOptions,
    node: Node<ShmService>,
}

impl std::fmt::Debug for ClientNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ClientNode")
            .field("axis", &self.axis)
            .finish()
    }
}

impl ClientNode {
    /// A node for `role` (e.g. `logger`, `supervisor`) on `axis`; cleans up dead nodes first.
    pub fn new(axis: &AxisName, role: &str) -> Result<Self, ShmError> {
        Self::with_options(axis, role, ShmNodeOptions::default())
    }

    /// As [`Self::new`], for a daemon that created its services with non-default `options`.
    pub fn with_options(
        axis: &AxisName,
        role: &str,
        options: ShmNodeOptions,
    ) -> Result<Self, ShmError> {
        let node = build_node(&format!("pneuma-{role}-{axis}"))?;
        Ok(Self {
            axis: axis.clone(),
            names: ServiceNames::for_axis(axis),
            options,
            node,
        })
    }

    /// The axis.
    pub fn axis(&self) -> &AxisName {
        &self.axis
    }

    /// Subscribes to `state` with a buffer of `buffer_size` samples (at most the service's
    /// 4096; size it for the longest pause between two receives at 1 kHz).
    pub fn open_state(&self, buffer_size: usize) -> Result<StateSubscriber, ShmError> {
        let service = state_service_builder(&self.node, &self.names, &self.options)?
            .open()
            .map_err(|error| self.pub_sub_open_error(&self.names.state, error))?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer_size.clamp(1, self.options.state_buffer_max))
            .create()
            .map_err(|error| {
                ShmError::iceoryx(format!("subscribe to {}", self.names.state), error)
            })?;
        Ok(StateSubscriber {
            axis: self.axis.clone(),
            service,
            subscriber,
        })
    }

    /// Listens to `state_ready`: [`StateReadyListener::wait`] returns as soon as the daemon has
    /// published state samples. Fails when the daemon offers no such event (then poll).
    pub fn open_state_ready(&self) -> Result<StateReadyListener, ShmError> {
        let service = state_ready_service_builder(&self.node, &self.names, &self.options)?
            .open()
            .map_err(|error| {
                ShmError::iceoryx(format!("open service {}", self.names.state_ready), error)
            })?;
        let listener = service.listener_builder().create().map_err(|error| {
            ShmError::iceoryx(format!("listen to {}", self.names.state_ready), error)
        })?;
        Ok(StateReadyListener { listener })
    }

    /// Subscribes to `diagnostics` (the latest record arrives at once when there is one).
    pub fn open_diagnostics(&self) -> Result<DiagnosticsSubscriber, ShmError> {
        let service = diagnostics_service_builder(&self.node, &self.names, &self.options)?
            .open()
            .map_err(|error| self.pub_sub_open_error(&self.names.diagnostics, error))?;
        let subscriber = service.subscriber_builder().create().map_err(|error| {
            ShmError::iceoryx(format!("subscribe to {}", self.names.diagnostics), error)
        })?;
        Ok(DiagnosticsSubscriber {
            _service: service,
            subscriber,
        })
    }

    /// Subscribes to `events`, receiving up to the service's history of recent events first.
    pub fn open_events(&self) -> Result<EventSubscriber, ShmError> {
        let service = event_service_builder(&self.node, &self.names, &self.options)?
            .open()
            .map_err(|error| self.pub_sub_open_error(&self.names.events, error))?;
        let subscriber = service
            .subscriber_builder()
            .history_request(self.options.event_history)
            .create()
            .map_err(|error| {
                ShmError::iceoryx(format!("subscribe to {}", self.names.events), error)
            })?;
        Ok(EventSubscriber {
            _service: service,
            subscriber,
        })
    }

    /// Subscribes to `inputs` with a buffer of `buffer_size` records (at most
    /// [`crate::node::INPUT_BUFFER_MAX`]), receiving the service's history first.
    pub fn open_inputs(&self, buffer_size: usize) -> Result<InputSubscriber, ShmError> {
        let service = inputs_service_builder(&self.node, &self.names, &self.options)?
            .open()
            .map_err(|error| self.pub_sub_open_error(&self.names.inputs, error))?;
        let subscriber = service
            .subscriber_builder()
            .buffer_size(buffer_size.clamp(1, INPUT_BUFFER_MAX))
            .history_request(INPUT_HISTORY.min(buffer_size))
            .create()
            .map_err(|error| {
                ShmError::iceoryx(format!("subscribe to {}", self.names.inputs), error)
            })?;
        Ok(InputSubscriber {
            _service: service,
            subscriber,
        })
    }

    /// Subscribes to `keyframes`, receiving the latest ones kept for late subscribers first.
    pub fn open_keyframes(&self) -> Result<KeyframeSubscriber, ShmError> {
        let service = keyframe_service_builder(&self.node, &self.names, &self.options)?
            .open()
            .map_err(|error| self.pub_sub_open_error(&self.names.keyframes, error))?;
        let subscriber = service
            .subscriber_builder()
            .history_request(KEYFRAME_HISTORY)
            .create()
            .map_err(|error| {
                ShmError::iceoryx(format!("subscribe to {}", self.names.keyframes), error)
            })?;
        Ok(KeyframeSubscriber {
            _service: service,
            subscriber,
        })
    }

    /// A command client.
    pub fn open_commands(&self) -> Result<CommandClient, ShmError> {
        let service = command_service_builder(&self.node, &self.names, &self.options)?
            .open()
            .map_err(|error| self.req_res_open_error(&self.names.command, error))?;
        let client = service.client_builder().create().map_err(|error| {
            ShmError::iceoryx(format!("create client on {}", self.names.command), error)
        })?;
        Ok(CommandClient {
            axis: self.axis.clone(),
            service,
            client,
            next_request_id: 1,
        })
    }

    fn pub_sub_open_error(&self, service: &str, error: PublishSubscribeOpenError) -> ShmError {
        match error {
            PublishSubscribeOpenError::DoesNotExist => self.not_found(),
            PublishSubscribeOpenError::InsufficientPermissions => ShmError::PermissionDenied {
                resource: service.to_owned(),
            },
            PublishSubscribeOpenError::IncompatibleTypes => self.type_mismatch(),
            other => ShmError::iceoryx(format!("open service {service}"), other),
        }
    }

    fn req_res_open_error(&self, service: &str, error: RequestResponseOpenError) -> ShmError {
        match error {
            RequestResponseOpenError::DoesNotExist => self.not_found(),
            RequestResponseOpenError::InsufficientPermissions => ShmError::PermissionDenied {
                resource: service.to_owned(),
            },
            RequestResponseOpenError::IncompatibleRequestOrResponseType => self.type_mismatch(),
            other => ShmError::iceoryx(format!("open service {service}"), other),
        }
    }

    /// Our version's service does not exist: is another version served?
    fn not_found(&self) -> ShmError {
        let found = served_schema_versions(&self.axis);
        if found.iter().any(|version| *version != SCHEMA_VERSION)
            && !found.contains(&SCHEMA_VERSION)
        {
            ShmError::SchemaMismatch {
                axis: self.axis.clone(),
                found,
                expected: SCHEMA_VERSION,
            }
        } else {
            ShmError::DaemonNotRunning {
                axis: self.axis.clone(),
            }
        }
    }

    /// Same name, same version, different payload layout (a build of other sources).
    fn type_mismatch(&self) -> ShmError {
        ShmError::SchemaMismatch {
            axis: self.axis.clone(),
            found: vec![SCHEMA_VERSION],
            expected: SCHEMA_VERSION,
        }
    }
}

/// Pause between two attempts of [`wait_for_daemon`].
pub const ATTACH_RETRY: Duration = Duration::from_millis(50);

/// Calls `open` (a client's subscriptions, all of them: a daemon creates its services one
/// after the other) until it succeeds, every [`ATTACH_RETRY`] while the daemon is not there
/// ([`ShmError::DaemonNotRunning`], logged once); `Ok(None)` when `stop` is set or `limit` has
/// passed (`None`: no limit); any other error at once. What the logger and the bridge wait with.
pub fn wait_for_daemon<T>(
    mut open: impl FnMut() -> Result<T, ShmError>,
    stop: &AtomicBool,
    limit: Option<Duration>,
) -> Result<Option<T>, ShmError> {
    let started = Instant::now();
    let mut told = false;
    loop {
        match open() {
            Ok(opened) => return Ok(Some(opened)),
            Err(error @ ShmError::DaemonNotRunning { .. }) => {
                if !told {
                    tracing::info!("{error}; waiting for it");
                    told = true;
                }
            }
            Err(error) => return Err(error),
        }
        if stop.load(Ordering::Relaxed) || limit.is_some_and(|limit| started.elapsed() >= limit) {
            return Ok(None);
        }
        std::thread::sleep(ATTACH_RETRY);
    }
}

/// The schema versions of the services that exist under `pneuma/<axis>/`, ascending.
pub fn served_schema_versions(axis: &AxisName) -> Vec<u32> {
    let prefix = axis_prefix(axis);
    let mut versions = Vec::new();
    let listed = ShmService::list(Config::global_config(), |details| {
        let name = details.static_details.name().as_str();
        if name.starts_with(&prefix) {
            if let Some(version) = version_of_service_name(axis, name) {
                versions.push(version);
            }
        }
        CallbackProgression::Continue
    });
    if let Err(error) = listed {
        tracing::debug!(?error, "listing services failed");
    }
    versions.sort_unstable();
    versions.dedup();
    versions
}

fn check_version(payload: &'static str, got: u32) -> Result<(), ShmError> {
    if got == SCHEMA_VERSION {
        Ok(())
    } else {
        Err(ShmError::PayloadVersion {
            payload,
            got,
            expected: SCHEMA_VERSION,
        })
    }
}

/// A listener on `state_ready` ([`ClientNode::open_state_ready`]).
pub struct StateReadyListener {
    listener: Listener<ShmService>,
}

impl StateReadyListener {
    /// Waits until the daemon notifies that state samples were published, or `timeout`
    /// passed; `true` when notified. Collects every notification pending, so one wait follows
    /// one batch.
    pub fn wait(&self, timeout: Duration) -> Result<bool, ShmError> {
        self.listener
            .timed_wait(|_| {}, timeout)
            .map(|notifications| notifications > 0)
            .map_err(|error| ShmError::iceoryx("wait on state_ready", error))
    }
}

/// A subscription to `state`.
pub struct StateSubscriber {
    axis: AxisName,
    service: PubSubFactory<ShmService, StateSample, ()>,
    subscriber: Subscriber<ShmService, StateSample, ()>,
}

impl StateSubscriber {
    /// The next buffered sample, copied out of shared memory; `None` when the buffer is empty.
    pub fn receive(&self) -> Result<Option<StateSample>, ShmError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                let state = *sample.payload();
                check_version("StateSample", state.schema_version)?;
                Ok(Some(state))
            }
            Ok(None) => Ok(None),
            Err(error) => Err(ShmError::iceoryx(
                format!("receive state on axis {}", self.axis),
                error,
            )),
        }
    }

    /// Whether a daemon (publisher) is attached to the service.
    pub fn publisher_connected(&self) -> bool {
        self.service.dynamic_config().number_of_publishers() > 0
    }

    /// Waits up to `timeout` for the next sample (polling every `poll` interval).
    pub fn receive_timeout(
        &self,
        timeout: Duration,
        poll: Duration,
    ) -> Result<Option<StateSample>, ShmError> {
        let deadline = Instant::now() + timeout;
        loop {
            if let Some(sample) = self.receive()? {
                return Ok(Some(sample));
            }
            if Instant::now() >= deadline {
                return Ok(None);
            }
            std::thread::sleep(poll);
        }
    }
}

/// A subscription to `diagnostics`.
pub struct DiagnosticsSubscriber {
    _service: PubSubFactory<ShmService, Diagnostics, ()>,
    subscriber: Subscriber<ShmService, Diagnostics, ()>,
}

impl DiagnosticsSubscriber {
    /// The next buffered record; `None` when empty.
    pub fn receive(&self) -> Result<Option<Diagnostics>, ShmError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                let diagnostics = *sample.payload();
                check_version("Diagnostics", diagnostics.schema_version)?;
                Ok(Some(diagnostics))
            }
            Ok(None) => Ok(None),
            Err(error) => Err(ShmError::iceoryx("receive diagnostics", error)),
        }
    }
}

/// A subscription to `events`.
pub struct EventSubscriber {
    _service: PubSubFactory<ShmService, EventRecord, ()>,
    subscriber: Subscriber<ShmService, EventRecord, ()>,
}

impl EventSubscriber {
    /// The next buffered event; `None` when empty.
    pub fn receive(&self) -> Result<Option<EventRecord>, ShmError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                let event = *sample.payload();
                check_version("EventRecord", event.schema_version)?;
                Ok(Some(event))
            }
            Ok(None) => Ok(None),
            Err(error) => Err(ShmError::iceoryx("receive events", error)),
        }
    }
}

/// A subscription to `inputs`.
pub struct InputSubscriber {
    _service: PubSubFactory<ShmService, LoopInput, ()>,
    subscriber: Subscriber<ShmService, LoopInput, ()>,
}

impl InputSubscriber {
    /// The next buffered record; `None` when empty.
    pub fn receive(&self) -> Result<Option<LoopInput>, ShmError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                let input = *sample.payload();
                check_version("LoopInput", input.schema_version)?;
                Ok(Some(input))
            }
            Ok(None) => Ok(None),
            Err(error) => Err(ShmError::iceoryx("receive inputs", error)),
        }
    }
}

/// A subscription to `keyframes`.
pub struct KeyframeSubscriber {
    _service: PubSubFactory<ShmService, Keyframe, ()>,
    subscriber: Subscriber<ShmService, Keyframe, ()>,
}

impl KeyframeSubscriber {
    /// The next buffered keyframe (boxed: 16 KiB); `None` when empty.
    pub fn receive(&self) -> Result<Option<Box<Keyframe>>, ShmError> {
        match self.subscriber.receive() {
            Ok(Some(sample)) => {
                let keyframe = Box::new(*sample.payload());
                check_version("Keyframe", keyframe.schema_version)?;
                Ok(Some(keyframe))
            }
            Ok(None) => Ok(None),
            Err(error) => Err(ShmError::iceoryx("receive keyframes", error)),
        }
    }
}

/// A client of the `command` service.
pub struct CommandClient {
    axis: AxisName,
    service: ReqResFactory<ShmService, CommandRequest, (), CommandResponse, ()>,
    client: Client<ShmService, CommandRequest, (), CommandResponse, ()>,
    next_request_id: u64,
}

impl CommandClient {
    /// Whether a daemon (server) is attached.
    pub fn server_connected(&self) -> bool {
        self.service.dynamic_config().number_of_servers() > 0
    }

    /// Sends `command` and waits up to `timeout` for the daemon's answer. The request carries
    /// the deadline now + `timeout` (CLOCK_MONOTONIC): the daemon drops it, never applies it,
    /// once the client has stopped waiting.
    pub fn send(
        &mut self,
        command: &Command,
        timeout: Duration,
    ) -> Result<CommandResponse, ShmError> {
        let deadline_ns = crate::monotonic_now_ns().saturating_add(timeout.as_nanos() as u64);
        self.send_request(command.to_request(0).with_deadline(deadline_ns), timeout)
    }

    /// Sends a raw request (its `request_id` is replaced) and waits for the answer; for tests
    /// of the daemon's handling of malformed requests.
    pub fn send_request(
        &mut self,
        mut request: CommandRequest,
        timeout: Duration,
    ) -> Result<CommandResponse, ShmError> {
        if !self.server_connected() {
            return Err(ShmError::DaemonNotRunning {
                axis: self.axis.clone(),
            });
        }
        request.request_id = self.next_request_id;
        self.next_request_id += 1;
        let pending = self
            .client
            .send_copy(request)
            .map_err(|error| ShmError::iceoryx("send command request", error))?;
        let deadline = Instant::now() + timeout;
        loop {
            match pending.receive() {
                Ok(Some(response)) => {
                    let response = *response.payload();
                    check_version("CommandResponse", response.schema_version)?;
                    if response.request_id == request.request_id {
                        return Ok(response);
                    }
                }
                Ok(None) => {}
                Err(error) => return Err(ShmError::iceoryx("receive command response", error)),
            }
            if Instant::now() >= deadline {
                return Err(ShmError::Timeout {
                    timeout_ms: timeout.as_millis() as u64,
                });
            }
            std::thread::sleep(Duration::from_micros(500));
        }
    }
}
