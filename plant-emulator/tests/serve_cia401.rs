//! `pneuma-plant serve --profile cia401` as a process on cannelloni UDP, against a master
//! built from io-drivers' CANopen pieces (its SDO client): boot-up, SDO uploads of 0x1000 and
//! 0x1008, TPDO1 remapped to 0x6401:1..4 with transmission type 1, NMT start, SYNC ->
//! TPDO1, RPDO2 -> the valve, and the exit summary and trace of the cia401 node.

mod serve_common;

use std::time::{Duration, Instant};

use io_drivers::canopen::SdoClient;
use io_drivers::{Bus, CanFrame, NodeId};
use serve_common::{udp, NodeProcess};

const NODE: u8 = 0x10;

fn wait_for(bus: &mut dyn Bus, id: u32, timeout: Duration) -> Option<CanFrame> {
    let end = Instant::now() + timeout;
    while Instant::now() < end {
        if let Ok(Some(frame)) = bus.recv_deadline(end) {
            if frame.id() == id {
                return Some(frame);
            }
        }
    }
    None
}

#[test]
fn cia401_node_over_udp_sdo_remap_sync_and_rpdo() {
    let mut transport = udp();
    let node = NodeProcess::start(&transport.node_bus, &["--profile", "cia401"]);
    let bus = transport.master.as_mut();
    let boot = wait_for(bus, 0x710, Duration::from_secs(10)).expect("boot-up message");
    assert_eq!(boot.data(), &[0x00]);
    let id = NodeId::new(NODE).unwrap();
    {
        let mut sdo = SdoClient::new(bus, id, Duration::from_millis(500));
        assert_eq!(sdo.upload_u32(0x1000, 0).unwrap(), 0x000C_0191);
        assert_eq!(
            sdo.upload(0x1008, 0).unwrap(),
            b"pneuma-plant CiA 401 emulator".to_vec()
        );
        sdo.download_u32(0x1800, 1, 0x8000_0190).unwrap();
        sdo.download_u8(0x1A00, 0, 0).unwrap();
        for sub in 1..=4u8 {
            sdo.download_u32(0x1A00, sub, 0x6401_0010 | (u32::from(sub) << 8))
                .unwrap();
        }
        sdo.download_u8(0x1A00, 0, 4).unwrap();
        sdo.download_u8(0x1800, 2, 1).unwrap();
        sdo.download_u32(0x1800, 1, 0x190).unwrap();
        sdo.download_u32(0x1801, 1, 0x8000_0290).unwrap();
    }
    bus.send(&CanFrame::new_standard(0x000, &[0x01, NODE]).unwrap())
        .unwrap();
    let sync = CanFrame::new_standard(0x080, &[]).unwrap();
    let mut positions = Vec::new();
    for k in 0..200 {
        if k == 20 {
            // RPDO2 (predefined): 0x6411:1 = 24000, the valve opens towards chamber 1
            bus.send(&CanFrame::new_standard(0x310, &24000i16.to_le_bytes()).unwrap())
                .unwrap();
        }
        bus.send(&sync).unwrap();
        let tpdo = wait_for(bus, 0x190, Duration::from_secs(2)).expect("TPDO1 after a SYNC");
        assert_eq!(tpdo.len(), 8);
        positions.push(i16::from_le_bytes([tpdo.data()[0], tpdo.data()[1]]));
    }
    let at_rest = positions[10];
    assert!(
        (i32::from(at_rest) - 16384).abs() < 40,
        "position raw at rest {at_rest}"
    );
    assert!(
        positions[199] > at_rest + 100,
        "the piston moves out: {at_rest} -> {}",
        positions[199]
    );
    let (summary, trace) = node.stop();
    assert_eq!(summary["profile"], "cia401");
    assert_eq!(summary["syncs"], 200);
    assert_eq!(summary["tpdo_sent"], 200);
    assert_eq!(summary["output_raw"], 24000);
    assert_eq!(trace.len(), 200);
}
