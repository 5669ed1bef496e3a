//! The CiA 401 node's per-frame path is allocation-free once configured: SYNC with TPDOs,
//! RPDOs on reception and at the SYNC, expedited SDO uploads and downloads, heartbeats in and
//! out, event-timer TPDOs and the consumer timeout (EMCY 0x8130, error value). Counted with
//! the test kit's counting global allocator, on the test's own thread.

use io_drivers::canopen::sdo::SdoRequest;
use io_drivers::CanFrame;
use plant_emulator::cia401::{Cia401Config, Cia401Node};
use plant_emulator::{NodeSettings, Plant, PlantConfig};

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

const MS: u64 = 1_000_000;

fn frame(id: u32, data: &[u8]) -> CanFrame {
    CanFrame::new_standard(id, data).unwrap()
}

#[test]
fn sync_pdos_sdo_heartbeats_and_the_consumer_do_not_allocate() {
    let mut config = PlantConfig::default();
    config.sensors.pressure_noise_pa = 50.0;
    let plant = Plant::new(config).unwrap();
    let mut node = Cia401Node::new(plant, NodeSettings::default(), Cia401Config::default(), &[]);
    let node_id = node.settings().node_id;
    node.boot(0);
    let sdo_download = |index: u16, sub: u8, value: u32, len: u8| {
        SdoRequest::InitiateDownload {
            index,
            sub,
            expedited: Some((value.to_le_bytes(), len)),
            size: Some(u32::from(len)),
        }
        .encode(node_id)
    };
    // configure (may allocate: start-up): TPDO1 = 0x6401:1..4 type 1, consumer of node 1
    let setup = [
        sdo_download(0x1800, 1, 0x8000_0190, 4),
        sdo_download(0x1A00, 0, 0, 1),
        sdo_download(0x1A00, 1, 0x6401_0110, 4),
        sdo_download(0x1A00, 2, 0x6401_0210, 4),
        sdo_download(0x1A00, 3, 0x6401_0310, 4),
        sdo_download(0x1A00, 4, 0x6401_0410, 4),
        sdo_download(0x1A00, 0, 4, 1),
        sdo_download(0x1800, 2, 1, 1),
        sdo_download(0x1800, 1, 0x190, 4),
        sdo_download(0x1401, 2, 1, 1),
        sdo_download(0x1016, 1, (1 << 16) | 50, 4),
    ];
    for request in &setup {
        node.on_frame(request, 0);
    }
    node.on_frame(&frame(0x000, &[0x01, 0x10]), 0);
    let sync = frame(0x080, &[]);
    let heartbeat = frame(0x701, &[0x05]);
    let upload = SdoRequest::InitiateUpload {
        index: 0x6401,
        sub: 1,
    }
    .encode(node_id);
    let write_output = sdo_download(0x6411, 1, 20000, 2);
    let mut frames_out = 0usize;
    let allocated = testkit::alloc::allocations_during(|| {
        for k in 1..=2000u64 {
            let now = k * MS;
            let raw = (16384 + (k % 100) as i16 * 50).to_le_bytes();
            frames_out += node.on_frame(&frame(0x310, &raw), now).frame_count();
            frames_out += node.on_frame(&sync, now).frame_count();
            if k % 10 == 0 {
                frames_out += node.on_frame(&heartbeat, now).frame_count();
                frames_out += node.on_frame(&upload, now).frame_count();
            }
            if k % 500 == 0 {
                frames_out += node.on_frame(&write_output, now).frame_count();
            }
            frames_out += node.on_tick(now).frame_count();
        }
        // the master goes quiet: the consumer fires (EMCY, error value, pre-operational)
        for k in 2001..=2100u64 {
            frames_out += node.on_tick(k * MS).frame_count();
        }
    });
    assert!(frames_out > 2000, "{frames_out}");
    assert_eq!(node.summary().heartbeat_consumer_timeouts, 1);
    assert_eq!(node.od().output, 16384);
    assert_eq!(
        allocated, 0,
        "{allocated} allocations on the per-frame path"
    );
}
