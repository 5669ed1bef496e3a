//! cannelloni over TCP (protocol version 1), as server (`cannelloni-tcp-server:LISTEN_IP:PORT`)
//! and as client (`cannelloni-tcp:SERVER_IP:PORT`).
//!
//! On connect both sides send `CANNELLONIv1`; frames follow back to back (see [`crate::cannelloni`]).
//! As in cannelloni, frames are only sent once the peer's handshake has arrived; before that
//! `send` returns [`BusError::NotConnected`]. The server serves one peer at a time and accepts
//! the next one when it leaves; the client reconnects at most once per
//! [`RECONNECT_INTERVAL`] (each attempt waits at most [`CONNECT_TIMEOUT`]).
//!
//! A stream cannot resynchronise after garbage, so malformed input (bad handshake, oversized or
//! invalid frame) is counted and the connection dropped, as cannelloni does. A peer that closes
//! in the middle of a frame is counted too. All buffers are allocated per connection, none per frame.
//! The receiving half is [`TcpStreamDecoder`] (pure state, fuzzed in `fuzz/`); this module adds the socket.
//! Every wait (for bytes, for a peer to accept, for room to finish a frame) is
//! [`crate::readiness::wait`] on the exact deadline; the client sleeps to its next connection
//! attempt or the deadline, whichever comes first.

use std::io::{ErrorKind, Read, Write};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::{Duration, Instant};

use crate::bus::{passes_filters, Bus, BusCounters, BusError, BusState, CanFilter};
use crate::cannelloni::{
    encode_frame, Malformed, TcpStreamDecoder, MAX_FRAME_WIRE_LEN, TCP_HANDSHAKE,
};
use crate::frame::CanFrame;
use crate::readiness::{wait_readable, wait_writable};

/// The client waits at least this long between connection attempts.
pub const RECONNECT_INTERVAL: Duration = Duration::from_millis(500);
/// One connection attempt of the client waits at most this long.
pub const CONNECT_TIMEOUT: Duration = Duration::from_millis(200);
/// A frame that has started to go out is finished within this time, or the connection is dropped
/// (a half-written frame would corrupt the stream).
pub const SEND_TIMEOUT: Duration = Duration::from_millis(100);

enum Role {
    Server {
        listener: TcpListener,
    },
    Client {
        server: SocketAddr,
        next_attempt: Instant,
    },
}

struct Connection {
    stream: TcpStream,
    /// The receiving half: handshake check and frame decoding over a buffer (pure state).
    decoder: TcpStreamDecoder,
}

impl Connection {
    fn negotiated(&self) -> bool {
        self.decoder.is_negotiated()
    }
}

/// A cannelloni TCP peer (server or client side).
pub struct CannelloniTcpBus {
    role: Role,
    connection: Option<Connection>,
    name: String,
    filters: Vec<CanFilter>,
    counters: BusCounters,
}

/// Writes all of `bytes` to a non-blocking stream within `timeout`. `Ok(false)` if not a single
/// byte could be written (the stream is intact); an error if it stopped part-way.
fn write_all_within(
    stream: &mut TcpStream,
    bytes: &[u8],
    timeout: Duration,
) -> std::io::Result<bool> {
    let deadline = Instant::now() + timeout;
    let mut written = 0;
    while written < bytes.len() {
        match stream.write(&bytes[written..]) {
            Ok(0) => return Err(std::io::Error::new(ErrorKind::WriteZero, "peer closed")),
            Ok(n) => written += n,
            Err(e) if e.kind() == ErrorKind::WouldBlock => {
                if written == 0 {
                    return Ok(false);
                }
                if Instant::now() >= deadline {
                    return Err(std::io::Error::new(
                        ErrorKind::TimedOut,
                        "frame only half sent",
                    ));
                }
                wait_writable(&*stream, deadline)?;
            }
            Err(e) if e.kind() == ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(true)
}

impl CannelloniTcpBus {
    /// Listens on `listen` (port 0: an ephemeral port, see [`Self::local_addr`]).
    pub fn listen(listen: SocketAddr) -> Result<Self, BusError> {
        let listener =
            TcpListener::bind(listen).map_err(|e| BusError::io("listen on the TCP address", e))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| BusError::io("make the TCP listener non-blocking", e))?;
        Ok(CannelloniTcpBus {
            role: Role::Server { listener },
            connection: None,
            name: "cannelloni-tcp".to_string(),
            filters: Vec::new(),
            counters: BusCounters::default(),
        })
    }

    /// Connects to the server at `server`; if it is not up yet, retries later (in `send` and
    /// `recv_deadline`).
    pub fn connect(server: SocketAddr) -> Result<Self, BusError> {
        let mut bus = CannelloniTcpBus {
            role: Role::Client {
                server,
                next_attempt: Instant::now(),
            },
            connection: None,
            name: "cannelloni-tcp".to_string(),
            filters: Vec::new(),
            counters: BusCounters::default(),
        };
        bus.ensure_connection();
        if bus.connection.is_none() {
            tracing::warn!(%server, "cannelloni TCP server not reachable yet; will retry");
        }
        Ok(bus)
    }

    /// The listening address of a server (useful after binding port 0); `None` for a client.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        match &self.role {
            Role::Server { listener } => listener.local_addr().ok(),
            Role::Client { .. } => None,
        }
    }

    /// True once a peer is connected and its handshake has arrived.
    pub fn is_negotiated(&self) -> bool {
        self.connection.as_ref().is_some_and(Connection::negotiated)
    }

    fn adopt(&mut self, stream: TcpStream, peer: SocketAddr) {
        let setup = stream
            .set_nodelay(true)
            .and_then(|_| stream.set_nonblocking(true));
        if let Err(error) = setup {
            tracing::warn!(%peer, %error, "could not set up the TCP connection");
            return;
        }
        let mut stream = stream;
        match write_all_within(&mut stream, TCP_HANDSHAKE, SEND_TIMEOUT) {
            Ok(true) => {}
            other => {
                tracing::warn!(%peer, ?other, "could not send the cannelloni handshake");
                return;
            }
        }
        tracing::info!(%peer, "cannelloni TCP peer connected");
        self.counters.connections += 1;
        self.connection = Some(Connection {
            stream,
            decoder: TcpStreamDecoder::new(TcpStreamDecoder::DEFAULT_CAPACITY),
        });
    }

    /// Accepts (server) or connects (client) if there is no connection.
    fn ensure_connection(&mut self) {
        if self.connection.is_some() {
            return;
        }
        match &mut self.role {
            Role::Server { listener } => match listener.accept() {
                Ok((stream, peer)) => self.adopt(stream, peer),
                Err(e) if e.kind() == ErrorKind::WouldBlock => {}
                Err(error) => tracing::warn!(%error, "accepting a TCP peer failed"),
            },
            Role::Client {
                server,
                next_attempt,
            } => {
                if Instant::now() < *next_attempt {
                    return;
                }
                *next_attempt = Instant::now() + RECONNECT_INTERVAL;
                let server = *server;
                match TcpStream::connect_timeout(&server, CONNECT_TIMEOUT) {
                    Ok(stream) => self.adopt(stream, server),
                    Err(error) => {
                        tracing::debug!(%server, %error, "connecting to the cannelloni server failed")
                    }
                }
            }
        }
    }

    fn drop_connection(&mut self, reason: Option<Malformed>) {
        if let Some(kind) = reason {
            self.counters.malformed.record(kind);
            tracing::warn!(bus = %self.name, %kind, "dropping the cannelloni TCP connection");
        } else {
            tracing::info!(bus = %self.name, "cannelloni TCP peer disconnected");
        }
        self.connection = None;
        if let Role::Client { next_attempt, .. } = &mut self.role {
            *next_attempt = Instant::now() + RECONNECT_INTERVAL;
        }
    }

    /// Takes the next complete frame out of the receive buffer, checking the handshake first.
    /// `Ok(None)`: more bytes are needed.
    fn take_buffered(&mut self) -> Result<Option<CanFrame>, Malformed> {
        match self.connection.as_mut() {
            Some(connection) => connection.decoder.next_frame(),
            None => Ok(None),
        }
    }

    /// Reads what the socket has. `Ok(true)`: bytes arrived; `Ok(false)`: nothing waiting.
    fn fill(&mut self) -> Result<bool, BusError> {
        let Some(connection) = self.connection.as_mut() else {
            return Ok(false);
        };
        let free = connection.decoder.unfilled();
        if free.is_empty() {
            // Only if frames were left undecoded; `recv_deadline` drains before it reads.
            return Ok(false);
        }
        let closed = match connection.stream.read(free) {
            Ok(0) => true,
            Ok(n) => {
                connection.decoder.filled(n);
                return Ok(true);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                return Ok(false)
            }
            Err(error) => {
                tracing::warn!(%error, "reading the TCP stream failed");
                true
            }
        };
        if closed {
            let reason = connection
                .decoder
                .is_mid_frame()
                .then_some(Malformed::DisconnectedMidFrame);
            self.drop_connection(reason);
        }
        Ok(false)
    }

    /// Waits until `deadline` for something to do while disconnected.
    fn wait_disconnected(&mut self, deadline: Instant) -> Result<bool, BusError> {
        match &self.role {
            Role::Server { listener } => {
                wait_readable(listener, deadline).map_err(|e| BusError::io("poll", e))
            }
            Role::Client { next_attempt, .. } => {
                let until = (*next_attempt).min(deadline);
                let now = Instant::now();
                if until > now {
                    std::thread::sleep(until - now);
                }
                Ok(Instant::now() < deadline)
            }
        }
    }
}

impl Bus for CannelloniTcpBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        self.ensure_connection();
        if !self.is_negotiated() {
            // Pick up the peer's handshake if it is already there.
            self.fill()?;
            let checked = match self.connection.as_mut() {
                Some(connection) => connection.decoder.check_handshake(),
                None => Ok(()),
            };
            if let Err(kind) = checked {
                self.drop_connection(Some(kind));
            }
        }
        let Some(connection) = self.connection.as_mut().filter(|c| c.negotiated()) else {
            self.counters.tx_errors += 1;
            return Err(BusError::NotConnected);
        };
        let mut wire = [0u8; MAX_FRAME_WIRE_LEN];
        let Some(len) = encode_frame(frame, &mut wire) else {
            self.counters.tx_errors += 1;
            return Err(BusError::Unsupported("frame too long"));
        };
        match write_all_within(&mut connection.stream, &wire[..len], SEND_TIMEOUT) {
            Ok(true) => {
                self.counters.tx_frames += 1;
                Ok(())
            }
            Ok(false) => {
                self.counters.tx_errors += 1;
                Err(BusError::io(
                    "send on the TCP stream",
                    std::io::Error::new(
                        ErrorKind::WouldBlock,
                        "the peer is not reading; frame dropped",
                    ),
                ))
            }
            Err(error) => {
                self.counters.tx_errors += 1;
                self.drop_connection(None);
                Err(BusError::io("send on the TCP stream", error))
            }
        }
    }

    fn recv_deadline(&mut self, deadline: Instant) -> Result<Option<CanFrame>, BusError> {
        loop {
            self.ensure_connection();
            if self.connection.is_none() {
                if Instant::now() >= deadline || !self.wait_disconnected(deadline)? {
                    return Ok(None);
                }
                continue;
            }
            match self.take_buffered() {
                Ok(Some(frame)) => {
                    if frame.is_error() {
                        self.counters.rx_error_frames += 1;
                    }
                    if passes_filters(&self.filters, &frame) {
                        self.counters.rx_frames += 1;
                        return Ok(Some(frame));
                    }
                    self.counters.rx_filtered += 1;
                    continue;
                }
                Ok(None) => {}
                Err(kind) => {
                    self.drop_connection(Some(kind));
                    continue;
                }
            }
            if self.fill()? {
                continue;
            }
            let Some(connection) = self.connection.as_ref() else {
                continue;
            };
            // The read above was the one poll of a deadline that has passed.
            if Instant::now() >= deadline
                || !wait_readable(&connection.stream, deadline)
                    .map_err(|e| BusError::io("poll", e))?
            {
                return Ok(None);
            }
        }
    }

    fn set_filters(&mut self, filters: &[CanFilter]) -> Result<(), BusError> {
        self.filters = filters.to_vec();
        Ok(())
    }

    fn bus_state(&self) -> BusState {
        if self.is_negotiated() {
            BusState::Active
        } else {
            BusState::Disconnected
        }
    }

    fn counters(&self) -> BusCounters {
        self.counters
    }

    fn name(&self) -> &str {
        &self.name
    }
}
