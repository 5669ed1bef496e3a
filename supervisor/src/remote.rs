//! `--remote ENDPOINT`: `watch`, `status` and the one-shot commands against an axis on another
//! machine, through its bridge's zenoh keys (docs/remote.md). `status` asks the `status`
//! query; a command is a query on `command/<kind>` with the command's JSON, answered with the
//! daemon's reply when the bridge's `[zenoh.commands]` allows it for this user (read-only
//! otherwise: the bridge refuses, or zenoh's access control drops the query); `watch` is the
//! UI on a [`RemoteFeed`].

use std::path::PathBuf;
use std::sync::mpsc;
use std::time::{Duration, Instant};

use pneuma_logger::gaps::Observation;
use pneuma_logger::remote::inbox::{Inbox, Received};
use pneuma_logger::remote::session::{read_password, Auth, Mode, SessionError, SessionOptions};
use pneuma_logger::remote::wire::{Keys, Status};
use serde::Deserialize;
use shm_schema::{Command, Diagnostics, EventRecord, StateSample};
use zenoh::{Session, Wait};

use crate::tui::{App, Feed};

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
    /// An endpoint, site or user zenoh's config refuses (a usage error: exit 2).
    #[error("--remote: {0}")]
    BadConfig(String),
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
    /// The client session's options (reads the password file; checks the endpoint).
    pub fn session_options(&self) -> Result<SessionOptions, RemoteError> {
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
        let options = SessionOptions {
            mode: Mode::Client,
            listen: vec![],
            connect: vec![self.endpoint.clone()],
            auth,
            access_control: None,
        };
        options.config().map_err(session_error)?;
        Ok(options)
    }

    /// Opens a client session to the endpoint.
    pub fn open(&self) -> Result<Session, RemoteError> {
        self.session_options()?.open().map_err(session_error)
    }
}

fn session_error(error: SessionError) -> RemoteError {
    match error {
        SessionError::Config { .. } => RemoteError::BadConfig(error.to_string()),
        SessionError::Open(_) => RemoteError::Session(error.to_string()),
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

/// Sends one command on `session` as `user`: the daemon's reply (through the bridge), the
/// bridge's refusal, or no answer.
fn send_one(
    session: &Session,
    keys: &Keys,
    user: Option<&str>,
    command: &Command,
    timeout: Duration,
) -> Result<RemoteReply, RemoteError> {
    let key = keys.command(command.kind().name());
    let payload = serde_json::to_vec(command).map_err(|e| RemoteError::Undecodable {
        key: key.clone(),
        reason: e.to_string(),
    })?;
    ask(session, &key, Some(payload), user, timeout)
        .and_then(|bytes| decode::<RemoteReply>(&key, &bytes))
}

/// Sends `commands` one after the other; each is answered by the daemon (through the bridge),
/// refused by the bridge, or not answered.
pub fn send(
    target: &RemoteTarget,
    commands: &[Command],
    timeout: Duration,
) -> Result<Vec<Outcome>, RemoteError> {
    let session = target.open()?;
    let user = target.user.as_ref().map(|(u, _)| u.as_str());
    let outcomes = commands
        .iter()
        .map(|command| {
            (
                *command,
                send_one(&session, &target.keys, user, command, timeout),
            )
        })
        .collect();
    let _ = session.close().wait();
    Ok(outcomes)
}

/// One line of the answer to a remote command, as the CLI and the UI print it.
pub fn describe(command: &Command, outcome: &Result<RemoteReply, RemoteError>) -> String {
    match outcome {
        Ok(reply) => format!(
            "{}: {} ({}; state {})",
            command.kind().name(),
            if reply.accepted {
                "accepted"
            } else {
                "rejected"
            },
            reply.text,
            reply.machine_state
        ),
        Err(error) => format!("{}: {error}", command.kind().name()),
    }
}

/// A state silence longer than this, or than three of the bridge's state intervals if those
/// are longer (a low `state_hz`), shows the UI's waiting screen.
const SILENT_AFTER: Duration = Duration::from_secs(1);
/// How often the UI tries again to reach an endpoint it could not reach.
const RECONNECT_EVERY: Duration = Duration::from_secs(2);
/// Messages a subscription of the UI queues between two frames (25 Hz frames, 50 Hz state);
/// when full the oldest goes (a gap on the status line), never zenoh's receive task waiting.
const UI_QUEUE: usize = 1024;

/// The session and the UI's three subscriptions.
struct Link {
    session: Session,
    state: Inbox,
    diagnostics: Inbox,
    events: Inbox,
}

impl Link {
    fn open(options: &SessionOptions, keys: &Keys) -> Result<Self, RemoteError> {
        let session = options.open().map_err(session_error)?;
        Ok(Self {
            state: subscribe(&session, keys.state())?,
            diagnostics: subscribe(&session, keys.diagnostics())?,
            events: subscribe(&session, keys.events())?,
            session,
        })
    }
}

/// What the connecting thread says.
enum Connecting {
    /// One attempt failed (retried after [`RECONNECT_EVERY`]).
    Failed(String),
    /// Connected.
    Up(Box<Link>),
}

/// `watch --remote`: the UI's [`Feed`] from a bridge's zenoh keys. It connects in the
/// background (the UI says so, and retries an unreachable endpoint every 2 s, as the local UI
/// waits for its daemon), then subscribes to `state`, `diagnostics` and `events` once; zenoh
/// reconnects a dropped client session by itself. The UI shows the waiting screen while no
/// state arrives, and each gap in the bridge's `seq` on its status line. Keys send their
/// commands as [`send`] does (read-only unless allowed).
pub struct RemoteFeed {
    endpoint: String,
    keys: Keys,
    user: Option<String>,
    link: Option<Link>,
    connecting: Option<mpsc::Receiver<Connecting>>,
    last_state_at: Option<Instant>,
    /// The latest time between two state messages.
    state_interval: Duration,
}

fn subscribe(session: &Session, key: String) -> Result<Inbox, RemoteError> {
    Inbox::open(session, key, UI_QUEUE).map_err(|e| RemoteError::Session(e.to_string()))
}

impl RemoteFeed {
    /// Checks the options (a bad endpoint or an unreadable password file is an error here) and
    /// starts connecting in the background.
    pub fn open(target: &RemoteTarget) -> Result<Self, RemoteError> {
        let options = target.session_options()?;
        let keys = target.keys.clone();
        let (tell, connecting) = mpsc::channel();
        std::thread::Builder::new()
            .name("remote-connect".into())
            .spawn(move || loop {
                let said = match Link::open(&options, &keys) {
                    Ok(link) => {
                        let _ = tell.send(Connecting::Up(Box::new(link)));
                        return;
                    }
                    Err(error) => tell.send(Connecting::Failed(error.to_string())),
                };
                if said.is_err() {
                    return; // the UI has gone
                }
                std::thread::sleep(RECONNECT_EVERY);
            })
            .map_err(|e| RemoteError::Session(format!("cannot start connecting: {e}")))?;
        Ok(Self {
            endpoint: target.endpoint.clone(),
            keys: target.keys.clone(),
            user: target.user.as_ref().map(|(u, _)| u.clone()),
            link: None,
            connecting: Some(connecting),
            last_state_at: None,
            state_interval: Duration::ZERO,
        })
    }

    /// Takes what the connecting thread said; whether connected.
    fn connect(&mut self, app: &mut App) -> bool {
        if self.link.is_some() {
            return true;
        }
        let Some(connecting) = &self.connecting else {
            return false;
        };
        while let Ok(news) = connecting.try_recv() {
            match news {
                Connecting::Failed(why) => app.set_message(format!(
                    "cannot reach {} yet (retrying every {} s): {why}",
                    self.endpoint,
                    RECONNECT_EVERY.as_secs()
                )),
                Connecting::Up(link) => {
                    app.set_message(format!("connected to {}", self.endpoint));
                    self.link = Some(*link);
                    self.connecting = None;
                    return true;
                }
            }
        }
        false
    }
}

impl Feed for RemoteFeed {
    fn pump(&mut self, app: &mut App) {
        if !self.connect(app) {
            return;
        }
        let Some(link) = &mut self.link else {
            return;
        };
        // what to say on the status line after the attach change below (it would hide it)
        let mut news = None;
        while let Some(received) = link.state.try_next::<StateSample>() {
            let Received::Message {
                envelope,
                observation,
            } = received
            else {
                news = Some(format!("undecodable message on {}", link.state.key()));
                continue;
            };
            match observation {
                Observation::Gap { missing } => {
                    news = Some(format!(
                        "gap: {missing} state messages lost on the way (seq {})",
                        envelope.seq
                    ))
                }
                Observation::Restart => news = Some("the bridge restarted".to_owned()),
                Observation::InOrder => {}
            }
            app.on_state(envelope.message);
            let now = Instant::now();
            if let Some(last) = self.last_state_at {
                self.state_interval = now - last;
            }
            self.last_state_at = Some(now);
        }
        while let Some(received) = link.diagnostics.try_next::<Diagnostics>() {
            if let Received::Message { envelope, .. } = received {
                app.on_diagnostics(envelope.message);
            }
        }
        while let Some(received) = link.events.try_next::<EventRecord>() {
            if let Received::Message { envelope, .. } = received {
                app.on_event(&envelope.message);
            }
        }
        let silent_after = SILENT_AFTER.max(3 * self.state_interval);
        let receiving = self
            .last_state_at
            .is_some_and(|at| at.elapsed() <= silent_after);
        if receiving != app.is_attached() {
            app.set_attached(receiving);
            app.set_message(if receiving {
                "receiving from the bridge".to_owned()
            } else {
                format!(
                    "no state from the bridge for {:.1} s",
                    silent_after.as_secs_f64()
                )
            });
        }
        if let Some(news) = news {
            app.set_message(news);
        }
    }

    fn send(&mut self, command: &Command, timeout: Duration) -> String {
        let Some(link) = &self.link else {
            return format!(
                "{}: not connected to {} yet: not sent",
                command.kind().name(),
                self.endpoint
            );
        };
        let outcome = send_one(
            &link.session,
            &self.keys,
            self.user.as_deref(),
            command,
            timeout,
        );
        describe(command, &outcome)
    }
}
