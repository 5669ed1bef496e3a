//! Unit tests of the CiA 401 node: the object dictionary and the PDO mapping rules, SYNC
//! transmission types, RPDO transmission types, heartbeat producer and consumer (timeout ->
//! EMCY 0x8130, error value, error behaviour), NMT resets, faults, determinism.

use io_drivers::canopen::od::MAX_OBJECT_LEN;
use io_drivers::canopen::{ObjectDictionary, SdoAbortCode};
use io_drivers::protocol::NmtState;
use io_drivers::CanFrame;

use super::*;
use crate::config::PlantConfig;
use crate::daq::{Actions, ClockMode, NodeSettings};
use crate::plant::Plant;

const MS: u64 = 1_000_000;

fn node_with(settings: NodeSettings, faults: &[&str]) -> Cia401Node {
    let plant = Plant::new(PlantConfig::default()).unwrap();
    let faults: Vec<_> = faults
        .iter()
        .map(|f| Cia401FaultSpec::parse(f).unwrap())
        .collect();
    Cia401Node::new(plant, settings, Cia401Config::default(), &faults)
}

fn booted(faults: &[&str]) -> (Cia401Node, Actions) {
    let mut node = node_with(NodeSettings::default(), faults);
    let boot = node.boot(0);
    (node, boot)
}

fn frame(id: u32, data: &[u8]) -> CanFrame {
    CanFrame::new_standard(id, data).unwrap()
}

fn frames(actions: &Actions) -> Vec<(u32, Vec<u8>)> {
    actions
        .frames()
        .map(|f| (f.id(), f.data().to_vec()))
        .collect()
}

fn read_u32(node: &Cia401Node, index: u16, sub: u8) -> u32 {
    let mut out = [0u8; MAX_OBJECT_LEN];
    let len = node.od().read(index, sub, &mut out).unwrap();
    let mut b = [0u8; 4];
    b[..len.min(4)].copy_from_slice(&out[..len.min(4)]);
    u32::from_le_bytes(b)
}

fn write(node: &mut Cia401Node, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
    node.od_mut().write(index, sub, data)
}

fn nmt(node: &mut Cia401Node, command: u8, now_ns: u64) -> Actions {
    node.on_frame(&frame(0x000, &[command, 0x10]), now_ns)
}

/// TPDO1 = 0x6401:1..4 with transmission type `tt`, TPDO2 disabled (as the daemon configures).
fn remap_tpdo1(node: &mut Cia401Node, tt: u8) {
    write(node, 0x1800, 1, &(0x8000_0190u32).to_le_bytes()).unwrap();
    write(node, 0x1A00, 0, &[0]).unwrap();
    for sub in 1..=4u8 {
        let entry = 0x6401_0010u32 | (u32::from(sub) << 8);
        write(node, 0x1A00, sub, &entry.to_le_bytes()).unwrap();
    }
    write(node, 0x1A00, 0, &[4]).unwrap();
    write(node, 0x1800, 2, &[tt]).unwrap();
    write(node, 0x1800, 1, &(0x190u32).to_le_bytes()).unwrap();
    write(node, 0x1801, 1, &(0x8000_0290u32).to_le_bytes()).unwrap();
}

#[test]
fn boots_with_a_boot_up_message_into_pre_operational() {
    let (node, boot) = booted(&[]);
    assert_eq!(frames(&boot), vec![(0x710, vec![0x00])]);
    assert_eq!(node.nmt_state(), NmtState::PreOperational);
    assert_eq!(read_u32(&node, 0x1000, 0), 0x000C_0191);
    let mut out = [0u8; MAX_OBJECT_LEN];
    let len = node.od().read(0x1008, 0, &mut out).unwrap();
    assert_eq!(&out[..len], b"pneuma-plant CiA 401 emulator");
    assert_eq!(read_u32(&node, 0x1017, 0), 100);
    assert_eq!(read_u32(&node, 0x1018, 0), 4);
    assert_eq!(read_u32(&node, 0x1018, 1), 0);
    assert_eq!(read_u32(&node, 0x1029, 1), 0);
    assert_eq!(read_u32(&node, 0x6443, 1), 1);
    assert_eq!(read_u32(&node, 0x6444, 1), 16384);
    assert_eq!(read_u32(&node, 0x6411, 1), 16384);
    assert_eq!(node.valve_opening(), 0.0);
    // the predefined connection set
    assert_eq!(read_u32(&node, 0x1800, 1), 0x8000_0190);
    assert_eq!(read_u32(&node, 0x1801, 1), 0x290);
    assert_eq!(read_u32(&node, 0x1801, 2), 255);
    assert_eq!(read_u32(&node, 0x1801, 5), 10);
    assert_eq!(read_u32(&node, 0x1A01, 0), 4);
    assert_eq!(read_u32(&node, 0x1A01, 4), 0x6401_0410);
    assert_eq!(read_u32(&node, 0x1400, 1), 0x8000_0210);
    assert_eq!(read_u32(&node, 0x1401, 1), 0x310);
    assert_eq!(read_u32(&node, 0x1601, 1), 0x6411_0110);
    // inputs sampled at boot: the plant at rest
    let supply = read_u32(&node, 0x6401, 4) as i16;
    assert!(supply > 10_000, "supply raw {supply}");
}

#[test]
fn access_rights_and_lengths() {
    let (mut node, _) = booted(&[]);
    let e = |r: Result<(), SdoAbortCode>| r.unwrap_err();
    assert_eq!(
        e(write(&mut node, 0x1000, 0, &[0; 4])),
        SdoAbortCode::READ_ONLY
    );
    assert_eq!(
        e(write(&mut node, 0x6401, 1, &[0; 2])),
        SdoAbortCode::READ_ONLY
    );
    assert_eq!(
        e(write(&mut node, 0x1018, 2, &[0; 4])),
        SdoAbortCode::READ_ONLY
    );
    assert_eq!(
        e(write(&mut node, 0x1017, 0, &[0; 4])),
        SdoAbortCode::LENGTH_TOO_HIGH
    );
    assert_eq!(
        e(write(&mut node, 0x1017, 0, &[0])),
        SdoAbortCode::LENGTH_TOO_LOW
    );
    assert_eq!(
        e(write(&mut node, 0x1029, 1, &[3])),
        SdoAbortCode::VALUE_RANGE
    );
    assert_eq!(
        e(write(&mut node, 0x2000, 0, &[0])),
        SdoAbortCode::OBJECT_DOES_NOT_EXIST
    );
    assert_eq!(
        e(write(&mut node, 0x6411, 2, &[0; 2])),
        SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST
    );
    let mut out = [0u8; MAX_OBJECT_LEN];
    assert_eq!(
        node.od().read(0x6401, 5, &mut out).unwrap_err(),
        SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST
    );
    assert_eq!(
        node.od().read(0x1804, 1, &mut out).unwrap_err(),
        SdoAbortCode::OBJECT_DOES_NOT_EXIST
    );
    assert_eq!(
        node.od().read(0x1800, 4, &mut out).unwrap_err(),
        SdoAbortCode::SUB_INDEX_DOES_NOT_EXIST
    );
    write(&mut node, 0x6444, 1, &(-5i32).to_le_bytes()).unwrap();
    assert_eq!(read_u32(&node, 0x6444, 1) as i32, -5);
}

#[test]
fn mapping_follows_the_cia301_rules() {
    let (mut node, _) = booted(&[]);
    let e = |r: Result<(), SdoAbortCode>| r.unwrap_err();
    let entry = |v: u32| v.to_le_bytes();
    // TPDO2 is enabled: no mapping change
    assert_eq!(
        e(write(&mut node, 0x1A01, 1, &entry(0x6401_0110))),
        SdoAbortCode::UNSUPPORTED_ACCESS
    );
    assert_eq!(
        e(write(&mut node, 0x1A01, 0, &[0])),
        SdoAbortCode::UNSUPPORTED_ACCESS
    );
    // TPDO1 is disabled and empty
    assert_eq!(
        e(write(&mut node, 0x1A00, 1, &entry(0x6401_0120))),
        SdoAbortCode::GENERAL_INCOMPATIBILITY
    );
    assert_eq!(
        e(write(&mut node, 0x1A00, 1, &entry(0x6000_0110))),
        SdoAbortCode::OBJECT_DOES_NOT_EXIST
    );
    assert_eq!(
        e(write(&mut node, 0x1A00, 1, &entry(0x1000_0020))),
        SdoAbortCode::CANNOT_MAP
    );
    assert_eq!(
        e(write(&mut node, 0x1600, 1, &entry(0x6401_0110))),
        SdoAbortCode::CANNOT_MAP
    );
    for sub in 1..=5u8 {
        let value = 0x6401_0010 | (u32::from(sub.min(4)) << 8);
        write(&mut node, 0x1A00, sub, &entry(value)).unwrap();
    }
    assert_eq!(
        e(write(&mut node, 0x1A00, 0, &[9])),
        SdoAbortCode::PDO_LENGTH_EXCEEDED
    );
    assert_eq!(
        e(write(&mut node, 0x1A00, 0, &[5])),
        SdoAbortCode::PDO_LENGTH_EXCEEDED
    );
    assert_eq!(
        e(write(&mut node, 0x1A00, 0, &[6])),
        SdoAbortCode::CANNOT_MAP
    );
    write(&mut node, 0x1A00, 0, &[4]).unwrap();
    // sub 0 != 0: entries are locked
    assert_eq!(
        e(write(&mut node, 0x1A00, 1, &entry(0x6401_0110))),
        SdoAbortCode::UNSUPPORTED_ACCESS
    );
    // transmission types and COB-IDs
    assert_eq!(
        e(write(&mut node, 0x1800, 2, &[241])),
        SdoAbortCode::VALUE_RANGE
    );
    assert_eq!(
        e(write(&mut node, 0x1800, 2, &[252])),
        SdoAbortCode::VALUE_RANGE
    );
    write(&mut node, 0x1800, 2, &[1]).unwrap();
    assert_eq!(
        e(write(&mut node, 0x1801, 1, &entry(0x291))),
        SdoAbortCode::VALUE_RANGE
    );
    assert_eq!(
        e(write(&mut node, 0x1801, 1, &entry(0x2000_0290))),
        SdoAbortCode::VALUE_RANGE
    );
    write(&mut node, 0x1801, 1, &entry(0xC000_0291)).unwrap();
    write(&mut node, 0x1801, 1, &entry(0x4000_0291)).unwrap();
    assert_eq!(read_u32(&node, 0x1801, 1), 0x4000_0291);
    // operational: PDO parameters are locked, the rest is not
    nmt(&mut node, 0x01, 0);
    assert_eq!(
        e(write(&mut node, 0x1800, 2, &[1])),
        SdoAbortCode::CANNOT_STORE_DEVICE_STATE
    );
    assert_eq!(
        e(write(&mut node, 0x1A00, 0, &[0])),
        SdoAbortCode::CANNOT_STORE_DEVICE_STATE
    );
    write(&mut node, 0x1017, 0, &50u16.to_le_bytes()).unwrap();
    write(&mut node, 0x6411, 1, &20000i16.to_le_bytes()).unwrap();
}

#[test]
fn sync_types_send_every_nth_sync_with_the_sampled_inputs() {
    let (mut node, _) = booted(&[]);
    remap_tpdo1(&mut node, 2);
    // no PDOs in pre-operational
    assert!(frames(&node.on_frame(&frame(0x080, &[]), 0)).is_empty());
    nmt(&mut node, 0x01, 0);
    let first = frames(&node.on_frame(&frame(0x080, &[]), MS));
    assert!(first.is_empty(), "type 2: not at the first SYNC: {first:?}");
    let second = frames(&node.on_frame(&frame(0x080, &[7]), 2 * MS));
    assert_eq!(second.len(), 1);
    let (id, data) = &second[0];
    assert_eq!(*id, 0x190);
    assert_eq!(data.len(), 8);
    let raw = |i: usize| i16::from_le_bytes([data[2 * i], data[2 * i + 1]]);
    let config = PlantConfig::default();
    let scaling = Cia401Config::default();
    let position = scaling.position_m(raw(0), config.cylinder.stroke_m);
    assert!(
        (position - config.initial.position_m).abs() < 1e-3,
        "{position}"
    );
    let supply = scaling.pressure_pa(raw(3));
    assert!(
        (supply - config.cylinder.supply_pressure_pa).abs() < 100.0,
        "{supply}"
    );
    // a DLC 2 frame on 0x080 is no SYNC
    assert!(frames(&node.on_frame(&frame(0x080, &[1, 2]), 3 * MS)).is_empty());
    assert_eq!(node.summary().syncs_invalid, 1);
    // type 0: on change only
    nmt(&mut node, 0x80, 4 * MS);
    write(&mut node, 0x1800, 2, &[0]).unwrap();
    nmt(&mut node, 0x01, 4 * MS);
    assert_eq!(frames(&node.on_frame(&frame(0x080, &[]), 5 * MS)).len(), 1);
    assert!(frames(&node.on_frame(&frame(0x080, &[]), 6 * MS)).is_empty());
}

#[test]
fn event_timer_tpdo_goes_out_every_10_ms_in_operational() {
    let (mut node, _) = booted(&[]);
    assert!(frames(&node.on_tick(20 * MS)).is_empty());
    nmt(&mut node, 0x01, 20 * MS);
    assert_eq!(node.next_wakeup_ns(), 30 * MS);
    assert!(frames(&node.on_tick(29 * MS)).is_empty());
    let sent = frames(&node.on_tick(30 * MS));
    assert_eq!(sent.len(), 1);
    assert_eq!(sent[0].0, 0x290);
    assert_eq!(sent[0].1.len(), 8);
    // missed intervals are skipped, not burst
    assert_eq!(frames(&node.on_tick(75 * MS)).len(), 1);
    assert_eq!(node.next_wakeup_ns(), 80 * MS);
}

#[test]
fn rpdo_types_apply_on_reception_or_at_the_next_sync() {
    let (mut node, _) = booted(&[]);
    // ignored before operational
    node.on_frame(&frame(0x310, &24000i16.to_le_bytes()), 0);
    assert_eq!(node.od().output, 16384);
    nmt(&mut node, 0x01, 0);
    node.on_frame(&frame(0x310, &24000i16.to_le_bytes()), MS);
    assert_eq!(node.od().output, 24000);
    let u = node.valve_opening();
    assert!((u - (24000.0 - 16384.0) / 16383.0).abs() < 1e-12, "{u}");
    // synchronous RPDO: at the next SYNC
    nmt(&mut node, 0x80, 2 * MS);
    write(&mut node, 0x1401, 2, &[1]).unwrap();
    nmt(&mut node, 0x01, 2 * MS);
    // leaving operational drove the error value (the closed centre)
    assert_eq!(node.od().output, 16384);
    node.on_frame(&frame(0x310, &1000i16.to_le_bytes()), 3 * MS);
    assert_eq!(node.od().output, 16384);
    node.on_frame(&frame(0x080, &[]), 4 * MS);
    assert_eq!(node.od().output, 1000);
    assert_eq!(node.valve_opening(), -(15384.0 / 16383.0));
}

#[test]
fn short_rpdo_is_refused_with_emcy_8210_and_cleared_by_a_good_one() {
    let (mut node, _) = booted(&[]);
    nmt(&mut node, 0x01, 0);
    let short = frames(&node.on_frame(&frame(0x310, &[0x10]), MS));
    assert_eq!(short.len(), 1);
    assert_eq!(short[0].0, 0x090);
    assert_eq!(&short[0].1[..3], &[0x10, 0x82, 0x11]);
    assert_eq!(node.od().output, 16384);
    assert_eq!(read_u32(&node, 0x1001, 0), 0x11);
    // once per run
    assert!(frames(&node.on_frame(&frame(0x310, &[0x10]), MS)).is_empty());
    let good = frames(&node.on_frame(&frame(0x310, &20000i16.to_le_bytes()), 2 * MS));
    assert_eq!(good, vec![(0x090, vec![0, 0, 0, 0, 0, 0, 0, 0])]);
    assert_eq!(node.od().output, 20000);
    assert_eq!(read_u32(&node, 0x1001, 0), 0);
}

/// A node with the consumer on node 1, 50 ms, operational, output 24000, and one heartbeat
/// of node 1 at 0.
fn consuming(faults: &[&str], behaviour: u8) -> Cia401Node {
    let (mut node, _) = booted(faults);
    write(&mut node, 0x1016, 1, &((1u32 << 16) | 50).to_le_bytes()).unwrap();
    write(&mut node, 0x1029, 1, &[behaviour]).unwrap();
    node.follow_heartbeat_objects(0);
    nmt(&mut node, 0x01, 0);
    node.on_frame(&frame(0x701, &[0x05]), 0);
    node.on_frame(&frame(0x310, &24000i16.to_le_bytes()), MS);
    node
}

#[test]
fn consumer_timeout_sends_emcy_8130_drives_the_error_value_and_goes_pre_operational() {
    let mut node = consuming(&[], 0);
    assert_eq!(node.next_wakeup_ns().min(50 * MS), 10 * MS);
    node.on_frame(&frame(0x701, &[0x05]), 30 * MS);
    assert!(frames(&node.on_tick(79 * MS)).iter().all(|f| f.0 != 0x090));
    assert_eq!(node.od().output, 24000);
    let fired = frames(&node.on_tick(80 * MS));
    let emcy: Vec<_> = fired.iter().filter(|f| f.0 == 0x090).collect();
    assert_eq!(emcy.len(), 1, "{fired:?}");
    assert_eq!(&emcy[0].1[..4], &[0x30, 0x81, 0x11, 0x01]);
    assert_eq!(node.od().output, 16384);
    assert_eq!(node.valve_opening(), 0.0);
    assert_eq!(node.nmt_state(), NmtState::PreOperational);
    assert_eq!(read_u32(&node, 0x1001, 0), 0x11);
    // fires once
    assert!(frames(&node.on_tick(200 * MS)).iter().all(|f| f.0 != 0x090));
    // NMT start clears the error (EMCY 0x0000) and re-arms the consumer
    let start = frames(&nmt(&mut node, 0x01, 300 * MS));
    assert_eq!(start, vec![(0x090, vec![0; 8])]);
    assert_eq!(read_u32(&node, 0x1001, 0), 0);
    assert!(frames(&node.on_tick(400 * MS)).iter().all(|f| f.0 != 0x090));
    assert_eq!(
        node.consumer.deadline_ns(),
        None,
        "re-armed: waits for a first heartbeat"
    );
    assert_eq!(node.summary().heartbeat_consumer_timeouts, 1);
}

#[test]
fn consumer_error_behaviour_and_mode_variants() {
    let mut node = consuming(&[], 1);
    node.on_tick(60 * MS);
    assert_eq!(node.nmt_state(), NmtState::Operational);
    assert_eq!(node.od().output, 16384);
    let mut node = consuming(&[], 2);
    node.on_tick(60 * MS);
    assert_eq!(node.nmt_state(), NmtState::Stopped);
    // error mode 0: the output keeps its value
    let (mut node, _) = booted(&[]);
    write(&mut node, 0x6443, 1, &[0]).unwrap();
    write(&mut node, 0x1016, 1, &((1u32 << 16) | 50).to_le_bytes()).unwrap();
    node.follow_heartbeat_objects(0);
    nmt(&mut node, 0x01, 0);
    node.on_frame(&frame(0x701, &[0x05]), 0);
    node.on_frame(&frame(0x310, &24000i16.to_le_bytes()), MS);
    node.on_tick(60 * MS);
    assert_eq!(node.od().output, 24000);
    // never seen: never fires
    let (mut node, _) = booted(&[]);
    write(&mut node, 0x1016, 1, &((1u32 << 16) | 50).to_le_bytes()).unwrap();
    node.follow_heartbeat_objects(0);
    nmt(&mut node, 0x01, 0);
    assert!(frames(&node.on_tick(500 * MS)).iter().all(|f| f.0 != 0x090));
    // ignore-consumer: the timeout does not fire
    let mut node = consuming(&["ignore-consumer"], 0);
    assert!(frames(&node.on_tick(60 * MS)).iter().all(|f| f.0 != 0x090));
    assert_eq!(node.od().output, 24000);
    assert_eq!(node.summary().fault_effects.consumer_timeouts_ignored, 1);
}

#[test]
fn heartbeat_producer_follows_0x1017() {
    let (mut node, _) = booted(&[]);
    assert!(frames(&node.on_tick(99 * MS)).is_empty());
    assert_eq!(frames(&node.on_tick(100 * MS)), vec![(0x710, vec![0x7F])]);
    write(&mut node, 0x1017, 0, &0u16.to_le_bytes()).unwrap();
    node.follow_heartbeat_objects(150 * MS);
    assert!(frames(&node.on_tick(10_000 * MS)).is_empty());
    write(&mut node, 0x1017, 0, &20u16.to_le_bytes()).unwrap();
    node.follow_heartbeat_objects(10_000 * MS);
    nmt(&mut node, 0x02, 10_001 * MS);
    assert_eq!(
        frames(&node.on_tick(10_020 * MS)),
        vec![(0x710, vec![0x04])]
    );
    let (mut node, _) = booted(&["no-heartbeat"]);
    assert!(frames(&node.on_tick(100 * MS)).is_empty());
}

#[test]
fn nmt_resets_restore_the_defaults() {
    let (mut node, _) = booted(&[]);
    remap_tpdo1(&mut node, 1);
    write(&mut node, 0x1017, 0, &500u16.to_le_bytes()).unwrap();
    write(&mut node, 0x6444, 1, &100i32.to_le_bytes()).unwrap();
    nmt(&mut node, 0x01, 0);
    node.on_frame(&frame(0x310, &24000i16.to_le_bytes()), 0);
    // leaving operational: the error value
    nmt(&mut node, 0x80, MS);
    assert_eq!(node.od().output, 100);
    // reset communication: 0x1000..0x1FFF defaults, application objects kept
    let reset = frames(&nmt(&mut node, 0x82, 2 * MS));
    assert_eq!(reset, vec![(0x710, vec![0x00])]);
    assert_eq!(node.nmt_state(), NmtState::PreOperational);
    assert_eq!(read_u32(&node, 0x1017, 0), 100);
    assert_eq!(read_u32(&node, 0x1800, 1), 0x8000_0190);
    assert_eq!(read_u32(&node, 0x1A00, 0), 0);
    assert_eq!(read_u32(&node, 0x6444, 1), 100);
    assert_eq!(node.od().output, 100);
    // reset node: everything
    nmt(&mut node, 0x81, 3 * MS);
    assert_eq!(read_u32(&node, 0x6444, 1), 16384);
    assert_eq!(node.od().output, 16384);
    let fresh = Cia401Od::new(node.settings().node_id);
    assert_eq!(node.od().tpdo, fresh.tpdo);
    assert_eq!(node.od().rpdo, fresh.rpdo);
    // another node's NMT is not for us
    node.on_frame(&frame(0x000, &[0x01, 0x11]), 4 * MS);
    assert_eq!(node.nmt_state(), NmtState::PreOperational);
    node.on_frame(&frame(0x000, &[0x01, 0x00]), 4 * MS);
    assert_eq!(node.nmt_state(), NmtState::Operational);
}

#[test]
fn stopped_answers_no_sdo_and_no_pdo() {
    let (mut node, _) = booted(&[]);
    nmt(&mut node, 0x02, 0);
    let sdo = frames(&node.on_frame(&frame(0x610, &[0x40, 0x00, 0x10, 0, 0, 0, 0, 0]), MS));
    assert!(sdo.is_empty());
    assert_eq!(node.summary().sdo_ignored_stopped, 1);
    assert!(frames(&node.on_frame(&frame(0x080, &[]), MS)).is_empty());
    assert!(frames(&node.on_tick(50 * MS)).is_empty());
}

#[test]
fn output_moves_the_plant_the_right_way() {
    let (mut node, _) = booted(&[]);
    nmt(&mut node, 0x01, 0);
    node.on_frame(&frame(0x080, &[]), 0);
    let y0 = node.plant_state().position_m;
    node.on_frame(&frame(0x310, &24000i16.to_le_bytes()), 0);
    let mut rows = 0;
    for k in 1..=300u64 {
        if node
            .on_frame(&frame(0x080, &[]), k * MS)
            .trace_row
            .is_some()
        {
            rows += 1;
        }
    }
    assert_eq!(rows, 300);
    let y1 = node.plant_state().position_m;
    assert!(
        y1 > y0 + 1e-3,
        "raw 24000 (u > 0) moves the piston out: {y0} -> {y1}"
    );
    let row = node.finish().unwrap();
    assert!(row.command > 0.4);
}

#[test]
fn frame_faults_drop_delay_silence() {
    let tpdo_count = |node: &mut Cia401Node, from: u64| {
        (0..10u64)
            .map(|k| {
                frames(&node.on_tick(from + (k + 1) * 10 * MS))
                    .iter()
                    .filter(|f| f.0 == 0x290)
                    .count()
            })
            .sum::<usize>()
    };
    let (mut node, _) = booted(&["drop-tpdo:1"]);
    nmt(&mut node, 0x01, 0);
    assert_eq!(tpdo_count(&mut node, 0), 0);
    assert_eq!(node.summary().fault_effects.tpdo_dropped, 10);
    let (mut node, _) = booted(&["silent"]);
    // faults due at 0 switch on after the boot-up message (as in the pneuma profile)
    assert_eq!(node.summary().frames_emitted, 1);
    nmt(&mut node, 0x01, 0);
    assert_eq!(tpdo_count(&mut node, 0), 0);
    let (mut node, _) = booted(&["delay-tpdo:3ms"]);
    nmt(&mut node, 0x01, 0);
    assert!(frames(&node.on_tick(10 * MS)).is_empty());
    assert_eq!(node.next_wakeup_ns(), 13 * MS);
    assert_eq!(frames(&node.on_tick(13 * MS))[0].0, 0x290);
    // the fault control frame: drop-tpdo off
    let (mut node, _) = booted(&["drop-tpdo:1"]);
    nmt(&mut node, 0x01, 0);
    node.on_frame(&frame(0x690, &[0x00, 1, 0, 0, 0, 0, 0, 0]), 0);
    assert_eq!(tpdo_count(&mut node, 0), 10);
    // pneuma-only faults by control frame are refused
    node.on_frame(&frame(0x690, &[0x01, 4, 0, 0, 0, 0, 0, 0]), 0);
    assert_eq!(node.summary().fault_controls_invalid, 1);
}

#[test]
fn sensor_faults_reach_the_inputs() {
    let (mut node, _) = booted(&["dropout-sensor:p1", "offset-sensor:supply:1e6"]);
    node.on_frame(&frame(0x080, &[]), 0);
    assert_eq!(node.od().inputs[1], 0);
    assert_eq!(node.od().inputs[3], 32767);
}

#[test]
fn deterministic_for_a_seed() {
    let run = |seed: u64| {
        let settings = NodeSettings {
            seed,
            ..NodeSettings::default()
        };
        let mut node = node_with(settings, &["drop-tpdo:0.5"]);
        node.boot(0);
        nmt(&mut node, 0x01, 0);
        let mut seen = Vec::new();
        for k in 1..=50u64 {
            seen.extend(frames(&node.on_tick(k * 10 * MS)));
        }
        seen
    };
    assert_eq!(run(7), run(7));
    assert_ne!(run(7), run(8));
}

#[test]
fn start_operational_and_realtime_clock() {
    let settings = NodeSettings {
        start_operational: true,
        clock: ClockMode::Realtime,
        ..NodeSettings::default()
    };
    let mut node = node_with(settings, &[]);
    node.boot(0);
    assert_eq!(node.nmt_state(), NmtState::Operational);
    node.on_frame(&frame(0x310, &30000i16.to_le_bytes()), 0);
    let y0 = node.plant_state().position_m;
    node.advance_wall_clock(200 * MS);
    assert!(node.plant_state().position_m > y0);
    assert_eq!(node.node_time_ns(), 200 * MS);
}
