//! `recv_deadline` honours an in-cycle deadline to the microsecond on every transport: with no
//! traffic it returns `None` no earlier than the deadline (a 300 us deadline is not rounded up
//! to a millisecond), and a frame sent before the deadline is returned. Only "not before the
//! deadline" and "the frame arrives" are asserted; how late each wait returned is printed
//! (`--nocapture`), since a loaded machine can wake a thread late but never early.
//! The wait itself is `io_drivers::readiness` (`ppoll` with a nanosecond timeout).

mod common;

use std::net::SocketAddr;
use std::time::{Duration, Instant};

use common::free_udp_ports;
use io_drivers::cannelloni_tcp::CannelloniTcpBus;
use io_drivers::cannelloni_udp::CannelloniUdpBus;
use io_drivers::socketcan_bus::SocketCanBus;
use io_drivers::{Bus, CanFrame};

/// The in-cycle deadline of these tests.
const IN_CYCLE: Duration = Duration::from_micros(300);
/// Waits per transport; lateness is reported as min / median / max.
const ROUNDS: usize = 20;

fn loopback(port: u16) -> SocketAddr {
    SocketAddr::from(([127, 0, 0, 1], port))
}

/// Runs `ROUNDS` receives with `now + wait` deadlines and no traffic; each must return `None`,
/// not before its deadline. Prints how late they returned.
fn assert_idle_waits_end_not_before_the_deadline(label: &str, bus: &mut dyn Bus, wait: Duration) {
    let mut late_us = Vec::with_capacity(ROUNDS);
    for round in 0..ROUNDS {
        let deadline = Instant::now() + wait;
        let got = bus.recv_deadline(deadline).unwrap();
        let returned = Instant::now();
        assert_eq!(got, None, "{label}: round {round} received a frame");
        assert!(
            returned >= deadline,
            "{label}: round {round} returned {:?} before the deadline",
            deadline - returned
        );
        late_us.push((returned - deadline).as_secs_f64() * 1e6);
    }
    late_us.sort_by(f64::total_cmp);
    println!(
        "{label}: recv_deadline(now + {} us), no traffic: late by {:.1} / {:.1} / {:.1} us \
         (min / median / max of {ROUNDS})",
        wait.as_micros(),
        late_us[0],
        late_us[ROUNDS / 2],
        late_us[ROUNDS - 1],
    );
}

/// A frame sent before the deadline is returned: one already queued, and one sent from another
/// thread while the receiver waits.
fn assert_frame_before_the_deadline_is_returned(
    label: &str,
    sender: &mut dyn Bus,
    receiver: &mut dyn Bus,
) {
    let frame = CanFrame::new_standard(0x5A0, &[1, 2, 3, 4]).unwrap();
    sender.send(&frame).unwrap();
    // Loopback delivers within the send; the generous deadline only covers a descheduled sender.
    let got = receiver
        .recv_deadline(Instant::now() + Duration::from_secs(2))
        .unwrap();
    assert_eq!(got, Some(frame), "{label}: queued frame");

    let later = CanFrame::new_standard(0x5A1, &[5]).unwrap();
    let deadline = Instant::now() + Duration::from_secs(2);
    let (got, waited) = std::thread::scope(|scope| {
        scope.spawn(|| {
            std::thread::sleep(Duration::from_micros(200));
            sender.send(&later).unwrap();
        });
        let start = Instant::now();
        let got = receiver.recv_deadline(deadline).unwrap();
        (got, start.elapsed())
    });
    assert_eq!(got, Some(later), "{label}: frame sent during the wait");
    println!(
        "{label}: a frame sent 200 us into the wait was returned after {:.1} us",
        waited.as_secs_f64() * 1e6
    );
}

#[test]
fn udp_deadline_is_exact_and_frames_before_it_arrive() {
    let (port_a, port_b) = free_udp_ports();
    let mut a = CannelloniUdpBus::open(loopback(port_a), loopback(port_b)).unwrap();
    let mut b = CannelloniUdpBus::open(loopback(port_b), loopback(port_a)).unwrap();
    assert_idle_waits_end_not_before_the_deadline("cannelloni UDP", &mut b, IN_CYCLE);
    assert_idle_waits_end_not_before_the_deadline(
        "cannelloni UDP",
        &mut b,
        Duration::from_micros(1500),
    );
    assert_frame_before_the_deadline_is_returned("cannelloni UDP", &mut a, &mut b);
}

#[test]
fn tcp_deadline_is_exact_and_frames_before_it_arrive() {
    let mut server = CannelloniTcpBus::listen(loopback(0)).unwrap();
    // No peer yet: the server waits on its listener.
    assert_idle_waits_end_not_before_the_deadline("cannelloni TCP, no peer", &mut server, IN_CYCLE);
    let mut client = CannelloniTcpBus::connect(server.local_addr().unwrap()).unwrap();
    let end = Instant::now() + Duration::from_secs(5);
    while !(server.is_negotiated() && client.is_negotiated()) {
        assert!(Instant::now() < end, "handshake did not complete");
        let _ = server.recv_timeout(Duration::from_millis(5)).unwrap();
        let _ = client.recv_timeout(Duration::from_millis(5)).unwrap();
    }
    assert_idle_waits_end_not_before_the_deadline("cannelloni TCP", &mut server, IN_CYCLE);
    assert_idle_waits_end_not_before_the_deadline("cannelloni TCP", &mut client, IN_CYCLE);
    assert_frame_before_the_deadline_is_returned("cannelloni TCP", &mut client, &mut server);
    assert_frame_before_the_deadline_is_returned("cannelloni TCP", &mut server, &mut client);
}

#[test]
fn tcp_client_without_a_server_waits_exactly_to_the_deadline() {
    // A port nobody listens on: the connection attempt is refused at once on loopback, then the
    // client sleeps to its next attempt or the deadline, whichever comes first.
    let port = common::free_tcp_port();
    let mut client = CannelloniTcpBus::connect(loopback(port)).unwrap();
    assert!(!client.is_negotiated());
    assert_idle_waits_end_not_before_the_deadline(
        "cannelloni TCP client, no server",
        &mut client,
        IN_CYCLE,
    );
}

#[test]
fn vcan_recv_deadline_is_exact_and_frames_before_it_arrive() {
    let Some(iface) =
        testkit::vcan::iface_or_skip("vcan_recv_deadline_is_exact_and_frames_before_it_arrive")
    else {
        return;
    };
    let mut sender = SocketCanBus::open(&iface).unwrap();
    let mut receiver = SocketCanBus::open(&iface).unwrap();
    // Only this test's identifiers: other traffic on a shared vcan must not end the idle waits.
    receiver
        .set_filters(&[
            io_drivers::CanFilter::standard(0x5A0),
            io_drivers::CanFilter::standard(0x5A1),
        ])
        .unwrap();
    assert_idle_waits_end_not_before_the_deadline("SocketCAN", &mut receiver, IN_CYCLE);
    assert_frame_before_the_deadline_is_returned("SocketCAN", &mut sender, &mut receiver);
}
