//! One round trip per transport on loopback: A sends a frame, B receives it and sends it back,
//! A receives it. cannelloni UDP and TCP in one process (two buses, two sockets). SocketCAN's
//! round trip needs vcan: see the `vcan_round_trip_time_of_10000_frames` test of the vcan suite.
//! Run: `cargo bench -p io-drivers --bench transport`.

use std::hint::black_box;
use std::time::{Duration, Instant};

use criterion::{criterion_group, criterion_main, Criterion};
use io_drivers::cannelloni_tcp::CannelloniTcpBus;
use io_drivers::cannelloni_udp::CannelloniUdpBus;
use io_drivers::{Bus, CanFrame};

fn round_trip(a: &mut dyn Bus, b: &mut dyn Bus, frame: &CanFrame) {
    a.send(frame).unwrap();
    let got = b.recv_timeout(Duration::from_secs(1)).unwrap().unwrap();
    b.send(&got).unwrap();
    black_box(a.recv_timeout(Duration::from_secs(1)).unwrap().unwrap());
}

fn transports(c: &mut Criterion) {
    let frame = CanFrame::new_standard(0x190, &[1, 2, 3, 4, 5, 6, 7, 8]).unwrap();

    let probe_a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let probe_b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let (addr_a, addr_b) = (probe_a.local_addr().unwrap(), probe_b.local_addr().unwrap());
    drop((probe_a, probe_b));
    let mut udp_a = CannelloniUdpBus::open(addr_a, addr_b).unwrap();
    let mut udp_b = CannelloniUdpBus::open(addr_b, addr_a).unwrap();
    c.bench_function("transport: cannelloni UDP round trip (loopback)", |b| {
        b.iter(|| round_trip(&mut udp_a, &mut udp_b, &frame))
    });

    let mut server = CannelloniTcpBus::listen("127.0.0.1:0".parse().unwrap()).unwrap();
    let mut client = CannelloniTcpBus::connect(server.local_addr().unwrap()).unwrap();
    let end = Instant::now() + Duration::from_secs(5);
    while !(server.is_negotiated() && client.is_negotiated()) && Instant::now() < end {
        let _ = server.recv_timeout(Duration::from_millis(5));
        let _ = client.recv_timeout(Duration::from_millis(5));
    }
    c.bench_function("transport: cannelloni TCP round trip (loopback)", |b| {
        b.iter(|| round_trip(&mut client, &mut server, &frame))
    });
}

criterion_group! {
    name = benches;
    config = Criterion::default().sample_size(30).measurement_time(std::time::Duration::from_secs(3));
    targets = transports
}
criterion_main!(benches);
