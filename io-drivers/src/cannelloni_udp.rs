//! cannelloni over UDP (format version 2): `cannelloni:LOCAL_IP:LOCAL_PORT:REMOTE_IP:REMOTE_PORT`.
//!
//! Each `send` goes out at once as a one-frame packet (cannelloni itself batches frames for up to
//! its timeout; a 1 ms control loop cannot wait). Received packets may hold many frames (as
//! cannelloni sends them); a packet is validated whole and then returned frame by frame from the
//! receive buffer. Both buffers are allocated at open: no allocation per frame. The deadline
//! receive waits on the socket with [`crate::readiness::wait_readable`] (to the nanosecond).
//! Only packets from the remote IP are accepted (others are counted as `foreign_source`);
//! a gap in the packets' sequence numbers is counted in `rx_sequence_gaps`.

use std::net::{SocketAddr, UdpSocket};
use std::os::fd::AsRawFd;
use std::time::Instant;

use crate::bus::{passes_filters, Bus, BusCounters, BusError, BusState, CanFilter};
use crate::cannelloni::{
    decode_frame, encode_udp_packet, validate_udp_packet, MAX_FRAME_WIRE_LEN, MAX_UDP_PACKET_LEN,
    UDP_HEADER_LEN,
};
use crate::frame::CanFrame;
use crate::readiness::wait_readable;

/// The socket receive buffer asked for: a burst of packets waits here while the receiver is
/// descheduled. The kernel caps it at `net.core.rmem_max` (often 208 KiB; raise that sysctl on
/// a rig); as root, `SO_RCVBUFFORCE` goes past the cap.
pub const RECEIVE_BUFFER_BYTES: usize = 4 * 1024 * 1024;

/// Asks for a receive buffer of `bytes` (best effort: forced as root, else capped by the kernel).
fn request_receive_buffer(socket: &UdpSocket, bytes: usize) {
    let value = bytes.min(i32::MAX as usize) as libc::c_int;
    let size = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
    for option in [libc::SO_RCVBUFFORCE, libc::SO_RCVBUF] {
        // SAFETY: a valid socket, a pointer to an int and its size.
        let result = unsafe {
            libc::setsockopt(
                socket.as_raw_fd(),
                libc::SOL_SOCKET,
                option,
                (&value as *const libc::c_int).cast(),
                size,
            )
        };
        if result == 0 {
            return;
        }
    }
    tracing::debug!(bytes, "could not enlarge the UDP receive buffer");
}

/// A cannelloni UDP peer.
pub struct CannelloniUdpBus {
    socket: UdpSocket,
    remote: SocketAddr,
    name: String,
    tx_seq_no: u8,
    last_rx_seq_no: Option<u8>,
    tx_buffer: [u8; UDP_HEADER_LEN + MAX_FRAME_WIRE_LEN],
    rx_buffer: Box<[u8]>,
    /// Bytes of the current packet in `rx_buffer`, and how far its frames have been returned.
    rx_packet_len: usize,
    rx_offset: usize,
    rx_remaining: u16,
    filters: Vec<CanFilter>,
    counters: BusCounters,
}

impl CannelloniUdpBus {
    /// Binds `local` and sends to `remote`. Port 0 binds an ephemeral port ([`Self::local_addr`]).
    /// Asks for a receive buffer of [`RECEIVE_BUFFER_BYTES`].
    pub fn open(local: SocketAddr, remote: SocketAddr) -> Result<Self, BusError> {
        Self::open_with_receive_buffer(local, remote, RECEIVE_BUFFER_BYTES)
    }

    /// Like [`Self::open`], with a receive buffer of `receive_buffer_bytes` (best effort).
    pub fn open_with_receive_buffer(
        local: SocketAddr,
        remote: SocketAddr,
        receive_buffer_bytes: usize,
    ) -> Result<Self, BusError> {
        let socket = UdpSocket::bind(local).map_err(|e| BusError::io("bind the UDP socket", e))?;
        socket
            .set_nonblocking(true)
            .map_err(|e| BusError::io("make the UDP socket non-blocking", e))?;
        request_receive_buffer(&socket, receive_buffer_bytes);
        Ok(CannelloniUdpBus {
            socket,
            remote,
            name: "cannelloni".to_string(),
            tx_seq_no: 0,
            last_rx_seq_no: None,
            tx_buffer: [0; UDP_HEADER_LEN + MAX_FRAME_WIRE_LEN],
            rx_buffer: vec![0u8; MAX_UDP_PACKET_LEN].into_boxed_slice(),
            rx_packet_len: 0,
            rx_offset: 0,
            rx_remaining: 0,
            filters: Vec::new(),
            counters: BusCounters::default(),
        })
    }

    /// The receive buffer the kernel granted, bytes (it reports twice the payload room).
    pub fn receive_buffer_bytes(&self) -> usize {
        let mut value: libc::c_int = 0;
        let mut size = std::mem::size_of::<libc::c_int>() as libc::socklen_t;
        // SAFETY: a valid socket, a pointer to an int and its size.
        let result = unsafe {
            libc::getsockopt(
                self.socket.as_raw_fd(),
                libc::SOL_SOCKET,
                libc::SO_RCVBUF,
                (&mut value as *mut libc::c_int).cast(),
                &mut size,
            )
        };
        if result == 0 {
            value.max(0) as usize
        } else {
            0
        }
    }

    /// The bound local address (useful after binding port 0).
    pub fn local_addr(&self) -> Result<SocketAddr, BusError> {
        self.socket
            .local_addr()
            .map_err(|e| BusError::io("read the local UDP address", e))
    }

    /// The next frame of the current (validated) packet that passes the filters, if any.
    fn next_buffered(&mut self) -> Option<CanFrame> {
        while self.rx_remaining > 0 {
            let Ok((frame, used)) =
                decode_frame(&self.rx_buffer[self.rx_offset..self.rx_packet_len])
            else {
                self.rx_remaining = 0;
                break;
            };
            self.rx_offset += used;
            self.rx_remaining -= 1;
            if frame.is_error() {
                self.counters.rx_error_frames += 1;
            }
            if passes_filters(&self.filters, &frame) {
                self.counters.rx_frames += 1;
                return Some(frame);
            }
            self.counters.rx_filtered += 1;
        }
        None
    }

    /// Reads one datagram if one is waiting; true if a valid packet was loaded.
    fn read_packet(&mut self) -> Result<bool, BusError> {
        let (len, source) = match self.socket.recv_from(&mut self.rx_buffer) {
            Ok(received) => received,
            Err(e) if e.kind() == std::io::ErrorKind::WouldBlock => return Ok(false),
            // A previous send to a closed port reports ECONNREFUSED on the next receive.
            Err(e) if e.kind() == std::io::ErrorKind::ConnectionRefused => return Ok(false),
            Err(e) => return Err(BusError::io("receive a UDP packet", e)),
        };
        if source.ip() != self.remote.ip() {
            self.counters.malformed.foreign_source += 1;
            return Ok(false);
        }
        match validate_udp_packet(&self.rx_buffer[..len]) {
            Ok(header) => {
                self.counters.rx_packets += 1;
                if let Some(last) = self.last_rx_seq_no {
                    let gap = header.seq_no.wrapping_sub(last).wrapping_sub(1);
                    self.counters.rx_sequence_gaps += u64::from(gap);
                }
                self.last_rx_seq_no = Some(header.seq_no);
                self.rx_packet_len = len;
                self.rx_offset = UDP_HEADER_LEN;
                self.rx_remaining = header.count;
                Ok(true)
            }
            Err(kind) => {
                // counted only: this runs on the daemon's real-time thread (no logging there)
                self.counters.malformed.record(kind);
                Ok(false)
            }
        }
    }
}

impl Bus for CannelloniUdpBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let Some(len) = encode_udp_packet(
            self.tx_seq_no,
            std::slice::from_ref(frame),
            &mut self.tx_buffer,
        ) else {
            self.counters.tx_errors += 1;
            return Err(BusError::Unsupported("frame does not fit a packet"));
        };
        match self.socket.send_to(&self.tx_buffer[..len], self.remote) {
            Ok(_) => {
                self.tx_seq_no = self.tx_seq_no.wrapping_add(1);
                self.counters.tx_frames += 1;
                Ok(())
            }
            Err(e) => {
                self.counters.tx_errors += 1;
                Err(BusError::io("send a UDP packet", e))
            }
        }
    }

    fn recv_deadline(&mut self, deadline: Instant) -> Result<Option<CanFrame>, BusError> {
        loop {
            if let Some(frame) = self.next_buffered() {
                return Ok(Some(frame));
            }
            // Drain what is already queued before waiting.
            if self.read_packet()? {
                continue;
            }
            // The read above was the one poll of a deadline that has passed.
            if Instant::now() >= deadline
                || !wait_readable(&self.socket, deadline).map_err(|e| BusError::io("poll", e))?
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
        BusState::Active
    }

    fn counters(&self) -> BusCounters {
        self.counters
    }

    fn name(&self) -> &str {
        &self.name
    }
}
