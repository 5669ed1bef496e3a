//! The [`Bus`] trait every transport implements, its counters and errors, the one bus address
//! syntax ([`BusAddress`]) and [`open_bus`].
//!
//! Address syntax (CLI, config, docs):
//! - `socketcan:IFACE` (e.g. `socketcan:can0`, `socketcan:vcan0`)
//! - `cannelloni:LOCAL_IP:LOCAL_PORT:REMOTE_IP:REMOTE_PORT` (cannelloni UDP, format version 2)
//! - `cannelloni-tcp-server:LISTEN_IP:PORT` (cannelloni TCP, accepts one peer at a time)
//! - `cannelloni-tcp:SERVER_IP:PORT` (cannelloni TCP client)
//!
//! IPv6 addresses go in brackets: `cannelloni-tcp:[::1]:20000`.

use std::fmt;
use std::net::{IpAddr, SocketAddr};
use std::str::FromStr;
use std::time::{Duration, Instant};

pub use crate::error_frame::BusState;
use crate::frame::{CanFrame, CAN_EFF_FLAG, CAN_ERR_FLAG, CAN_RTR_FLAG};

/// Errors of a transport.
#[derive(Debug, thiserror::Error)]
pub enum BusError {
    /// The operating system refused an operation (socket, bind, send, receive).
    #[error("{operation}: {source}")]
    Io {
        operation: &'static str,
        #[source]
        source: std::io::Error,
    },
    /// A network transport has no connected peer (cannelloni TCP); the frame was not sent.
    #[error("no peer connected")]
    NotConnected,
    /// The controller is bus-off; nothing can be sent until it restarts.
    #[error("the CAN controller is bus-off")]
    BusOff,
    /// The frame cannot travel on this transport (e.g. CAN FD on a classic-only peer).
    #[error("frame not supported by this transport: {0}")]
    Unsupported(&'static str),
}

impl BusError {
    pub(crate) fn io(operation: &'static str, source: std::io::Error) -> Self {
        BusError::Io { operation, source }
    }
}

/// Counts of malformed input a transport rejected (never a panic). Each field counts one
/// rejected packet (UDP) or one rejected stream/connection event (TCP).
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct MalformedCounters {
    /// A packet or stream ended inside a header or a frame (UDP: shorter than the header, or than
    /// the frames its count announces).
    pub truncated: u64,
    /// A frame length over 8 (classic) or 64 (CAN FD), or not a CAN FD length.
    pub oversized: u64,
    /// A packet with a version byte other than 2.
    pub wrong_version: u64,
    /// A packet with an op code other than DATA (0).
    pub wrong_op_code: u64,
    /// A packet with bytes left over after the frames its count announces.
    pub count_mismatch: u64,
    /// A TCP peer that did not send `CANNELLONIv1` first.
    pub bad_handshake: u64,
    /// A TCP peer that disconnected in the middle of a frame.
    pub disconnected_mid_frame: u64,
    /// A UDP packet from an address other than the configured remote.
    pub foreign_source: u64,
    /// A frame that cannot exist on a bus (a standard identifier above 0x7FF, a remote CAN FD
    /// frame).
    pub invalid_frame: u64,
}

impl MalformedCounters {
    /// Sum of all rejections.
    pub fn total(&self) -> u64 {
        self.truncated
            + self.oversized
            + self.wrong_version
            + self.wrong_op_code
            + self.count_mismatch
            + self.bad_handshake
            + self.disconnected_mid_frame
            + self.foreign_source
            + self.invalid_frame
    }
}

/// Counters of a transport since it was opened.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BusCounters {
    /// Frames handed to the transport and sent.
    pub tx_frames: u64,
    /// Sends that failed (the frame was not sent).
    pub tx_errors: u64,
    /// Frames received and returned by `recv_deadline` (after filtering).
    pub rx_frames: u64,
    /// Frames received but dropped by the receive filters.
    pub rx_filtered: u64,
    /// Error frames received (also returned by `recv_deadline`).
    pub rx_error_frames: u64,
    /// cannelloni UDP: packets received.
    pub rx_packets: u64,
    /// cannelloni UDP: sequence numbers skipped between consecutive packets (lost or reordered
    /// packets on the network), counted modulo 256.
    pub rx_sequence_gaps: u64,
    /// Malformed input rejected, by kind.
    pub malformed: MalformedCounters,
    /// cannelloni TCP: connections established (server: accepted; client: connected).
    pub connections: u64,
    /// Bus-off events seen in error frames.
    pub bus_off_events: u64,
    /// Error-passive events seen in error frames.
    pub error_passive_events: u64,
}

/// A receive filter with SocketCAN semantics: a frame passes if
/// `received_can_id & mask == id & mask`, where both words carry the EFF/RTR flags.
/// An empty filter list passes everything.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct CanFilter {
    /// Identifier word (with `CAN_EFF_FLAG` for extended identifiers).
    pub id: u32,
    /// Mask word; include `CAN_EFF_FLAG` to tell standard from extended.
    pub mask: u32,
}

impl CanFilter {
    /// Passes exactly one standard identifier.
    pub fn standard(id: u32) -> Self {
        CanFilter {
            id,
            mask: crate::frame::CAN_SFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG,
        }
    }
    /// Passes exactly one extended identifier.
    pub fn extended(id: u32) -> Self {
        CanFilter {
            id: id | CAN_EFF_FLAG,
            mask: crate::frame::CAN_EFF_MASK | CAN_EFF_FLAG | CAN_RTR_FLAG,
        }
    }
    /// True if the frame passes this filter. Error frames are not subject to filters.
    pub fn matches(&self, frame: &CanFrame) -> bool {
        let word = frame.linux_can_id() & !CAN_ERR_FLAG;
        word & self.mask == self.id & self.mask
    }
}

/// True if the frame passes the filter list (empty list: everything passes; error frames always).
pub fn passes_filters(filters: &[CanFilter], frame: &CanFrame) -> bool {
    frame.is_error() || filters.is_empty() || filters.iter().any(|f| f.matches(frame))
}

/// A CAN bus: send a frame, receive one with a deadline, report state and counters.
///
/// Synchronous and allocation-free per frame after open, so the daemon's real-time loop can call
/// it every cycle. Received error frames are returned like other frames (check
/// [`CanFrame::is_error`]) and update [`Bus::bus_state`].
pub trait Bus: Send {
    /// Sends one frame. Does not block longer than the transport's short send timeout.
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError>;

    /// Receives the next frame, waiting at most until `deadline`; `Ok(None)` when it passed.
    /// A deadline in the past polls once without waiting.
    fn recv_deadline(&mut self, deadline: Instant) -> Result<Option<CanFrame>, BusError>;

    /// Receives the next frame, waiting at most `timeout`.
    fn recv_timeout(&mut self, timeout: Duration) -> Result<Option<CanFrame>, BusError> {
        self.recv_deadline(Instant::now() + timeout)
    }

    /// Sets the receive filters (replacing earlier ones); an empty list receives everything.
    /// SocketCAN filters in the kernel; the cannelloni transports filter in user space.
    fn set_filters(&mut self, filters: &[CanFilter]) -> Result<(), BusError>;

    /// The current state (controller fault confinement, or link state of a network transport).
    fn bus_state(&self) -> BusState;

    /// Counters since open.
    fn counters(&self) -> BusCounters;

    /// A short name of the bus for logs and `candump`-style output (`vcan0`, `cannelloni`...).
    fn name(&self) -> &str;
}

/// A boxed bus (what [`open_bus`] returns) is a bus, so code generic over `B: Bus` takes it.
impl<B: Bus + ?Sized> Bus for Box<B> {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        (**self).send(frame)
    }
    fn recv_deadline(&mut self, deadline: Instant) -> Result<Option<CanFrame>, BusError> {
        (**self).recv_deadline(deadline)
    }
    fn set_filters(&mut self, filters: &[CanFilter]) -> Result<(), BusError> {
        (**self).set_filters(filters)
    }
    fn bus_state(&self) -> BusState {
        (**self).bus_state()
    }
    fn counters(&self) -> BusCounters {
        (**self).counters()
    }
    fn name(&self) -> &str {
        (**self).name()
    }
}

/// Where a bus is: the one address syntax of CLI, config and docs.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum BusAddress {
    /// `socketcan:IFACE`
    SocketCan { interface: String },
    /// `cannelloni:LOCAL_IP:LOCAL_PORT:REMOTE_IP:REMOTE_PORT` (UDP)
    CannelloniUdp {
        local: SocketAddr,
        remote: SocketAddr,
    },
    /// `cannelloni-tcp-server:LISTEN_IP:PORT`
    CannelloniTcpServer { listen: SocketAddr },
    /// `cannelloni-tcp:SERVER_IP:PORT`
    CannelloniTcpClient { server: SocketAddr },
}

/// A bus address that could not be parsed; the message names the part that is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("bad bus address {address:?}: {reason} (expected socketcan:IFACE, cannelloni:LOCAL_IP:LOCAL_PORT:REMOTE_IP:REMOTE_PORT, cannelloni-tcp-server:LISTEN_IP:PORT or cannelloni-tcp:SERVER_IP:PORT)")]
pub struct BusAddressError {
    pub address: String,
    pub reason: String,
}

/// Splits `IP:PORT[:IP:PORT...]` into host and port parts, honouring `[v6]` brackets.
fn split_endpoints(text: &str) -> Result<Vec<SocketAddr>, String> {
    let mut endpoints = Vec::new();
    let mut rest = text;
    while !rest.is_empty() {
        let (ip_text, after_ip) = if let Some(inner) = rest.strip_prefix('[') {
            let close = inner.find(']').ok_or("missing ']' after an IPv6 address")?;
            (&inner[..close], &inner[close + 1..])
        } else {
            let colon = rest.find(':').ok_or("missing ':PORT'")?;
            (&rest[..colon], &rest[colon..])
        };
        let after_colon = after_ip.strip_prefix(':').ok_or("missing ':PORT'")?;
        let (port_text, next) = match after_colon.find(':') {
            Some(colon) => (&after_colon[..colon], &after_colon[colon + 1..]),
            None => (after_colon, ""),
        };
        let ip: IpAddr = ip_text
            .parse()
            .map_err(|_| format!("{ip_text:?} is not an IP address"))?;
        let port: u16 = port_text
            .parse()
            .map_err(|_| format!("{port_text:?} is not a port number (0..65535)"))?;
        endpoints.push(SocketAddr::new(ip, port));
        if after_colon.len() > port_text.len() && next.is_empty() {
            return Err("trailing ':'".to_string());
        }
        rest = next;
    }
    Ok(endpoints)
}

impl FromStr for BusAddress {
    type Err = BusAddressError;

    fn from_str(text: &str) -> Result<Self, Self::Err> {
        let error = |reason: String| BusAddressError {
            address: text.to_string(),
            reason,
        };
        let (scheme, rest) = text
            .split_once(':')
            .ok_or_else(|| error("missing the transport prefix".to_string()))?;
        match scheme {
            "socketcan" => {
                let valid = !rest.is_empty()
                    && rest.len() < 16
                    && rest
                        .bytes()
                        .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-' || b == b'.');
                if !valid {
                    return Err(error(format!("{rest:?} is not a network interface name")));
                }
                Ok(BusAddress::SocketCan {
                    interface: rest.to_string(),
                })
            }
            "cannelloni" => match split_endpoints(rest).map_err(error)?.as_slice() {
                [local, remote] => Ok(BusAddress::CannelloniUdp {
                    local: *local,
                    remote: *remote,
                }),
                _ => Err(error(
                    "cannelloni UDP needs LOCAL_IP:LOCAL_PORT:REMOTE_IP:REMOTE_PORT".to_string(),
                )),
            },
            "cannelloni-tcp-server" => match split_endpoints(rest).map_err(error)?.as_slice() {
                [listen] => Ok(BusAddress::CannelloniTcpServer { listen: *listen }),
                _ => Err(error("the TCP server needs LISTEN_IP:PORT".to_string())),
            },
            "cannelloni-tcp" => match split_endpoints(rest).map_err(error)?.as_slice() {
                [server] => Ok(BusAddress::CannelloniTcpClient { server: *server }),
                _ => Err(error("the TCP client needs SERVER_IP:PORT".to_string())),
            },
            other => Err(error(format!("unknown transport {other:?}"))),
        }
    }
}

fn fmt_endpoint(f: &mut fmt::Formatter<'_>, address: &SocketAddr) -> fmt::Result {
    match address {
        SocketAddr::V4(v4) => write!(f, "{}:{}", v4.ip(), v4.port()),
        SocketAddr::V6(v6) => write!(f, "[{}]:{}", v6.ip(), v6.port()),
    }
}

impl fmt::Display for BusAddress {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            BusAddress::SocketCan { interface } => write!(f, "socketcan:{interface}"),
            BusAddress::CannelloniUdp { local, remote } => {
                write!(f, "cannelloni:")?;
                fmt_endpoint(f, local)?;
                write!(f, ":")?;
                fmt_endpoint(f, remote)
            }
            BusAddress::CannelloniTcpServer { listen } => {
                write!(f, "cannelloni-tcp-server:")?;
                fmt_endpoint(f, listen)
            }
            BusAddress::CannelloniTcpClient { server } => {
                write!(f, "cannelloni-tcp:")?;
                fmt_endpoint(f, server)
            }
        }
    }
}

impl serde::Serialize for BusAddress {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        serializer.collect_str(self)
    }
}

impl<'de> serde::Deserialize<'de> for BusAddress {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let text = String::deserialize(deserializer)?;
        text.parse().map_err(serde::de::Error::custom)
    }
}

/// Opens the bus at `address`. A TCP server returns at once (the peer is accepted later, inside
/// `send`/`recv_deadline`); a TCP client connects once here and reconnects later when it must.
pub fn open_bus(address: &BusAddress) -> Result<Box<dyn Bus>, BusError> {
    Ok(match address {
        BusAddress::SocketCan { interface } => {
            Box::new(crate::socketcan_bus::SocketCanBus::open(interface)?)
        }
        BusAddress::CannelloniUdp { local, remote } => Box::new(
            crate::cannelloni_udp::CannelloniUdpBus::open(*local, *remote)?,
        ),
        BusAddress::CannelloniTcpServer { listen } => {
            Box::new(crate::cannelloni_tcp::CannelloniTcpBus::listen(*listen)?)
        }
        BusAddress::CannelloniTcpClient { server } => {
            Box::new(crate::cannelloni_tcp::CannelloniTcpBus::connect(*server)?)
        }
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_address_form_parses_and_prints_back() {
        for text in [
            "socketcan:vcan0",
            "socketcan:can0",
            "cannelloni:127.0.0.1:20000:127.0.0.1:20001",
            "cannelloni:[::1]:20000:[::1]:20001",
            "cannelloni-tcp-server:0.0.0.0:20000",
            "cannelloni-tcp:192.0.2.7:20000",
        ] {
            let address: BusAddress = text.parse().unwrap();
            assert_eq!(address.to_string(), text);
        }
    }

    #[test]
    fn bad_addresses_name_what_is_wrong() {
        let cases = [
            ("vcan0", "prefix"),
            ("socketcan:", "interface"),
            ("socketcan:this-name-is-too-long", "interface"),
            ("cannelloni:127.0.0.1:20000", "LOCAL_IP"),
            ("cannelloni:127.0.0.1:x:127.0.0.1:1", "port"),
            ("cannelloni:localhost:1:127.0.0.1:1", "IP address"),
            ("cannelloni-tcp:127.0.0.1:70000", "port"),
            ("cannelloni-tcp:127.0.0.1:1:", "trailing"),
            ("cannelloni-tcp-server:127.0.0.1", "PORT"),
            ("udp:1.2.3.4:5", "unknown transport"),
        ];
        for (text, expected) in cases {
            let error = text.parse::<BusAddress>().unwrap_err();
            assert!(error.to_string().contains(expected), "{text}: {error}");
        }
    }

    #[test]
    fn filters_follow_socketcan_semantics() {
        let frame = CanFrame::new_standard(0x190, &[0]).unwrap();
        let ext = CanFrame::new_extended(0x190, &[0]).unwrap();
        assert!(CanFilter::standard(0x190).matches(&frame));
        assert!(!CanFilter::standard(0x190).matches(&ext));
        assert!(CanFilter::extended(0x190).matches(&ext));
        assert!(!CanFilter::standard(0x191).matches(&frame));
        let range = CanFilter {
            id: 0x180,
            mask: 0x780,
        };
        assert!(range.matches(&frame));
        assert!(passes_filters(&[], &frame));
        assert!(!passes_filters(&[CanFilter::standard(0x10)], &frame));
        let error_frame = CanFrame::new_error(0x40, [0; 8]).unwrap();
        assert!(passes_filters(&[CanFilter::standard(0x10)], &error_frame));
    }
}
