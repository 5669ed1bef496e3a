//! Free loopback ports for the tests' UDP/TCP endpoints, and cannelloni address pairs.

use std::net::{TcpListener, UdpSocket};

/// A UDP port on 127.0.0.1 that was free a moment ago (the OS picked it; it is released again).
pub fn free_udp_port() -> u16 {
    UdpSocket::bind("127.0.0.1:0")
        .and_then(|socket| socket.local_addr())
        .map(|address| address.port())
        .expect("bind a probe UDP socket on loopback")
}

/// Two distinct free UDP ports (both probe sockets are held until both are chosen).
pub fn free_udp_ports() -> (u16, u16) {
    let a = UdpSocket::bind("127.0.0.1:0").expect("bind a probe UDP socket on loopback");
    let b = UdpSocket::bind("127.0.0.1:0").expect("bind a probe UDP socket on loopback");
    (
        a.local_addr().expect("probe address").port(),
        b.local_addr().expect("probe address").port(),
    )
}

/// A TCP port on 127.0.0.1 that was free a moment ago.
pub fn free_tcp_port() -> u16 {
    TcpListener::bind("127.0.0.1:0")
        .and_then(|listener| listener.local_addr())
        .map(|address| address.port())
        .expect("bind a probe TCP listener on loopback")
}

/// Two ends of one cannelloni UDP link on loopback: (daemon's bus address, DAQ's bus address),
/// e.g. `cannelloni:127.0.0.1:A:127.0.0.1:B` and `cannelloni:127.0.0.1:B:127.0.0.1:A`.
pub fn cannelloni_udp_pair() -> (String, String) {
    let (daemon, daq) = free_udp_ports();
    (
        format!("cannelloni:127.0.0.1:{daemon}:127.0.0.1:{daq}"),
        format!("cannelloni:127.0.0.1:{daq}:127.0.0.1:{daemon}"),
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_pair_has_two_ports_mirrored() {
        let (daemon, daq) = cannelloni_udp_pair();
        let d: Vec<&str> = daemon.split(':').collect();
        let q: Vec<&str> = daq.split(':').collect();
        assert_eq!((d[2], d[4]), (q[4], q[2]));
        assert_ne!(d[2], d[4]);
    }
}
