//! The steady-state send/receive path allocates nothing: a counting global allocator watches
//! this thread while frames go back and forth over cannelloni UDP and TCP on loopback and over
//! a MemoryBus pair, and the E2E check and codec of one cycle run.

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use io_drivers::cannelloni_tcp::CannelloniTcpBus;
use io_drivers::cannelloni_udp::CannelloniUdpBus;
use io_drivers::protocol::{next_counter, Rpdo1, Sync, Tpdo1, Tpdo2};
use io_drivers::{Bus, CanFrame, E2eChecker, NodeId};

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

use testkit::alloc::allocations_during;

/// One control cycle's bus traffic between a "daemon" bus and a "DAQ" bus, checked.
fn cycle(daemon: &mut dyn Bus, daq: &mut dyn Bus, checker: &mut E2eChecker, counter: u8) {
    let node = NodeId::default();
    let sync = Sync { counter }.encode();
    daemon.send(&sync).unwrap();
    checker.expect_counter(counter);
    let got = daq.recv_timeout(Duration::from_secs(2)).unwrap().unwrap();
    assert_eq!(got, sync);
    daq.send(
        &Tpdo1 {
            position_raw: 100,
            p1_raw: 200,
            p2_raw: 300,
            counter,
        }
        .encode(node),
    )
    .unwrap();
    daq.send(
        &Tpdo2 {
            supply_raw: 1,
            temperature_raw: 2,
            status: 1,
            counter,
        }
        .encode(node),
    )
    .unwrap();
    for _ in 0..2 {
        let frame: CanFrame = daemon
            .recv_timeout(Duration::from_secs(2))
            .unwrap()
            .unwrap();
        assert!(checker.check(&frame).is_ok());
    }
    daemon
        .send(
            &Rpdo1 {
                valve_raw: 1000,
                enable: true,
                counter,
            }
            .encode(node),
        )
        .unwrap();
    assert!(daq.recv_timeout(Duration::from_secs(2)).unwrap().is_some());
    // The deadline path with nothing to receive.
    assert!(daemon.recv_deadline(Instant::now()).unwrap().is_none());
}

fn run_cycles(daemon: &mut dyn Bus, daq: &mut dyn Bus) -> u64 {
    let mut checker = E2eChecker::new(NodeId::default());
    let mut counter = 1;
    for _ in 0..50 {
        cycle(daemon, daq, &mut checker, counter);
        counter = next_counter(counter);
    }
    allocations_during(|| {
        for _ in 0..1000 {
            cycle(daemon, daq, &mut checker, counter);
            counter = next_counter(counter);
        }
    })
}

#[test]
fn steady_state_udp_and_tcp_cycles_do_not_allocate() {
    let probe_a = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let probe_b = std::net::UdpSocket::bind("127.0.0.1:0").unwrap();
    let (a, b): (SocketAddr, SocketAddr) =
        (probe_a.local_addr().unwrap(), probe_b.local_addr().unwrap());
    drop((probe_a, probe_b));
    let mut daemon = CannelloniUdpBus::open(a, b).unwrap();
    let mut daq = CannelloniUdpBus::open(b, a).unwrap();
    assert_eq!(
        run_cycles(&mut daemon, &mut daq),
        0,
        "UDP: allocations in 1000 cycles"
    );

    let mut server = CannelloniTcpBus::listen("127.0.0.1:0".parse().unwrap()).unwrap();
    let mut client = CannelloniTcpBus::connect(server.local_addr().unwrap()).unwrap();
    let end = Instant::now() + Duration::from_secs(5);
    while !(server.is_negotiated() && client.is_negotiated()) {
        assert!(Instant::now() < end, "TCP handshake did not complete");
        let _ = server.recv_timeout(Duration::from_millis(5)).unwrap();
        let _ = client.recv_timeout(Duration::from_millis(5)).unwrap();
    }
    assert_eq!(
        run_cycles(&mut client, &mut server),
        0,
        "TCP: allocations in 1000 cycles"
    );

    // The counter itself works: a Vec allocates.
    assert!(allocations_during(|| drop(std::hint::black_box(vec![1u8; 16]))) >= 1);
}

#[test]
fn memory_bus_cycles_do_not_allocate() {
    let (mut daemon, mut daq) = io_drivers::MemoryBus::pair();
    assert_eq!(
        run_cycles(&mut daemon, &mut daq),
        0,
        "MemoryBus: allocations in 1000 cycles"
    );
}
