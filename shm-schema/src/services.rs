//! The settings of every service of an axis (quality of service, buffers, history), shared by
//! the daemon's [`crate::ShmNode`], which creates the services, and the clients'
//! [`crate::ClientNode`], which open them with the same settings as iceoryx2 requires; and
//! the node builder both use.

use iceoryx2::node::{Node, NodeBuilder};
use iceoryx2::prelude::{NodeName, ServiceName, SignalHandlingMode};
use iceoryx2::service::builder::event::Builder as EventBuilder;
use iceoryx2::service::builder::publish_subscribe::Builder as PubSubBuilder;
use iceoryx2::service::builder::request_response::Builder as ReqResBuilder;

use crate::command::{CommandRequest, CommandResponse};
use crate::diagnostics::Diagnostics;
use crate::error::ShmError;
use crate::events::EventRecord;
use crate::names::ServiceNames;
use crate::replay::{Keyframe, LoopInput};
use crate::state::StateSample;

/// The iceoryx2 service flavour every pneuma process uses (inter-process, ports are `Send`).
pub type ShmService = iceoryx2::service::ipc_threadsafe::Service;

/// Quality-of-service settings shared by the daemon (which creates the services) and the
/// clients (which open them with the same settings, as iceoryx2 requires).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ShmNodeOptions {
    /// Largest per-subscriber state buffer [samples] (4096 = 4 s at 1 kHz).
    pub state_buffer_max: usize,
    /// Most subscribers per service.
    pub max_subscribers: usize,
    /// Events kept for subscribers that attach late [events].
    pub event_history: usize,
    /// Most command clients at once.
    pub max_clients: usize,
}

impl Default for ShmNodeOptions {
    fn default() -> Self {
        Self {
            state_buffer_max: 4096,
            max_subscribers: 8,
            event_history: 64,
            max_clients: 8,
        }
    }
}

/// Largest per-subscriber diagnostics buffer [records].
pub(crate) const DIAGNOSTICS_BUFFER_MAX: usize = 16;

pub(crate) fn service_name(name: &str) -> Result<ServiceName, ShmError> {
    ServiceName::new(name).map_err(|error| ShmError::iceoryx(format!("service name {name}"), error))
}

/// iceoryx2 reports a node it may not create as an internal error; name the real cause when
/// its node directory exists but is not ours to write.
fn node_creation_error(name: &str, error: impl std::fmt::Debug) -> ShmError {
    let global = &iceoryx2::prelude::Config::global_config().global;
    for directory in [
        global.root_path().to_string(),
        global.node_dir().to_string(),
    ] {
        let Ok(path) = std::ffi::CString::new(directory.as_str()) else {
            continue;
        };
        // SAFETY: access(2) with a valid NUL-terminated path only checks permissions.
        let allowed = unsafe { libc::access(path.as_ptr(), libc::W_OK | libc::X_OK) } == 0;
        if std::path::Path::new(&directory).exists() && !allowed {
            return ShmError::PermissionDenied {
                resource: directory,
            };
        }
    }
    ShmError::iceoryx(format!("create node {name}"), error)
}

/// Builds a node named `name` that leaves SIGINT/SIGTERM to the application, after removing
/// the resources of dead nodes (a crashed earlier run).
pub(crate) fn build_node(name: &str) -> Result<Node<ShmService>, ShmError> {
    let node_name = NodeName::new(name)
        .map_err(|error| ShmError::iceoryx(format!("node name {name}"), error))?;
    let node = NodeBuilder::new()
        .name(&node_name)
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ShmService>()
        .map_err(|error| node_creation_error(name, error))?;
    let cleanup = node.try_cleanup_dead_nodes();
    if cleanup.cleanups > 0 || cleanup.failed_cleanups > 0 {
        tracing::info!(
            cleaned = cleanup.cleanups,
            failed = cleanup.failed_cleanups,
            "removed shared-memory resources of dead iceoryx2 nodes"
        );
    }
    Ok(node)
}

/// The `state` service's settings: no overflow (the publisher discards and counts instead of
/// overwriting), deep per-subscriber buffers, one publisher.
pub(crate) fn state_service_builder(
    node: &Node<ShmService>,
    names: &ServiceNames,
    options: &ShmNodeOptions,
) -> Result<PubSubBuilder<StateSample, (), ShmService>, ShmError> {
    Ok(node
        .service_builder(&service_name(&names.state)?)
        .publish_subscribe::<StateSample>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(options.state_buffer_max)
        .subscriber_max_borrowed_samples(4)
        .history_size(0)
        .max_publishers(1)
        .max_subscribers(options.max_subscribers))
}

/// The `diagnostics` service's settings: the latest record kept for late subscribers.
pub(crate) fn diagnostics_service_builder(
    node: &Node<ShmService>,
    names: &ServiceNames,
    options: &ShmNodeOptions,
) -> Result<PubSubBuilder<Diagnostics, (), ShmService>, ShmError> {
    Ok(node
        .service_builder(&service_name(&names.diagnostics)?)
        .publish_subscribe::<Diagnostics>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(DIAGNOSTICS_BUFFER_MAX)
        .subscriber_max_borrowed_samples(2)
        .history_size(1)
        .max_publishers(1)
        .max_subscribers(options.max_subscribers))
}

/// The `state_ready` event service: the daemon's service thread notifies it after each drain
/// that published state samples, so a client can wait for samples instead of polling. One
/// notifier (the daemon), a listener per client.
pub(crate) fn state_ready_service_builder(
    node: &Node<ShmService>,
    names: &ServiceNames,
    options: &ShmNodeOptions,
) -> Result<EventBuilder<ShmService>, ShmError> {
    Ok(node
        .service_builder(&service_name(&names.state_ready)?)
        .event()
        .max_notifiers(1)
        .max_listeners(options.max_subscribers))
}

/// The `events` service's settings: a history of `options.event_history` events.
pub(crate) fn event_service_builder(
    node: &Node<ShmService>,
    names: &ServiceNames,
    options: &ShmNodeOptions,
) -> Result<PubSubBuilder<EventRecord, (), ShmService>, ShmError> {
    Ok(node
        .service_builder(&service_name(&names.events)?)
        .publish_subscribe::<EventRecord>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(options.event_history * 2)
        .subscriber_max_borrowed_samples(2)
        .history_size(options.event_history)
        .max_publishers(1)
        .max_subscribers(options.max_subscribers))
}

/// Input records kept for subscribers that attach late (1 s at 1 kHz): a logger started with
/// the daemon gets every cycle from the first.
pub const INPUT_HISTORY: usize = 1024;
/// Largest per-subscriber `inputs` buffer [records] (2 s at 1 kHz; a logger stalled for
/// longer loses inputs, and its replay resumes at the next keyframe).
pub const INPUT_BUFFER_MAX: usize = 2048;
/// Most subscribers of `inputs` and `keyframes` (loggers and bridges, not every tool: each
/// one's buffer is shared memory the daemon locks).
pub const REPLAY_SUBSCRIBERS_MAX: usize = 2;

/// The `inputs` service's settings: as `state` (one record per cycle, deep buffers, no
/// overwriting), plus a history of [`INPUT_HISTORY`] records.
pub(crate) fn inputs_service_builder(
    node: &Node<ShmService>,
    names: &ServiceNames,
    _options: &ShmNodeOptions,
) -> Result<PubSubBuilder<LoopInput, (), ShmService>, ShmError> {
    Ok(node
        .service_builder(&service_name(&names.inputs)?)
        .publish_subscribe::<LoopInput>()
        .enable_safe_overflow(false)
        .subscriber_max_buffer_size(INPUT_BUFFER_MAX)
        .subscriber_max_borrowed_samples(4)
        .history_size(INPUT_HISTORY)
        .max_publishers(1)
        .max_subscribers(REPLAY_SUBSCRIBERS_MAX))
}

/// Keyframes kept for subscribers that attach late.
pub const KEYFRAME_HISTORY: usize = 2;

/// The `keyframes` service's settings: the latest [`KEYFRAME_HISTORY`] kept for late
/// subscribers (a logger that attaches after the start still gets one to replay from).
pub(crate) fn keyframe_service_builder(
    node: &Node<ShmService>,
    names: &ServiceNames,
    _options: &ShmNodeOptions,
) -> Result<PubSubBuilder<Keyframe, (), ShmService>, ShmError> {
    Ok(node
        .service_builder(&service_name(&names.keyframes)?)
        .publish_subscribe::<Keyframe>()
        .enable_safe_overflow(true)
        .subscriber_max_buffer_size(KEYFRAME_HISTORY * 2)
        .subscriber_max_borrowed_samples(1)
        .history_size(KEYFRAME_HISTORY)
        .max_publishers(1)
        .max_subscribers(REPLAY_SUBSCRIBERS_MAX))
}

/// The `command` service's settings: one server, a few requests in flight per client.
pub(crate) fn command_service_builder(
    node: &Node<ShmService>,
    names: &ServiceNames,
    options: &ShmNodeOptions,
) -> Result<ReqResBuilder<CommandRequest, (), CommandResponse, (), ShmService>, ShmError> {
    Ok(node
        .service_builder(&service_name(&names.command)?)
        .request_response::<CommandRequest, CommandResponse>()
        .enable_safe_overflow_for_requests(false)
        .enable_safe_overflow_for_responses(true)
        .enable_fire_and_forget_requests(false)
        .max_active_requests_per_client(4)
        .max_response_buffer_size(2)
        .max_servers(1)
        .max_clients(options.max_clients))
}
