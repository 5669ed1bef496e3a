//! cannelloni over TCP (protocol version 1), as server (`cannelloni-tcp-server:LISTEN_IP:PORT`)
//! and as client (`cannelloni-tcp:SERVER_IP:PORT`).
//!
//! On connect both sides send `CANNELLONIv1`; frames follow back to back (see [`crate::cannelloni`]).
//! As in cannelloni, frames are only sent once the peer's handshake has arrived; before that
//! `send` returns [`BusError::NotConnected`]. The server serves one peer at a time and accepts
//! the next one when it leaves; the client reconnects at most once per
//! [`RECONNECT_INTERVAL`] (each attempt waits at most [`CONNECT_TIMEOUT`]). Accepting,
//! connecting, the handshake we send, the connection's buffer and every log line are the
//! connector thread's ([`crate::cannelloni_tcp_connector`]): `send` and `recv_deadline`, which
//! the daemon calls on its real-time thread, only take a ready connection over and give a dead
//! one back, and see "not connected" meanwhile (the loop keeps cycling, the valve safe).
//!
//! A stream cannot resynchronise after garbage, so malformed input (bad handshake, oversized or
//! invalid frame) is counted and the connection dropped, as cannelloni does. A peer that closes
//! in the middle of a frame is counted too. All buffers are allocated per connection (on the
//! connector thread), none per frame.
//! The receiving half is [`TcpStreamDecoder`] (pure state, fuzzed in `fuzz/`); this module adds the socket.
//! Every wait for bytes or for room to finish a frame is [`crate::readiness::wait`] on the
//! exact deadline; without a connection `recv_deadline` looks for one every
//! [`DISCONNECTED_POLL`] until its deadline.

use std::io::{ErrorKind, Read};
use std::net::{SocketAddr, TcpListener, TcpStream};
use std::time::{Duration, Instant};

use crate::bus::{passes_filters, Bus, BusCounters, BusError, BusState, CanFilter};
use crate::cannelloni::{encode_frame, Malformed, MAX_FRAME_WIRE_LEN};
use crate::cannelloni_tcp_connector::{set_up, Connection, Connector, Endpoint, Retired};
pub use crate::cannelloni_tcp_connector::{CONNECT_TIMEOUT, RECONNECT_INTERVAL, SEND_TIMEOUT};
use crate::frame::CanFrame;
use crate::readiness::wait_readable;
use crate::tcp_output::Written;

/// Without a connection, `recv_deadline` looks for a new one this often until its deadline.
pub const DISCONNECTED_POLL: Duration = Duration::from_micros(200);

/// A cannelloni TCP peer (server or client side).
pub struct CannelloniTcpBus {
    connector: Connector,
    local_addr: Option<SocketAddr>,
    connection: Option<Connection>,
    name: String,
    filters: Vec<CanFilter>,
    counters: BusCounters,
}

impl CannelloniTcpBus {
    /// Listens on `listen` (port 0: an ephemeral port, see [`Self::local_addr`]).
    pub fn listen(listen: SocketAddr) -> Result<Self, BusError> {
        let listener =
            TcpListener::bind(listen).map_err(|e| BusError::io("listen on the TCP address", e))?;
        listener
            .set_nonblocking(true)
            .map_err(|e| BusError::io("make the TCP listener non-blocking", e))?;
        let local_addr = listener.local_addr().ok();
        let connector = Connector::start("cannelloni-tcp", Endpoint::Listen(listener), true)
            .map_err(|e| BusError::io("start the TCP connector thread", e))?;
        Ok(CannelloniTcpBus {
            connector,
            local_addr,
            connection: None,
            name: "cannelloni-tcp".to_string(),
            filters: Vec::new(),
            counters: BusCounters::default(),
        })
    }

    /// Connects to the server at `server` (one attempt here, on the caller's thread, before
    /// any real-time loop starts); if it is not up yet, the connector thread retries.
    pub fn connect(server: SocketAddr) -> Result<Self, BusError> {
        let first = TcpStream::connect_timeout(&server, CONNECT_TIMEOUT)
            .ok()
            .and_then(|stream| set_up(stream, server));
        if first.is_none() {
            tracing::warn!(%server, "cannelloni TCP server not reachable yet; will retry");
        }
        let endpoint = Endpoint::Connect {
            server,
            next_attempt: Instant::now()
                + if first.is_some() {
                    Duration::ZERO
                } else {
                    RECONNECT_INTERVAL
                },
        };
        let connector = Connector::start("cannelloni-tcp", endpoint, first.is_none())
            .map_err(|e| BusError::io("start the TCP connector thread", e))?;
        let mut counters = BusCounters::default();
        counters.connections += u64::from(first.is_some());
        Ok(CannelloniTcpBus {
            connector,
            local_addr: None,
            connection: first,
            name: "cannelloni-tcp".to_string(),
            filters: Vec::new(),
            counters,
        })
    }

    /// The listening address of a server (useful after binding port 0); `None` for a client.
    pub fn local_addr(&self) -> Option<SocketAddr> {
        self.local_addr
    }

    /// True once a peer is connected and its handshake has arrived.
    pub fn is_negotiated(&self) -> bool {
        self.connection
            .as_ref()
            .is_some_and(|c| c.decoder.is_negotiated())
    }

    /// Takes over a connection the connector thread has ready, if there is none. Lock- and
    /// allocation-free.
    fn ensure_connection(&mut self) {
        if self.connection.is_none() {
            if let Some(connection) = self.connector.take() {
                self.counters.connections += 1;
                self.connection = Some(connection);
            }
        }
    }

    /// Gives the connection back to the connector thread (which logs why and makes the next).
    fn drop_connection(&mut self, why: Retired) {
        if let Retired::Malformed(kind) = &why {
            self.counters.malformed.record(*kind);
        }
        if let Some(connection) = self.connection.take() {
            self.connector.retire(connection, why);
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
        let error = match connection.stream.read(free) {
            Ok(0) => None,
            Ok(n) => {
                connection.decoder.filled(n);
                return Ok(true);
            }
            Err(e) if e.kind() == ErrorKind::WouldBlock || e.kind() == ErrorKind::Interrupted => {
                return Ok(false)
            }
            Err(error) => Some(error),
        };
        let why = if connection.decoder.is_mid_frame() {
            Retired::Malformed(Malformed::DisconnectedMidFrame)
        } else {
            Retired::Closed(error)
        };
        self.drop_connection(why);
        Ok(false)
    }

    /// Without a connection: waits in [`DISCONNECTED_POLL`] slices until the connector thread
    /// has one or `deadline` passes; `true` if one was taken over.
    fn wait_for_connection(&mut self, deadline: Instant) -> bool {
        loop {
            self.ensure_connection();
            if self.connection.is_some() {
                return true;
            }
            let now = Instant::now();
            if now >= deadline {
                return false;
            }
            std::thread::sleep((deadline - now).min(DISCONNECTED_POLL));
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
                self.drop_connection(Retired::Malformed(kind));
            }
        }
        let Some(connection) = self
            .connection
            .as_mut()
            .filter(|c| c.decoder.is_negotiated())
        else {
            self.counters.tx_errors += 1;
            return Err(BusError::NotConnected);
        };
        let mut wire = [0u8; MAX_FRAME_WIRE_LEN];
        let Some(len) = encode_frame(frame, &mut wire) else {
            self.counters.tx_errors += 1;
            return Err(BusError::Unsupported("frame too long"));
        };
        // never waits: a frame the socket takes in part is finished before the next one
        match connection
            .pending
            .write_frame(&mut connection.stream, &wire[..len])
        {
            Ok(Written::Sent) => {
                self.counters.tx_frames += 1;
                Ok(())
            }
            Ok(Written::Dropped) => {
                self.counters.tx_errors += 1;
                // a kind-only error: nothing allocated on the caller's (real-time) thread
                Err(BusError::io(
                    "send on the TCP stream (the peer is not reading; frame dropped)",
                    std::io::Error::from(ErrorKind::WouldBlock),
                ))
            }
            Err(error) => {
                self.counters.tx_errors += 1;
                let kind = error.kind();
                self.drop_connection(Retired::Closed(Some(error)));
                Err(BusError::io(
                    "send on the TCP stream",
                    std::io::Error::from(kind),
                ))
            }
        }
    }

    fn recv_deadline(&mut self, deadline: Instant) -> Result<Option<CanFrame>, BusError> {
        loop {
            if !self.wait_for_connection(deadline) {
                return Ok(None);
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
                    self.drop_connection(Retired::Malformed(kind));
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
