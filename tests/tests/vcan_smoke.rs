//! Smoke tests of the vcan suite itself, on raw libc SocketCAN (no io-drivers): they prove the
//! runner, the guest and the bus before any higher-level vcan test is trusted. Each skips
//! loudly (`SKIPPED (no vcan): NAME`) when `PNEUMA_VCAN_IFACE` is unset.

use std::io::Read;
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

use pneuma_tests::raw_can::{CanFrame, RawCanSocket};
use pneuma_tests::vcan::{iface_or_skip, second_iface_or_skip};

/// Mask matching a whole standard identifier (and the EFF flag, so extended ids do not pass).
const STANDARD_ID_MASK: u32 = 0x8000_07FF;
/// Mask matching a whole extended identifier and the EFF flag.
const EXTENDED_ID_MASK: u32 = 0x9FFF_FFFF;
const EFF_FLAG: u32 = 0x8000_0000;

const RECEIVE_TIMEOUT: Duration = Duration::from_secs(2);

#[test]
fn vcan_smoke_round_trip_between_two_sockets() {
    let Some(iface) = iface_or_skip("vcan_smoke_round_trip_between_two_sockets") else {
        return;
    };
    let sender = RawCanSocket::open(&iface).unwrap();
    let receiver = RawCanSocket::open(&iface).unwrap();
    receiver.set_filters(&[(0x5A1, STANDARD_ID_MASK)]).unwrap();
    const FRAMES: u32 = 1000;
    for sequence in 0..FRAMES {
        let frame = CanFrame::standard(0x5A1, &sequence.to_le_bytes()).unwrap();
        sender.send(&frame).unwrap();
        let received = receiver
            .recv_timeout(RECEIVE_TIMEOUT)
            .unwrap()
            .unwrap_or_else(|| panic!("frame {sequence} never arrived"));
        assert_eq!(received, frame, "frame {sequence}");
    }
}

#[test]
fn vcan_smoke_burst_arrives_complete_and_in_order() {
    let Some(iface) = iface_or_skip("vcan_smoke_burst_arrives_complete_and_in_order") else {
        return;
    };
    let sender = RawCanSocket::open(&iface).unwrap();
    let receiver = RawCanSocket::open(&iface).unwrap();
    receiver.set_filters(&[(0x5A2, STANDARD_ID_MASK)]).unwrap();
    // 100 frames back to back: within vcan's default txqueuelen and the socket's receive buffer.
    for sequence in 0..100u8 {
        sender
            .send(&CanFrame::standard(0x5A2, &[sequence, !sequence]).unwrap())
            .unwrap();
    }
    for sequence in 0..100u8 {
        let received = receiver.recv_timeout(RECEIVE_TIMEOUT).unwrap().unwrap();
        assert_eq!(received.payload(), &[sequence, !sequence]);
    }
}

#[test]
fn vcan_smoke_filters_select_by_id_and_frame_format() {
    let Some(iface) = iface_or_skip("vcan_smoke_filters_select_by_id_and_frame_format") else {
        return;
    };
    let sender = RawCanSocket::open(&iface).unwrap();
    let extended_only = RawCanSocket::open(&iface).unwrap();
    extended_only
        .set_filters(&[(0x18FF_0010 | EFF_FLAG, EXTENDED_ID_MASK)])
        .unwrap();
    let standard_only = RawCanSocket::open(&iface).unwrap();
    standard_only
        .set_filters(&[(0x010, STANDARD_ID_MASK)])
        .unwrap();

    let standard = CanFrame::standard(0x010, &[1]).unwrap();
    let extended = CanFrame::extended(0x18FF_0010, &[2]).unwrap();
    let other = CanFrame::standard(0x011, &[3]).unwrap();
    for frame in [&other, &standard, &extended] {
        sender.send(frame).unwrap();
    }
    assert_eq!(
        extended_only.recv_timeout(RECEIVE_TIMEOUT).unwrap(),
        Some(extended)
    );
    assert_eq!(
        standard_only.recv_timeout(RECEIVE_TIMEOUT).unwrap(),
        Some(standard)
    );
    // nothing else passes either filter
    assert_eq!(
        extended_only
            .recv_timeout(Duration::from_millis(100))
            .unwrap(),
        None
    );
    assert_eq!(
        standard_only
            .recv_timeout(Duration::from_millis(100))
            .unwrap(),
        None
    );
}

#[test]
fn vcan_smoke_receive_deadline_expires_without_traffic() {
    let Some(iface) = iface_or_skip("vcan_smoke_receive_deadline_expires_without_traffic") else {
        return;
    };
    let receiver = RawCanSocket::open(&iface).unwrap();
    receiver.set_filters(&[(0x7EE, STANDARD_ID_MASK)]).unwrap();
    let started = Instant::now();
    let timeout = Duration::from_millis(50);
    assert_eq!(receiver.recv_timeout(timeout).unwrap(), None);
    assert!(started.elapsed() >= timeout, "returned before the deadline");
}

#[test]
fn vcan_smoke_candump_sees_raw_frames() {
    let Some(iface) = iface_or_skip("vcan_smoke_candump_sees_raw_frames") else {
        return;
    };
    // candump of can-utils, filtered to our id, exits after one frame (-n 1), log format (-L).
    let mut candump = Command::new("candump")
        .args(["-L", "-n", "1", &format!("{iface},5A5:7FF")])
        .stdout(Stdio::piped())
        .stderr(Stdio::piped())
        .spawn()
        .expect("candump (can-utils) starts");
    let sender = RawCanSocket::open(&iface).unwrap();
    let frame = CanFrame::standard(0x5A5, &[0xC0, 0xFF, 0xEE]).unwrap();
    // candump needs a moment to bind: resend until it has seen one (or give up after 20 s).
    let give_up = Instant::now() + Duration::from_secs(20);
    let status = loop {
        sender.send(&frame).unwrap();
        if let Some(status) = candump.try_wait().unwrap() {
            break Some(status);
        }
        if Instant::now() > give_up {
            let _ = candump.kill();
            break None;
        }
        std::thread::sleep(Duration::from_millis(20));
    };
    let mut output = String::new();
    candump
        .stdout
        .take()
        .unwrap()
        .read_to_string(&mut output)
        .unwrap();
    let _ = candump.wait();
    assert!(
        status.is_some_and(|status| status.success()),
        "candump: {status:?} {output}"
    );
    // e.g. "(1700000000.123456) vcan0 5A5#C0FFEE"
    assert!(output.contains(&format!("{iface} 5A5#C0FFEE")), "{output}");
}

#[test]
fn vcan_smoke_second_interface_is_a_separate_bus() {
    let Some(iface) = iface_or_skip("vcan_smoke_second_interface_is_a_separate_bus") else {
        return;
    };
    let Some(second) = second_iface_or_skip("vcan_smoke_second_interface_is_a_separate_bus") else {
        return;
    };
    let on_first = RawCanSocket::open(&iface).unwrap();
    on_first.set_filters(&[(0x5A6, STANDARD_ID_MASK)]).unwrap();
    let sender_second = RawCanSocket::open(&second).unwrap();
    let on_second = RawCanSocket::open(&second).unwrap();
    on_second.set_filters(&[(0x5A6, STANDARD_ID_MASK)]).unwrap();
    let frame = CanFrame::standard(0x5A6, &[6]).unwrap();
    sender_second.send(&frame).unwrap();
    assert_eq!(
        on_second.recv_timeout(RECEIVE_TIMEOUT).unwrap(),
        Some(frame)
    );
    assert_eq!(
        on_first.recv_timeout(Duration::from_millis(100)).unwrap(),
        None
    );
}
