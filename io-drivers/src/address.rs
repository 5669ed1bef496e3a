//! Where a bus is and how to open it: the one bus address syntax of CLI, config and docs
//! ([`BusAddress`]) and [`open_bus`], which picks the transport. This module sits above the
//! transports (it imports them; none imports it).
//!
//! Address syntax:
//! - `socketcan:IFACE` (e.g. `socketcan:can0`, `socketcan:vcan0`)
//! - `cannelloni:LOCAL_IP:LOCAL_PORT:REMOTE_IP:REMOTE_PORT` (cannelloni UDP, format version 2)
//! - `cannelloni-tcp-server:LISTEN_IP:PORT` (cannelloni TCP, accepts one peer at a time)
//! - `cannelloni-tcp:SERVER_IP:PORT` (cannelloni TCP client)
//!
//! IPv6 addresses go in brackets: `cannelloni-tcp:[::1]:20000`.

use std::fmt;
use std::net::{IpAddr, SocketAddr};
use std::str::FromStr;

use crate::bus::{Bus, BusError};
use crate::cannelloni_tcp::CannelloniTcpBus;
use crate::cannelloni_udp::CannelloniUdpBus;
use crate::socketcan_bus::SocketCanBus;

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
        BusAddress::SocketCan { interface } => Box::new(SocketCanBus::open(interface)?),
        BusAddress::CannelloniUdp { local, remote } => {
            Box::new(CannelloniUdpBus::open(*local, *remote)?)
        }
        BusAddress::CannelloniTcpServer { listen } => Box::new(CannelloniTcpBus::listen(*listen)?),
        BusAddress::CannelloniTcpClient { server } => Box::new(CannelloniTcpBus::connect(*server)?),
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
}
