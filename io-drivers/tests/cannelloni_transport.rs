//! cannelloni UDP and TCP transports: round trips, interop with hand-made packets as the
//! cannelloni daemon sends them, malformed input, and two-process runs on loopback (30 000 frames
//! at the pace of a 1 kHz loop; 100 000 as fast as possible, loss and bursts measured).

mod common;

use std::io::{Read, Write};
use std::net::{SocketAddr, TcpStream, UdpSocket};
use std::time::{Duration, Instant};

use common::{
    free_tcp_port, free_udp_ports, receive_sequence, sequence_frame, Peer, SequenceReport,
};
use io_drivers::bus::BusState;
use io_drivers::cannelloni::{encode_udp_packet, TCP_HANDSHAKE};
use io_drivers::cannelloni_tcp::CannelloniTcpBus;
use io_drivers::cannelloni_udp::CannelloniUdpBus;
use io_drivers::frame::CANFD_BRS;
use io_drivers::{open_bus, Bus, BusAddress, BusError, CanFilter, CanFrame};

fn loopback(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

fn udp_pair() -> (CannelloniUdpBus, CannelloniUdpBus) {
    let (port_a, port_b) = free_udp_ports();
    let a = CannelloniUdpBus::open(loopback(port_a), loopback(port_b)).unwrap();
    let b = CannelloniUdpBus::open(loopback(port_b), loopback(port_a)).unwrap();
    (a, b)
}

fn sample_frames() -> Vec<CanFrame> {
    vec![
        CanFrame::new_standard(0x080, &[7]).unwrap(),
        CanFrame::new_standard(0x190, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap(),
        CanFrame::new_extended(0x1ABC_DEF0, &[]).unwrap(),
        CanFrame::new_remote(0x123, false, 4).unwrap(),
        CanFrame::new_fd(0x210, false, &[0x55; 64], CANFD_BRS).unwrap(),
        CanFrame::new_fd(
            0x1234_5678,
            true,
            &[1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
            0,
        )
        .unwrap(),
        CanFrame::new_error(0x40, [0, 0, 0, 0, 0, 0, 0, 0]).unwrap(),
    ]
}

#[test]
fn udp_round_trip_of_every_frame_kind() {
    let (mut a, mut b) = udp_pair();
    for frame in sample_frames() {
        a.send(&frame).unwrap();
        let got = b
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .expect("a frame");
        assert_eq!(got, frame);
        b.send(&got).unwrap();
        assert_eq!(a.recv_timeout(Duration::from_secs(2)).unwrap(), Some(frame));
    }
    assert_eq!(b.counters().rx_frames, sample_frames().len() as u64);
    assert_eq!(b.counters().rx_sequence_gaps, 0);
    assert_eq!(b.counters().rx_error_frames, 1);
}

#[test]
fn udp_deadline_receive_returns_none_when_nothing_comes() {
    let (_a, mut b) = udp_pair();
    let start = Instant::now();
    assert_eq!(b.recv_timeout(Duration::from_millis(30)).unwrap(), None);
    assert!(start.elapsed() >= Duration::from_millis(30));
    // A deadline in the past polls once.
    assert_eq!(
        b.recv_deadline(Instant::now() - Duration::from_millis(5))
            .unwrap(),
        None
    );
}

#[test]
fn udp_multi_frame_packets_as_cannelloni_sends_them() {
    let (port_raw, port_bus) = free_udp_ports();
    let raw = UdpSocket::bind(loopback(port_raw)).unwrap();
    let mut bus = CannelloniUdpBus::open(loopback(port_bus), loopback(port_raw)).unwrap();
    let frames = sample_frames();
    let mut packet = [0u8; 512];
    let n = encode_udp_packet(9, &frames, &mut packet).unwrap();
    raw.send_to(&packet[..n], loopback(port_bus)).unwrap();
    let n = encode_udp_packet(12, &frames[..1], &mut packet).unwrap();
    raw.send_to(&packet[..n], loopback(port_bus)).unwrap();
    for frame in frames.iter().chain(&frames[..1]) {
        assert_eq!(
            bus.recv_timeout(Duration::from_secs(2)).unwrap().as_ref(),
            Some(frame)
        );
    }
    let counters = bus.counters();
    assert_eq!(counters.rx_packets, 2);
    assert_eq!(
        counters.rx_sequence_gaps, 2,
        "packets 10 and 11 are missing"
    );

    // What the bus sends is a cannelloni packet.
    bus.send(&frames[1]).unwrap();
    let mut buffer = [0u8; 256];
    raw.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    let (len, _) = raw.recv_from(&mut buffer).unwrap();
    assert_eq!(
        &buffer[..len],
        &[2, 0, 0, 0, 1, 0, 0, 0x01, 0x90, 8, 1, 2, 3, 4, 5, 6, 7, 8]
    );
}

#[test]
fn udp_malformed_packets_are_counted_and_dropped() {
    let (port_raw, port_bus) = free_udp_ports();
    let raw = UdpSocket::bind(loopback(port_raw)).unwrap();
    let mut bus = CannelloniUdpBus::open(loopback(port_bus), loopback(port_raw)).unwrap();
    let good: &[u8] = &[2, 0, 1, 0, 1, 0, 0, 0x01, 0x23, 2, 0xAA, 0xBB];
    let cases: [&[u8]; 7] = [
        &[2, 0],                                                 // truncated header
        &[2, 0, 1, 0, 2, 0, 0, 0x01, 0x23, 2, 0xAA, 0xBB],       // count says 2, holds 1
        &[3, 0, 1, 0, 1, 0, 0, 0x01, 0x23, 2, 0xAA, 0xBB],       // wrong version
        &[2, 2, 1, 0, 1, 0, 0, 0x01, 0x23, 2, 0xAA, 0xBB],       // NACK op code
        &[2, 0, 1, 0, 1, 0, 0, 0x01, 0x23, 2, 0xAA, 0xBB, 0xCC], // trailing byte
        &[2, 0, 1, 0, 1, 0, 0, 0x01, 0x23, 15, 0xAA, 0xBB],      // classic len 15
        &[2, 0, 1, 0, 1, 0, 0, 0x01, 0x23, 0x80 | 64, 0],        // FD frame cut short
    ];
    for packet in cases {
        raw.send_to(packet, loopback(port_bus)).unwrap();
    }
    raw.send_to(good, loopback(port_bus)).unwrap();
    let frame = bus
        .recv_timeout(Duration::from_secs(2))
        .unwrap()
        .expect("the good packet's frame");
    assert_eq!(frame, CanFrame::new_standard(0x123, &[0xAA, 0xBB]).unwrap());
    let malformed = bus.counters().malformed;
    assert_eq!(malformed.truncated, 3);
    assert_eq!(malformed.wrong_version, 1);
    assert_eq!(malformed.wrong_op_code, 1);
    assert_eq!(malformed.count_mismatch, 1);
    assert_eq!(malformed.oversized, 1);
    assert_eq!(bus.counters().rx_frames, 1);

    // A packet from another address is not ours.
    let stranger = UdpSocket::bind("127.0.0.2:0").unwrap();
    stranger.send_to(good, loopback(port_bus)).unwrap();
    assert_eq!(bus.recv_timeout(Duration::from_millis(200)).unwrap(), None);
    assert_eq!(bus.counters().malformed.foreign_source, 1);
}

#[test]
fn udp_filters_drop_other_identifiers() {
    let (mut a, mut b) = udp_pair();
    b.set_filters(&[CanFilter::standard(0x190)]).unwrap();
    a.send(&CanFrame::new_standard(0x080, &[1]).unwrap())
        .unwrap();
    a.send(&CanFrame::new_standard(0x190, &[2]).unwrap())
        .unwrap();
    let got = b.recv_timeout(Duration::from_secs(2)).unwrap().unwrap();
    assert_eq!(got.id(), 0x190);
    assert_eq!(b.counters().rx_filtered, 1);
}

fn tcp_pair() -> (CannelloniTcpBus, CannelloniTcpBus) {
    let mut server = CannelloniTcpBus::listen(loopback(0)).unwrap();
    let address = server.local_addr().unwrap();
    let mut client = CannelloniTcpBus::connect(address).unwrap();
    // The handshake completes as both sides run.
    let end = Instant::now() + Duration::from_secs(5);
    while !(server.is_negotiated() && client.is_negotiated()) {
        assert!(Instant::now() < end, "handshake did not complete");
        let _ = server.recv_timeout(Duration::from_millis(5)).unwrap();
        let _ = client.recv_timeout(Duration::from_millis(5)).unwrap();
    }
    (server, client)
}

#[test]
fn tcp_round_trip_both_directions() {
    let (mut server, mut client) = tcp_pair();
    assert_eq!(server.bus_state(), BusState::Active);
    for frame in sample_frames() {
        client.send(&frame).unwrap();
        assert_eq!(
            server.recv_timeout(Duration::from_secs(2)).unwrap(),
            Some(frame)
        );
        server.send(&frame).unwrap();
        assert_eq!(
            client.recv_timeout(Duration::from_secs(2)).unwrap(),
            Some(frame)
        );
    }
    assert_eq!(server.counters().connections, 1);
}

#[test]
fn tcp_wire_bytes_are_the_cannelloni_stream() {
    let mut server = CannelloniTcpBus::listen(loopback(0)).unwrap();
    let mut raw = TcpStream::connect(server.local_addr().unwrap()).unwrap();
    raw.set_read_timeout(Some(Duration::from_secs(2))).unwrap();
    raw.write_all(TCP_HANDSHAKE).unwrap();
    // Two frames in one write, the second one split across writes.
    raw.write_all(&[0, 0, 0x01, 0x23, 2, 0xAA, 0xBB, 0x80, 0, 0])
        .unwrap();
    raw.write_all(&[0x01, 0]).unwrap();
    assert_eq!(
        server.recv_timeout(Duration::from_secs(2)).unwrap(),
        Some(CanFrame::new_standard(0x123, &[0xAA, 0xBB]).unwrap())
    );
    assert_eq!(
        server.recv_timeout(Duration::from_secs(2)).unwrap(),
        Some(CanFrame::new_extended(0x1, &[]).unwrap())
    );
    let mut banner = [0u8; 12];
    raw.read_exact(&mut banner).unwrap();
    assert_eq!(&banner, TCP_HANDSHAKE);
    server
        .send(&CanFrame::new_fd(0x10, false, &[9; 12], CANFD_BRS).unwrap())
        .unwrap();
    let mut wire = [0u8; 18];
    raw.read_exact(&mut wire).unwrap();
    assert_eq!(&wire[..6], &[0, 0, 0, 0x10, 0x80 | 12, CANFD_BRS]);
    assert_eq!(&wire[6..], &[9; 12]);
}

/// Connects a raw peer, sends `bytes`, closes; returns the server's counters afterwards.
fn server_after_raw_peer(bytes: &[u8], then_close: bool) -> (CannelloniTcpBus, TcpStream) {
    let mut server = CannelloniTcpBus::listen(loopback(0)).unwrap();
    let mut raw = TcpStream::connect(server.local_addr().unwrap()).unwrap();
    raw.write_all(bytes).unwrap();
    if then_close {
        raw.shutdown(std::net::Shutdown::Write).unwrap();
    }
    let end = Instant::now() + Duration::from_millis(300);
    while Instant::now() < end {
        let _ = server.recv_timeout(Duration::from_millis(20)).unwrap();
    }
    (server, raw)
}

#[test]
fn tcp_malformed_input_is_counted_and_the_connection_dropped() {
    let (server, _raw) = server_after_raw_peer(b"HELLOv1xxxxx", false);
    assert_eq!(server.counters().malformed.bad_handshake, 1);
    assert_eq!(server.bus_state(), BusState::Disconnected);

    let oversized = [
        &TCP_HANDSHAKE[..],
        &[0, 0, 0x01, 0x23, 9, 1, 2, 3, 4, 5, 6, 7, 8, 9],
    ]
    .concat();
    let (server, _raw) = server_after_raw_peer(&oversized, false);
    assert_eq!(server.counters().malformed.oversized, 1);

    let bad_fd = [&TCP_HANDSHAKE[..], &[0, 0, 0x01, 0x23, 0x80 | 13, 0]].concat();
    let (server, _raw) = server_after_raw_peer(&bad_fd, false);
    assert_eq!(server.counters().malformed.oversized, 1);

    let mid_frame = [&TCP_HANDSHAKE[..], &[0, 0, 0x01, 0x23, 4, 1, 2]].concat();
    let (server, _raw) = server_after_raw_peer(&mid_frame, true);
    assert_eq!(server.counters().malformed.disconnected_mid_frame, 1);

    let (server, _raw) = server_after_raw_peer(&TCP_HANDSHAKE[..5], true);
    assert_eq!(
        server.counters().malformed.disconnected_mid_frame,
        1,
        "closed inside the handshake"
    );

    let clean_close = [&TCP_HANDSHAKE[..], &[0, 0, 0x01, 0x23, 1, 7]].concat();
    let (mut server, _raw) = server_after_raw_peer(&clean_close, true);
    assert_eq!(server.counters().malformed.total(), 0);
    assert_eq!(server.counters().rx_frames, 1);
    assert_eq!(
        server.send(&sample_frames()[0]).unwrap_err().to_string(),
        BusError::NotConnected.to_string()
    );
}

#[test]
fn tcp_server_accepts_the_next_peer_and_client_reconnects() {
    let mut server = CannelloniTcpBus::listen(loopback(0)).unwrap();
    let address = server.local_addr().unwrap();
    for round in 0..2u8 {
        let mut client = CannelloniTcpBus::connect(address).unwrap();
        let frame = CanFrame::new_standard(0x100 + u32::from(round), &[round]).unwrap();
        let end = Instant::now() + Duration::from_secs(5);
        loop {
            match client.send(&frame) {
                Ok(()) => break,
                Err(BusError::NotConnected) => {
                    assert!(Instant::now() < end, "client never negotiated");
                    let _ = server.recv_timeout(Duration::from_millis(5)).unwrap();
                    let _ = client.recv_timeout(Duration::from_millis(5)).unwrap();
                }
                Err(error) => panic!("{error}"),
            }
        }
        let mut got = None;
        while got.is_none() && Instant::now() < end {
            got = server.recv_timeout(Duration::from_millis(50)).unwrap();
        }
        assert_eq!(got, Some(frame));
    }
    assert_eq!(server.counters().connections, 2);
}

#[test]
fn open_bus_builds_each_network_transport() {
    let (port_a, port_b) = free_udp_ports();
    let udp: BusAddress = format!("cannelloni:127.0.0.1:{port_a}:127.0.0.1:{port_b}")
        .parse()
        .unwrap();
    assert_eq!(open_bus(&udp).unwrap().bus_state(), BusState::Active);
    let port = free_tcp_port();
    let server: BusAddress = format!("cannelloni-tcp-server:127.0.0.1:{port}")
        .parse()
        .unwrap();
    let mut server_bus = open_bus(&server).unwrap();
    let client: BusAddress = format!("cannelloni-tcp:127.0.0.1:{port}").parse().unwrap();
    let mut client_bus = open_bus(&client).unwrap();
    let end = Instant::now() + Duration::from_secs(5);
    while client_bus.bus_state() != BusState::Active || server_bus.bus_state() != BusState::Active {
        assert!(Instant::now() < end);
        let _ = server_bus.recv_timeout(Duration::from_millis(5)).unwrap();
        let _ = client_bus.recv_timeout(Duration::from_millis(5)).unwrap();
    }
}

// ----- two processes on loopback --------------------------------------------------------------

/// Entry of the receiving peer process (run by the tests below, never by hand).
#[test]
#[ignore = "entry of a peer process; the two-process tests run it"]
fn peer_receiver_entry() {
    let address: BusAddress = common::peer_env("PEER_BUS").parse().unwrap();
    let expected: u64 = common::peer_env("PEER_COUNT").parse().unwrap();
    // PEER_RCVBUF: open the UDP transport with this receive buffer instead of the default.
    let mut bus: Box<dyn Bus> = match (&address, std::env::var("PEER_RCVBUF")) {
        (BusAddress::CannelloniUdp { local, remote }, Ok(bytes)) => {
            let udp =
                CannelloniUdpBus::open_with_receive_buffer(*local, *remote, bytes.parse().unwrap())
                    .unwrap();
            eprintln!(
                "peer: UDP receive buffer granted: {} bytes",
                udp.receive_buffer_bytes()
            );
            Box::new(udp)
        }
        _ => open_bus(&address).unwrap(),
    };
    println!("READY");
    let report = receive_sequence(
        bus.as_mut(),
        expected,
        Duration::from_secs(20),
        Duration::from_secs(2),
    );
    println!("{}", report.to_line());
    let counters = bus.counters();
    println!(
        "COUNTERS rx_packets={} rx_sequence_gaps={} malformed={}",
        counters.rx_packets,
        counters.rx_sequence_gaps,
        counters.malformed.total()
    );
}

/// Sends `count` sequence frames, `per_cycle` every `period` (absolute deadlines), or as fast as
/// possible for a zero period; returns (sent, send errors, elapsed).
fn send_sequence(
    bus: &mut dyn Bus,
    count: u32,
    per_cycle: u32,
    period: Duration,
) -> (u64, u64, Duration) {
    let start = Instant::now();
    let mut deadline = start;
    let (mut sent, mut errors) = (0u64, 0u64);
    let mut seq = 0;
    while seq < count {
        for _ in 0..per_cycle.min(count - seq) {
            match bus.send(&sequence_frame(seq)) {
                Ok(()) => sent += 1,
                Err(_) => errors += 1,
            }
            seq += 1;
        }
        if !period.is_zero() {
            deadline += period;
            common::sleep_until(deadline);
        }
    }
    (sent, errors, start.elapsed())
}

/// The two-process runs share the 2 cores badly: one at a time.
static TWO_PROCESS_LOCK: std::sync::Mutex<()> = std::sync::Mutex::new(());

/// Starts the receiver process on `receiver_bus`, opens `sender_bus` here, waits for the link.
fn start_two_processes(
    receiver_bus: &str,
    sender_bus: &str,
    count: u32,
    rcvbuf: Option<usize>,
) -> (Peer, Box<dyn Bus>) {
    let mut env = vec![
        ("PEER_BUS", receiver_bus.to_string()),
        ("PEER_COUNT", count.to_string()),
    ];
    if let Some(bytes) = rcvbuf {
        env.push(("PEER_RCVBUF", bytes.to_string()));
    }
    let mut peer = Peer::spawn("peer_receiver_entry", &env);
    assert!(
        peer.line_with("READY", Duration::from_secs(30)).is_some(),
        "peer did not start"
    );
    let address: BusAddress = sender_bus.parse().unwrap();
    let mut bus = open_bus(&address).unwrap();
    let end = Instant::now() + Duration::from_secs(10);
    while bus.bus_state() != BusState::Active {
        assert!(Instant::now() < end, "no connection to the peer");
        let _ = bus.recv_timeout(Duration::from_millis(10)).unwrap();
    }
    (peer, bus)
}

fn finish_two_processes(mut peer: Peer) -> (SequenceReport, String) {
    let result = peer
        .line_with("RESULT", Duration::from_secs(60))
        .expect("the peer's result");
    let counters = peer
        .line_with("COUNTERS", Duration::from_secs(5))
        .unwrap_or_default();
    assert!(peer.finish(), "peer process failed");
    (
        SequenceReport::from_line(&result).expect("a parsable result"),
        counters,
    )
}

fn paced_run(receiver_bus: &str, sender_bus: &str, label: &str) {
    const COUNT: u32 = 30_000;
    let _one_at_a_time = TWO_PROCESS_LOCK
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let (peer, mut bus) = start_two_processes(receiver_bus, sender_bus, COUNT, None);
    let (sent, errors, elapsed) = send_sequence(bus.as_mut(), COUNT, 3, Duration::from_millis(1));
    let (report, counters) = finish_two_processes(peer);
    eprintln!(
        "{label} paced: sent {sent} in {:.2} s, {report:?} {counters}",
        elapsed.as_secs_f64()
    );
    assert_eq!((sent, errors), (u64::from(COUNT), 0));
    assert_eq!(report.received, u64::from(COUNT), "frames lost: {report:?}");
    assert_eq!(
        (report.out_of_order, report.duplicates, report.corrupt),
        (0, 0, 0)
    );
}

fn burst_run(receiver_bus: &str, sender_bus: &str, label: &str, rcvbuf: Option<usize>) {
    const COUNT: u32 = 100_000;
    let _one_at_a_time = TWO_PROCESS_LOCK
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner());
    let (peer, mut bus) = start_two_processes(receiver_bus, sender_bus, COUNT, rcvbuf);
    let (sent, errors, elapsed) = send_sequence(bus.as_mut(), COUNT, 1, Duration::ZERO);
    let (report, counters) = finish_two_processes(peer);
    let lost = u64::from(COUNT) - report.received;
    eprintln!(
        "{label} burst: {COUNT} frames offered in {:.3} s ({:.0} frames/s), {sent} sent, {errors} send errors, \
         {} received, {lost} lost ({:.2} %), longest loss run {}, out of order {}; {counters}",
        elapsed.as_secs_f64(),
        f64::from(COUNT) / elapsed.as_secs_f64(),
        report.received,
        100.0 * lost as f64 / f64::from(COUNT),
        report.longest_loss_run,
        report.out_of_order,
    );
    assert_eq!(sent + errors, u64::from(COUNT));
    assert!(report.received > 0 && report.received <= sent);
    assert_eq!(
        (report.out_of_order, report.duplicates, report.corrupt),
        (0, 0, 0)
    );
}

#[test]
fn udp_two_processes_30000_frames_at_1khz_pace_none_lost_or_reordered() {
    let (port_a, port_b) = free_udp_ports();
    paced_run(
        &format!("cannelloni:127.0.0.1:{port_b}:127.0.0.1:{port_a}"),
        &format!("cannelloni:127.0.0.1:{port_a}:127.0.0.1:{port_b}"),
        "UDP",
    );
}

#[test]
fn udp_two_processes_100000_frames_burst_measured() {
    // With the transport's receive buffer (4 MiB asked), then with a kernel-default sized one.
    for (rcvbuf, label) in [
        (None, "UDP (4 MiB receive buffer)"),
        (Some(212_992), "UDP (208 KiB receive buffer)"),
    ] {
        let (port_a, port_b) = free_udp_ports();
        burst_run(
            &format!("cannelloni:127.0.0.1:{port_b}:127.0.0.1:{port_a}"),
            &format!("cannelloni:127.0.0.1:{port_a}:127.0.0.1:{port_b}"),
            label,
            rcvbuf,
        );
    }
}

#[test]
fn tcp_two_processes_30000_frames_at_1khz_pace_none_lost_or_reordered() {
    let port = free_tcp_port();
    paced_run(
        &format!("cannelloni-tcp-server:127.0.0.1:{port}"),
        &format!("cannelloni-tcp:127.0.0.1:{port}"),
        "TCP",
    );
}

#[test]
fn tcp_two_processes_100000_frames_burst_measured() {
    let port = free_tcp_port();
    burst_run(
        &format!("cannelloni-tcp-server:127.0.0.1:{port}"),
        &format!("cannelloni-tcp:127.0.0.1:{port}"),
        "TCP",
        None,
    );
}
