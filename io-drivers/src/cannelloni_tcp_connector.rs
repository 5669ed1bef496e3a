//! The cannelloni TCP transport's connections, made and unmade off the caller's thread: a
//! connector thread accepts (server) or connects (client, at most once per
//! [`RECONNECT_INTERVAL`], each attempt at most [`CONNECT_TIMEOUT`]), sets the socket up,
//! sends the `CANNELLONIv1` handshake, allocates the connection's receive buffer and hands the
//! ready [`Connection`] over through a bounded channel (`std::sync::mpsc::sync_channel`, whose
//! `try_recv`/`try_send` take no lock and allocate nothing). A connection the caller gives up
//! goes back the same way, so it is closed, its buffer freed and the reason logged on the
//! connector thread. The caller's side (`crate::cannelloni_tcp`, possibly a real-time loop)
//! only takes and returns connections: no connect, accept, handshake, allocation or log line.

use std::io::{ErrorKind, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender, TryRecvError};
use std::sync::Arc;
use std::time::{Duration, Instant};

use crate::cannelloni::{Malformed, TcpStreamDecoder, TCP_HANDSHAKE};
use crate::readiness::{wait_readable, wait_writable};
use crate::tcp_output::PendingOutput;

/// The client waits at least this long between connection attempts.
pub const RECONNECT_INTERVAL: Duration = Duration::from_millis(500);
/// One connection attempt of the client waits at most this long.
pub const CONNECT_TIMEOUT: Duration = Duration::from_millis(200);
/// The handshake, written on the connector thread, goes out within this time or the connection
/// is given up. (Frames never wait: see `crate::tcp_output`.)
pub const SEND_TIMEOUT: Duration = Duration::from_millis(100);
/// How often the connector thread looks at its flags when idle.
const IDLE_POLL: Duration = Duration::from_millis(10);

/// A set-up connection: the non-blocking stream (our handshake sent) and its decoder.
pub struct Connection {
    pub stream: TcpStream,
    /// The receiving half: handshake check and frame decoding over a buffer (pure state).
    pub decoder: TcpStreamDecoder,
    pub peer: SocketAddr,
    /// The unsent end of a frame the socket took only part of.
    pub pending: PendingOutput,
}

/// Why the caller gave a connection up (logged by the connector thread).
#[derive(Debug)]
pub enum Retired {
    /// The peer closed (or the caller closed after an I/O error).
    Closed(Option<std::io::Error>),
    /// The stream was malformed (counted by the caller).
    Malformed(Malformed),
}

/// Writes all of `bytes` to a non-blocking stream within `timeout`. `Ok(false)` if not a single
/// byte could be written (the stream is intact); an error if it stopped part-way.
pub fn write_all_within(
    stream: &mut TcpStream,
    bytes: &[u8],
    timeout: Duration,
) -> std::io::Result<bool> {
    let deadline = Instant::now() + timeout;
    let mut written = 0;
    while written < bytes.len() {
        match stream.write(&bytes[written..]) {
            // kind-only errors: nothing allocated on the caller's (real-time) thread
            Ok(0) => return Err(std::io::Error::from(ErrorKind::WriteZero)),
            Ok(n) => written += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                if written == 0 {
                    return Ok(false);
                }
                if Instant::now() >= deadline {
                    return Err(std::io::Error::from(ErrorKind::TimedOut));
                }
                wait_writable(&*stream, deadline)?;
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(true)
}

/// Sets a fresh stream up (no delay, non-blocking, our handshake sent); `None` (logged) if
/// that fails.
pub fn set_up(stream: TcpStream, peer: SocketAddr) -> Option<Connection> {
    let setup = stream
        .set_nodelay(true)
        .and_then(|_| stream.set_nonblocking(true));
    if let Err(error) = setup {
        tracing::warn!(%peer, %error, "could not set up the TCP connection");
        return None;
    }
    let mut stream = stream;
    match write_all_within(&mut stream, TCP_HANDSHAKE, SEND_TIMEOUT) {
        Ok(true) => {}
        other => {
            tracing::warn!(%peer, ?other, "could not send the cannelloni handshake");
            return None;
        }
    }
    tracing::info!(%peer, "cannelloni TCP peer connected");
    Some(Connection {
        stream,
        decoder: TcpStreamDecoder::new(TcpStreamDecoder::DEFAULT_CAPACITY),
        peer,
        pending: PendingOutput::default(),
    })
}

/// Where connections come from.
pub enum Endpoint {
    /// Accept peers on this listener, one at a time.
    Listen(TcpListener),
    /// Connect to this server; the first attempt not before `next_attempt`.
    Connect {
        server: SocketAddr,
        next_attempt: Instant,
    },
}

/// The caller's end of the connector thread.
pub struct Connector {
    ready: Receiver<Connection>,
    retired: SyncSender<(Connection, Retired)>,
    /// The caller has no connection: the thread makes the next one.
    wanted: Arc<AtomicBool>,
    closed: Arc<AtomicBool>,
}

impl Connector {
    /// Starts the connector thread for `endpoint`; `wanted`: whether the caller needs a
    /// connection now (false when it already has one).
    pub fn start(name: &str, endpoint: Endpoint, wanted: bool) -> std::io::Result<Self> {
        let (ready_tx, ready) = sync_channel(1);
        let (retired, retired_rx) = sync_channel(4);
        let wanted = Arc::new(AtomicBool::new(wanted));
        let closed = Arc::new(AtomicBool::new(false));
        let mut thread = ConnectorThread {
            endpoint,
            ready: ready_tx,
            retired: retired_rx,
            wanted: Arc::clone(&wanted),
            closed: Arc::clone(&closed),
        };
        std::thread::Builder::new()
            .name(format!("{name}-connector"))
            .spawn(move || thread.run())?;
        Ok(Self {
            ready,
            retired,
            wanted,
            closed,
        })
    }

    /// A connection the thread has ready, if any. Lock- and allocation-free.
    pub fn take(&self) -> Option<Connection> {
        self.ready.try_recv().ok()
    }

    /// Gives a connection up (closed, freed and logged on the connector thread) and asks
    /// for the next one. Lock- and allocation-free.
    pub fn retire(&self, connection: Connection, why: Retired) {
        // the channel holds 4: more than that cannot be outstanding, since a new connection
        // is made only after a retirement was taken in; dropping here is the fallback
        let _ = self.retired.try_send((connection, why));
        self.wanted.store(true, Ordering::Release);
    }
}

impl Drop for Connector {
    fn drop(&mut self) {
        self.closed.store(true, Ordering::Release);
    }
}

struct ConnectorThread {
    endpoint: Endpoint,
    ready: SyncSender<Connection>,
    retired: Receiver<(Connection, Retired)>,
    wanted: Arc<AtomicBool>,
    closed: Arc<AtomicBool>,
}

impl ConnectorThread {
    fn run(&mut self) {
        while !self.closed.load(Ordering::Acquire) {
            self.take_back_retired();
            if !self.wanted.load(Ordering::Acquire) {
                std::thread::sleep(IDLE_POLL);
                continue;
            }
            if let Some(connection) = self.next_connection() {
                self.wanted.store(false, Ordering::Release);
                if self.ready.send(connection).is_err() {
                    return; // the caller is gone
                }
            }
        }
    }

    /// Closes and logs what the caller gave up.
    fn take_back_retired(&mut self) {
        loop {
            match self.retired.try_recv() {
                Ok((connection, why)) => {
                    let peer = connection.peer;
                    match why {
                        Retired::Closed(None) => {
                            tracing::info!(%peer, "cannelloni TCP peer disconnected")
                        }
                        Retired::Closed(Some(error)) => {
                            tracing::warn!(%peer, %error, "cannelloni TCP connection closed")
                        }
                        Retired::Malformed(kind) => {
                            tracing::warn!(%peer, %kind, "dropping the cannelloni TCP connection")
                        }
                    }
                    if let Endpoint::Connect { next_attempt, .. } = &mut self.endpoint {
                        *next_attempt = Instant::now() + RECONNECT_INTERVAL;
                    }
                }
                Err(TryRecvError::Empty) => return,
                Err(TryRecvError::Disconnected) => {
                    self.closed.store(true, Ordering::Release);
                    return;
                }
            }
        }
    }

    /// One try at the next connection, waiting at most about [`IDLE_POLL`] (plus a connect
    /// attempt's [`CONNECT_TIMEOUT`]).
    fn next_connection(&mut self) -> Option<Connection> {
        match &mut self.endpoint {
            Endpoint::Listen(listener) => {
                if !wait_readable(&*listener, Instant::now() + IDLE_POLL).unwrap_or(false) {
                    return None;
                }
                match listener.accept() {
                    Ok((stream, peer)) => set_up(stream, peer),
                    Err(e) if e.kind() == ErrorKind::WouldBlock => None,
                    Err(error) => {
                        tracing::warn!(%error, "accepting a TCP peer failed");
                        std::thread::sleep(IDLE_POLL);
                        None
                    }
                }
            }
            Endpoint::Connect {
                server,
                next_attempt,
            } => {
                let now = Instant::now();
                if now < *next_attempt {
                    std::thread::sleep((*next_attempt - now).min(IDLE_POLL));
                    return None;
                }
                *next_attempt = now + RECONNECT_INTERVAL;
                let server = *server;
                match TcpStream::connect_timeout(&server, CONNECT_TIMEOUT) {
                    Ok(stream) => set_up(stream, server),
                    Err(error) => {
                        tracing::debug!(%server, %error, "connecting to the cannelloni server failed");
                        None
                    }
                }
            }
        }
    }
}
