//! Parameter reads and writes: [`Handler`] is the SDK's [`ParameterHandler`] (it runs on the
//! server's runtime): a read answers from the [`Snapshot`] at once; a write goes as a
//! [`SetRequest`] to the bridge's loop, where [`CommandRunner`] sends each parameter as a
//! command through the daemon's `command` service (the same validated path as
//! `pneuma-supervisor`'s) and answers with the value the daemon now has: the one written when
//! accepted, the present one when rejected. Every outcome also goes to all clients as a status
//! message (info when accepted, warning when rejected) and to the bridge's log.

use std::sync::{mpsc, Arc, Mutex, PoisonError};
use std::time::Duration;

use foxglove::websocket::{
    AnyClient, GetParametersResponder, Parameter, ParameterHandler, SetParametersResponder, Status,
    StatusLevel,
};
use foxglove::WebSocketServerHandle;
use shm_schema::CommandClient;

use super::params::{Outcome, ParamNames, Snapshot};

/// A client's `setParameters`, on its way to the bridge's loop.
pub struct SetRequest {
    /// The parameters to write.
    pub parameters: Vec<Parameter>,
    /// Where the answer goes.
    pub responder: SetParametersResponder,
}

fn lock(snapshot: &Mutex<Snapshot>) -> Snapshot {
    *snapshot.lock().unwrap_or_else(PoisonError::into_inner)
}

/// The SDK's parameter handler of the live view.
pub struct Handler {
    names: ParamNames,
    snapshot: Arc<Mutex<Snapshot>>,
    writes: Mutex<mpsc::Sender<SetRequest>>,
}

impl Handler {
    /// A handler answering reads from `snapshot` and passing writes to `writes`.
    pub fn new(
        names: ParamNames,
        snapshot: Arc<Mutex<Snapshot>>,
        writes: mpsc::Sender<SetRequest>,
    ) -> Self {
        Self {
            names,
            snapshot,
            writes: Mutex::new(writes),
        }
    }
}

impl ParameterHandler for Handler {
    fn get(
        &self,
        _client: AnyClient,
        names: Vec<String>,
        _request_id: Option<String>,
        responder: GetParametersResponder,
    ) {
        responder.respond(self.names.parameters(&names, &lock(&self.snapshot)));
    }

    fn set(
        &self,
        client: AnyClient,
        parameters: Vec<Parameter>,
        _request_id: Option<String>,
        responder: SetParametersResponder,
    ) {
        let sent = self
            .writes
            .lock()
            .unwrap_or_else(PoisonError::into_inner)
            .send(SetRequest {
                parameters,
                responder,
            });
        if let Err(mpsc::SendError(request)) = sent {
            client.send_error("pneuma-bridge is stopping: parameters not written");
            request.responder.respond(Vec::new());
        }
    }
}

/// Sends parameter writes to the daemon, on the bridge's loop.
pub struct CommandRunner {
    client: CommandClient,
    names: ParamNames,
    timeout: Duration,
}

impl CommandRunner {
    /// A runner over `client`, waiting up to `timeout` for each answer.
    pub fn new(client: CommandClient, names: ParamNames, timeout: Duration) -> Self {
        Self {
            client,
            names,
            timeout,
        }
    }

    /// Writes each parameter of `request` in turn and answers it; publishes the new values to
    /// parameter subscribers and a status per parameter.
    pub fn handle(
        &mut self,
        request: SetRequest,
        snapshot: &Mutex<Snapshot>,
        server: &WebSocketServerHandle,
    ) {
        let mut answered = Vec::with_capacity(request.parameters.len());
        for parameter in &request.parameters {
            let outcome = self.write(parameter, snapshot);
            let level = if outcome.accepted {
                tracing::info!("{}", outcome.text);
                StatusLevel::Info
            } else {
                tracing::warn!("{}", outcome.text);
                StatusLevel::Warning
            };
            server.publish_status(Status::new(level, outcome.text));
            if let Some(target) = self.names.target(&parameter.name) {
                answered.push(self.names.parameter(target, &lock(snapshot)));
            }
        }
        server.publish_parameter_values(answered.clone());
        request.responder.respond(answered);
    }

    fn write(&mut self, parameter: &Parameter, snapshot: &Mutex<Snapshot>) -> Outcome {
        let name = parameter.name.as_str();
        let command = match self.names.command(name, parameter.value.as_ref()) {
            Ok(command) => command,
            Err(error) => return Outcome::refused(name, &error.to_string()),
        };
        match self.client.send(&command, self.timeout) {
            Ok(response) => {
                if response.is_accepted() {
                    snapshot
                        .lock()
                        .unwrap_or_else(PoisonError::into_inner)
                        .apply_accepted(&command, &response);
                }
                Outcome::of_response(name, &response)
            }
            Err(error) => Outcome::refused(name, &format!("no answer from the daemon: {error}")),
        }
    }
}
