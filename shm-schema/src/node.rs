//! [`ShmNode`]: the daemon's end of the services, for its (non real-time) service thread.
//!
//! Create it before the control loop starts: it cleans up what a crashed earlier run left,
//! creates every service and port, and refuses to start when another daemon serves the axis.
//! Then, per cycle, [`ShmNode::publish_state`] never blocks: when a subscriber's buffer is full
//! the sample is discarded for that subscriber and counted ([`PublishStats`]). Commands are
//! served by [`ShmNode::poll_commands`]; each is decoded, handed to the caller's handler
//! (which applies [`crate::Command::validate`] and [`crate::Command::check_state`] and queues it to the
//! RT thread), answered, and logged as an event.
//!
//! The node uses iceoryx2's `ipc_threadsafe` service flavour so that an `ShmNode` can be built
//! in one thread and moved into another.

use iceoryx2::node::Node;
use iceoryx2::port::backpressure_strategy::BackpressureStrategy;
use iceoryx2::port::notifier::Notifier;
use iceoryx2::port::publisher::{Publisher, PublisherCreateError};
use iceoryx2::port::server::Server;
use iceoryx2::port::update_connections::UpdateConnections;
use iceoryx2::service::builder::publish_subscribe::PublishSubscribeOpenOrCreateError;
use iceoryx2::service::port_factory::publish_subscribe::PortFactory as PubSubFactory;
use iceoryx2::service::port_factory::request_response::PortFactory as ReqResFactory;
use iceoryx2::service::port_factory::server::ServerCreateError;
use iceoryx2::service::port_factory::PortFactory as _;

use crate::command::{Command, CommandRequest, CommandResponse};
use crate::diagnostics::Diagnostics;
use crate::error::ShmError;
use crate::events::{EventKind, EventRecord};
use crate::names::{AxisName, ServiceNames, SCHEMA_VERSION};
use crate::replay::{Keyframe, LoopInput};
use crate::state::{MachineState, StateSample};
use crate::text::FixedText;
// the services' settings lived here; their old paths stay valid
pub(crate) use crate::services::{
    build_node, command_service_builder, diagnostics_service_builder, event_service_builder,
    inputs_service_builder, keyframe_service_builder, state_ready_service_builder,
    state_service_builder,
};
pub use crate::services::{
    ShmNodeOptions, ShmService, INPUT_BUFFER_MAX, INPUT_HISTORY, KEYFRAME_HISTORY,
    REPLAY_SUBSCRIBERS_MAX,
};

/// Counters of the daemon's publishing, for its diagnostics.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct PublishStats {
    /// State samples handed to iceoryx2.
    pub state_published: u64,
    /// Deliveries short of the subscriber count at the send (one per subscriber per sample): a
    /// subscriber whose buffer was full, or one that was leaving at that moment; plus samples
    /// that could not be loaned or sent at all.
    pub state_discarded: u64,
    /// Diagnostics records published.
    pub diagnostics_published: u64,
    /// Events published.
    pub events_published: u64,
    /// Commands answered.
    pub commands_answered: u64,
    /// Input records short of the subscriber count at the send.
    pub inputs_discarded: u64,
    /// Keyframes published.
    pub keyframes_published: u64,
}

type StatePublisher = Publisher<ShmService, StateSample, ()>;
type CommandActiveRequest =
    iceoryx2::active_request::ActiveRequest<ShmService, CommandRequest, (), CommandResponse, ()>;

/// Most requests held for a later answer at once ([`ShmNode::receive_commands`]).
pub const MAX_DEFERRED: usize = 16;

/// What a [`ShmNode::receive_commands`] handler does with a request.
#[derive(Debug, Clone, Copy)]
pub enum CommandDisposition {
    /// Answer now.
    Answer(CommandResponse),
    /// Answer later with [`ShmNode::answer_deferred`] and the request's token.
    Defer,
}

/// A decoded request as a [`ShmNode::receive_commands`] handler sees it.
#[derive(Debug, Clone, Copy)]
pub struct ReceivedCommand {
    /// The token to answer a deferred request with.
    pub token: u64,
    /// The command.
    pub command: Command,
    /// The client's deadline, CLOCK_MONOTONIC ns (0: none given).
    pub deadline_ns: u64,
}

struct Deferred {
    token: u64,
    kind_code: u32,
    request_id: u64,
    active: CommandActiveRequest,
}

/// The daemon's end of the services of one axis. See the module docs.
pub struct ShmNode {
    axis: AxisName,
    names: ServiceNames,
    node: Node<ShmService>,
    state_service: PubSubFactory<ShmService, StateSample, ()>,
    state_publisher: StatePublisher,
    diagnostics_publisher: Publisher<ShmService, Diagnostics, ()>,
    event_publisher: Publisher<ShmService, EventRecord, ()>,
    inputs_service: PubSubFactory<ShmService, LoopInput, ()>,
    inputs_publisher: Publisher<ShmService, LoopInput, ()>,
    keyframe_publisher: Publisher<ShmService, Keyframe, ()>,
    /// The `state_ready` notifier; `None` when the event service could not be had (clients
    /// then poll, as without it).
    state_ready: Option<Notifier<ShmService>>,
    _command_service: ReqResFactory<ShmService, CommandRequest, (), CommandResponse, ()>,
    command_server: Server<ShmService, CommandRequest, (), CommandResponse, ()>,
    /// Requests the handler answers later ([`ShmNode::receive_commands`]).
    deferred: Vec<Deferred>,
    next_token: u64,
    next_event_sequence: u64,
    last_state: StateSample,
    stats: PublishStats,
}

impl std::fmt::Debug for ShmNode {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ShmNode")
            .field("axis", &self.axis)
            .field("stats", &self.stats)
            .finish()
    }
}

impl ShmNode {
    /// Creates the node and every service and port of `axis`.
    /// Fails with [`ShmError::AlreadyServed`] when another daemon runs on the axis.
    pub fn create(axis: &AxisName, options: &ShmNodeOptions) -> Result<Self, ShmError> {
        let names = ServiceNames::for_axis(axis);
        let node = build_node(&format!("pneumad-{axis}"))?;

        let open_or_create_error = |service: &str, error: PublishSubscribeOpenOrCreateError| {
            ShmError::iceoryx(format!("open or create service {service}"), error)
        };
        let state_service = state_service_builder(&node, &names, options)?
            .open_or_create()
            .map_err(|error| open_or_create_error(&names.state, error))?;
        let diagnostics_service = diagnostics_service_builder(&node, &names, options)?
            .open_or_create()
            .map_err(|error| open_or_create_error(&names.diagnostics, error))?;
        let event_service = event_service_builder(&node, &names, options)?
            .open_or_create()
            .map_err(|error| open_or_create_error(&names.events, error))?;
        let inputs_service = inputs_service_builder(&node, &names, options)?
            .open_or_create()
            .map_err(|error| open_or_create_error(&names.inputs, error))?;
        let keyframe_service = keyframe_service_builder(&node, &names, options)?
            .open_or_create()
            .map_err(|error| open_or_create_error(&names.keyframes, error))?;
        let command_service = command_service_builder(&node, &names, options)?
            .open_or_create()
            .map_err(|error| {
                ShmError::iceoryx(format!("open or create service {}", names.command), error)
            })?;

        let publisher_error = |service: &str, error: PublisherCreateError| match error {
            PublisherCreateError::ExceedsMaxSupportedPublishers => {
                ShmError::AlreadyServed { axis: axis.clone() }
            }
            other => ShmError::iceoryx(format!("create publisher on {service}"), other),
        };
        let state_publisher = state_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(2)
            .create()
            .map_err(|error| publisher_error(&names.state, error))?;
        let diagnostics_publisher = diagnostics_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|error| publisher_error(&names.diagnostics, error))?;
        let event_publisher = event_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|error| publisher_error(&names.events, error))?;
        let inputs_publisher = inputs_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(2)
            .create()
            .map_err(|error| publisher_error(&names.inputs, error))?;
        let keyframe_publisher = keyframe_service
            .publisher_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .max_loaned_samples(1)
            .create()
            .map_err(|error| publisher_error(&names.keyframes, error))?;
        let command_server = command_service
            .server_builder()
            .backpressure_strategy(BackpressureStrategy::DiscardData)
            .create()
            .map_err(|error| match error {
                ServerCreateError::ExceedsMaxSupportedServers => {
                    ShmError::AlreadyServed { axis: axis.clone() }
                }
                other => ShmError::iceoryx(format!("create server on {}", names.command), other),
            })?;

        let state_ready = state_ready_service_builder(&node, &names, options)
            .and_then(|builder| {
                builder.open_or_create().map_err(|error| {
                    ShmError::iceoryx(
                        format!("open or create service {}", names.state_ready),
                        error,
                    )
                })
            })
            .and_then(|service| {
                service.notifier_builder().create().map_err(|error| {
                    ShmError::iceoryx(format!("create notifier on {}", names.state_ready), error)
                })
            });
        let state_ready = match state_ready {
            Ok(notifier) => Some(notifier),
            Err(error) => {
                tracing::warn!(%error, "no state_ready event: clients poll for state samples");
                None
            }
        };

        tracing::info!(axis = %axis, schema = SCHEMA_VERSION, "shared-memory services created");
        Ok(Self {
            axis: axis.clone(),
            names,
            node,
            state_service,
            state_publisher,
            diagnostics_publisher,
            event_publisher,
            inputs_service,
            inputs_publisher,
            keyframe_publisher,
            state_ready,
            _command_service: command_service,
            command_server,
            deferred: Vec::with_capacity(MAX_DEFERRED),
            next_token: 1,
            next_event_sequence: 0,
            last_state: StateSample::default(),
            stats: PublishStats::default(),
        })
    }

    /// The axis served.
    pub fn axis(&self) -> &AxisName {
        &self.axis
    }

    /// The service names.
    pub fn names(&self) -> &ServiceNames {
        &self.names
    }

    /// State subscribers currently connected (loggers, supervisors).
    pub fn state_subscriber_count(&self) -> usize {
        self.state_service.dynamic_config().number_of_subscribers()
    }

    /// Publishing counters so far.
    pub fn stats(&self) -> PublishStats {
        self.stats
    }

    /// Publishes one state sample; never blocks. Returns the number of subscribers that got it;
    /// the ones whose buffer was full are counted in [`PublishStats::state_discarded`].
    pub fn publish_state(&mut self, sample: &StateSample) -> usize {
        self.last_state = *sample;
        self.stats.state_published += 1;
        let subscribers = self.state_service.dynamic_config().number_of_subscribers();
        let (delivered, failed) = match self.state_publisher.loan_uninit() {
            Ok(uninit) => match uninit.write_payload(*sample).send() {
                Ok(delivered) => (delivered, false),
                Err(error) => {
                    tracing::debug!(?error, "state sample not sent");
                    (0, true)
                }
            },
            Err(error) => {
                tracing::debug!(?error, "no state sample to loan");
                (0, true)
            }
        };
        let missed = subscribers.saturating_sub(delivered) as u64;
        self.stats.state_discarded += if failed { missed.max(1) } else { missed };
        delivered
    }

    /// Wakes the clients waiting on `state_ready` ([`crate::StateReadyListener`]); call it once
    /// after a batch of [`ShmNode::publish_state`]. Never blocks; a failure only costs the
    /// clients their wake-up (they also wake on their poll timeout).
    pub fn notify_state_ready(&self) {
        if let Some(notifier) = &self.state_ready {
            if let Err(error) = notifier.notify() {
                tracing::debug!(?error, "state_ready not notified");
            }
        }
    }

    /// Publishes one cycle's inputs (`inputs` service); never blocks. Returns the number of
    /// subscribers that got it; the others are counted in [`PublishStats::inputs_discarded`].
    pub fn publish_inputs(&mut self, input: &LoopInput) -> usize {
        let subscribers = self.inputs_service.dynamic_config().number_of_subscribers();
        let delivered = match self.inputs_publisher.loan_uninit() {
            Ok(uninit) => uninit.write_payload(*input).send().unwrap_or(0),
            Err(_) => 0,
        };
        self.stats.inputs_discarded += subscribers.saturating_sub(delivered) as u64;
        delivered
    }

    /// Publishes a keyframe (`keyframes` service, the latest kept for late subscribers);
    /// never blocks.
    pub fn publish_keyframe(&mut self, keyframe: &Keyframe) -> Result<(), ShmError> {
        let uninit = self.keyframe_publisher.loan_uninit().map_err(|error| {
            ShmError::iceoryx(format!("loan on {}", self.names.keyframes), error)
        })?;
        uninit.write_payload(*keyframe).send().map_err(|error| {
            ShmError::iceoryx(format!("publish on {}", self.names.keyframes), error)
        })?;
        self.stats.keyframes_published += 1;
        Ok(())
    }

    /// Publishes a diagnostics record (keeps the latest for late subscribers).
    pub fn publish_diagnostics(&mut self, diagnostics: &Diagnostics) -> Result<(), ShmError> {
        let mut record = *diagnostics;
        record.state_samples_discarded = self.stats.state_discarded;
        self.diagnostics_publisher
            .send_copy(record)
            .map_err(|error| {
                ShmError::iceoryx(format!("publish on {}", self.names.diagnostics), error)
            })?;
        self.stats.diagnostics_published += 1;
        Ok(())
    }

    /// Publishes an event stamped with the last published state's cycle and time; returns its
    /// sequence number.
    pub fn publish_event(&mut self, kind: EventKind, code: u32, detail: u32, text: &str) -> u64 {
        let sequence = self.next_event_sequence;
        self.next_event_sequence += 1;
        let record = EventRecord {
            schema_version: SCHEMA_VERSION,
            kind: kind as u32,
            sequence,
            cycle: self.last_state.cycle,
            monotonic_ns: self.last_state.monotonic_ns,
            t_s: self.last_state.t_s,
            code,
            detail,
            text: FixedText::new(text),
        };
        match self.event_publisher.send_copy(record) {
            Ok(_) => self.stats.events_published += 1,
            Err(error) => tracing::warn!(?error, sequence, "event not published"),
        }
        sequence
    }

    /// Answers every pending command request. `handler` gets each decoded command and returns
    /// the response (build it with [`CommandResponse::accepted`]/[`CommandResponse::rejected`];
    /// its `request_id` is filled in here). Undecodable requests are rejected without calling
    /// the handler. Each outcome is also published as an event. Returns how many were answered.
    ///
    /// Call it from the service thread every few milliseconds; it also connects new
    /// subscribers (so late ones get the event history at once).
    pub fn poll_commands<F>(&mut self, mut handler: F) -> Result<usize, ShmError>
    where
        F: FnMut(Command) -> CommandResponse,
    {
        self.update_connections();
        let mut answered = 0;
        loop {
            let active_request = match self.command_server.receive() {
                Ok(Some(request)) => request,
                Ok(None) => break,
                Err(error) => {
                    return Err(ShmError::iceoryx(
                        format!("receive on {}", self.names.command),
                        error,
                    ))
                }
            };
            let request = *active_request.payload();
            let current_state = self
                .last_state
                .machine_state()
                .unwrap_or(MachineState::Boot);
            let (kind_code, response) = match request.decode() {
                Ok(command) => (command.kind() as u32, handler(command)),
                Err(error) => (
                    request.kind,
                    CommandResponse::rejected(0, current_state, &error.rejection()),
                ),
            };
            self.send_answer(&active_request, kind_code, request.request_id, response);
            answered += 1;
        }
        Ok(answered)
    }

    /// Receives at most `budget` pending requests (and never more than [`MAX_DEFERRED`] held
    /// at once; the rest wait in iceoryx2's queue for the next call). `handler` answers each
    /// decoded one at once or defers it; undecodable requests are rejected without calling
    /// it. Never waits. Returns how many were received.
    pub fn receive_commands<F>(&mut self, budget: usize, mut handler: F) -> Result<usize, ShmError>
    where
        F: FnMut(ReceivedCommand) -> CommandDisposition,
    {
        self.update_connections();
        let mut received = 0;
        while received < budget && self.deferred.len() < MAX_DEFERRED {
            let active = match self.command_server.receive() {
                Ok(Some(request)) => request,
                Ok(None) => break,
                Err(error) => {
                    return Err(ShmError::iceoryx(
                        format!("receive on {}", self.names.command),
                        error,
                    ))
                }
            };
            received += 1;
            let request = *active.payload();
            let current_state = self
                .last_state
                .machine_state()
                .unwrap_or(MachineState::Boot);
            let token = self.next_token;
            self.next_token += 1;
            let (kind_code, disposition) = match request.decode() {
                Ok(command) => (
                    command.kind() as u32,
                    handler(ReceivedCommand {
                        token,
                        command,
                        deadline_ns: request.deadline_ns,
                    }),
                ),
                Err(error) => (
                    request.kind,
                    CommandDisposition::Answer(CommandResponse::rejected(
                        0,
                        current_state,
                        &error.rejection(),
                    )),
                ),
            };
            match disposition {
                CommandDisposition::Answer(response) => {
                    self.send_answer(&active, kind_code, request.request_id, response)
                }
                CommandDisposition::Defer => self.deferred.push(Deferred {
                    token,
                    kind_code,
                    request_id: request.request_id,
                    active,
                }),
            }
        }
        Ok(received)
    }

    /// Answers the deferred request `token`; `false` when there is none (answered already).
    pub fn answer_deferred(&mut self, token: u64, response: CommandResponse) -> bool {
        let Some(index) = self.deferred.iter().position(|d| d.token == token) else {
            return false;
        };
        let deferred = self.deferred.swap_remove(index);
        self.send_answer(
            &deferred.active,
            deferred.kind_code,
            deferred.request_id,
            response,
        );
        true
    }

    /// Requests held for a later answer.
    pub fn deferred_count(&self) -> usize {
        self.deferred.len()
    }

    fn send_answer(
        &mut self,
        active: &CommandActiveRequest,
        kind_code: u32,
        request_id: u64,
        mut response: CommandResponse,
    ) {
        response.request_id = request_id;
        response.schema_version = SCHEMA_VERSION;
        if let Err(error) = active.send_copy(response) {
            tracing::debug!(?error, "client left before its answer");
        }
        let (event_kind, detail) = if response.is_accepted() {
            (EventKind::CommandAccepted, 0)
        } else {
            (EventKind::CommandRejected, response.reason)
        };
        self.publish_event(event_kind, kind_code, detail, response.text.as_str());
        self.stats.commands_answered += 1;
    }

    /// Connects subscribers that attached since the last send (delivers history to them).
    pub fn update_connections(&self) {
        for result in [
            self.state_publisher.update_connections(),
            self.diagnostics_publisher.update_connections(),
            self.event_publisher.update_connections(),
        ] {
            if let Err(error) = result {
                tracing::debug!(?error, "updating connections failed");
            }
        }
    }

    /// Removes resources of dead nodes (e.g. a SIGKILLed logger) so their full buffers stop
    /// counting as discards. Cheap enough for once a second in the service thread.
    pub fn cleanup_dead_nodes(&self) -> u64 {
        self.node.try_cleanup_dead_nodes().cleanups
    }
}
