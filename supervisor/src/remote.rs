//! `--remote ENDPOINT`: `status` and the one-shot commands against an axis on another machine,
//! through its bridge's zenoh keys (docs/remote.md). `status` asks the `status` query; a command is a query on `command/<kind>` with the command's JSON, answered with the
//! daemon's reply when the bridge's `[zenoh.commands]` allows it for this user (read-only
//! otherwise: the bridge refuses, or zenoh's access control drops the query).

use std::path::PathBuf;
use std::time::Duration;

use pneuma_logger::remote::session::{read_password, Auth, Mode, SessionOptions};
use pneuma_logger::remote::wire::{Keys, Status};
use serde::Deserialize;
use shm_schema::Command;
use zenoh::{Session, Wait};

/// Where the remote axis is and who we are.
#[derive(Debug, Clone)]
pub struct RemoteTarget {
    /// The zenoh endpoint (the bridge or a router), e.g. `tcp/192.0.2.10:7447`.
    pub endpoint: String,
    /// The axis's keys.
    pub keys: Keys,
    /// zenoh user and its password file.
    pub user: Option<(String, PathBuf)>,
}

/// What went wrong talking to the remote axis.
#[derive(Debug, thiserror::Error)]
pub enum RemoteError {
    /// No session (endpoint unreachable, credentials refused).
    #[error("{0}")]
    Session(String),
    /// The password file.
    #[error("reading {path}: {source}")]
    Password {
        /// The file.
        path: PathBuf,
        /// Why.
        source: std::io::Error,
    },
    /// No reply: no bridge on the key, or the user is not allowed (access control drops it).
    #[error("no answer on {key} within {timeout:?} (no bridge with [zenoh] on, or this user is not allowed it)")]
    NoAnswer {
        /// The key asked.
        key: String,
        /// The wait.
        timeout: Duration,
    },
    /// The bridge refused (commands off, kind not allowed, bad payload).
    #[error("refused by the bridge: {0}")]
    Refused(String),
    /// The bridge is there but its daemon did not answer (a local client's "no daemon").
    #[error("the remote daemon did not answer: {0}")]
    DaemonUnavailable(String),
    /// A reply that does not decode.
    #[error("undecodable reply on {key}: {reason}")]
    Undecodable {
        /// The key.
        key: String,
        /// Why.
        reason: String,
    },
}

/// The daemon's answer to a remote command, as the bridge forwards it.
#[derive(Debug, Clone, PartialEq, Deserialize)]
pub struct RemoteReply {
    /// Whether the daemon accepted it.
    pub accepted: bool,
    /// Its reject reason code.
    pub reason: u32,
    /// The machine state after it.
    pub machine_state: String,
    /// The daemon's text.
    pub text: String,
}

impl RemoteTarget {
    /// Opens a client session to the endpoint.
    pub fn open(&self) -> Result<Session, RemoteError> {
        let auth = match &self.user {
            Some((user, path)) => Auth {
                user: Some(user.clone()),
                password: Some(read_password(path).map_err(|source| RemoteError::Password {
                    path: path.clone(),
                    source,
                })?),
                dictionary_file: None,
            },
            None => Auth::default(),
        };
        SessionOptions {
            mode: Mode::Client,
            listen: vec![],
            connect: vec![self.endpoint.clone()],
            auth,
            access_control: None,
        }
        .open()
        .map_err(|e| RemoteError::Session(e.to_string()))
    }
}

/// Asks `key` (with `payload`, if any) and returns the first reply's bytes; an error reply is
/// [`RemoteError::Refused`].
fn ask(
    session: &Session,
    key: &str,
    payload: Option<Vec<u8>>,
    attachment: Option<&str>,
    timeout: Duration,
) -> Result<Vec<u8>, RemoteError> {
    let mut get = session.get(key).timeout(timeout);
    if let Some(payload) = payload {
        get = get.payload(payload);
    }
    if let Some(attachment) = attachment {
        get = get.attachment(attachment.to_owned());
    }
    let replies = get
        .wait()
        .map_err(|e| RemoteError::Session(e.to_string()))?;
    if let Ok(reply) = replies.recv() {
        match reply.result() {
            Ok(sample) => return Ok(sample.payload().to_bytes().into_owned()),
            Err(error) => {
                let value = error
                    .payload()
                    .try_to_string()
                    .ok()
                    .and_then(|s| serde_json::from_str::<serde_json::Value>(&s).ok())
                    .unwrap_or_default();
                let text = value["refused"]
                    .as_str()
                    .unwrap_or("(no reason)")
                    .to_owned();
                return Err(if value["code"] == "daemon_unavailable" {
                    RemoteError::DaemonUnavailable(text)
                } else {
                    RemoteError::Refused(text)
                });
            }
        }
    }
    Err(RemoteError::NoAnswer {
        key: key.to_owned(),
        timeout,
    })
}

fn decode<T: serde::de::DeserializeOwned>(key: &str, bytes: &[u8]) -> Result<T, RemoteError> {
    serde_json::from_slice(bytes).map_err(|e| RemoteError::Undecodable {
        key: key.to_owned(),
        reason: e.to_string(),
    })
}

/// The remote axis's `status`.
pub fn status(target: &RemoteTarget, timeout: Duration) -> Result<Status, RemoteError> {
    let session = target.open()?;
    let key = target.keys.status();
    let status = decode(&key, &ask(&session, &key, None, None, timeout)?);
    let _ = session.close().wait();
    status
}

/// One command's outcome: the daemon's reply, or why there is none.
pub type Outcome = (Command, Result<RemoteReply, RemoteError>);

/// Sends `commands` one after the other; each is answered by the daemon (through the bridge),
/// refused by the bridge, or not answered.
pub fn send(
    target: &RemoteTarget,
    commands: &[Command],
    timeout: Duration,
) -> Result<Vec<Outcome>, RemoteError> {
    let session = target.open()?;
    let user = target.user.as_ref().map(|(u, _)| u.as_str());
    let mut outcomes = Vec::new();
    for command in commands {
        let key = target.keys.command(command.kind().name());
        let payload = serde_json::to_vec(command).map_err(|e| RemoteError::Undecodable {
            key: key.clone(),
            reason: e.to_string(),
        })?;
        let outcome = ask(&session, &key, Some(payload), user, timeout)
            .and_then(|bytes| decode::<RemoteReply>(&key, &bytes));
        outcomes.push((*command, outcome));
    }
    let _ = session.close().wait();
    Ok(outcomes)
}
