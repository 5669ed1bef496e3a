//! `pneuma-can sdo read|write` and `dump --profile cia401` as a user runs them: the binary
//! as a child process talking over cannelloni UDP on loopback to an SDO server on a thread
//! of this test.

mod common;

use std::process::{Command, Output, Stdio};
use std::time::Duration;

use common::dictionary::{Dictionary, ServedNode};
use io_drivers::canopen::sdo::SdoRequest;
use io_drivers::{open_bus, Bus, BusAddress, CanFrame, NodeId};

const PNEUMA_CAN: &str = env!("CARGO_BIN_EXE_pneuma-can");

/// A node 0x21 serving `od` on one end of a cannelloni UDP pair; the other end's address.
fn served(od: Dictionary) -> (String, ServedNode) {
    let (tool, node) = testkit::ports::cannelloni_udp_pair();
    let address: BusAddress = node.parse().unwrap();
    let bus = open_bus(&address).unwrap();
    (tool, ServedNode::start(bus, NodeId::new(0x21).unwrap(), od))
}

fn sdo(bus: &str, args: &[&str]) -> Output {
    Command::new(PNEUMA_CAN)
        .args(["--node", "0x21", "sdo"])
        .args(args.iter().take(1))
        .args(["--bus", bus])
        .args(args.iter().skip(1))
        .output()
        .expect("pneuma-can runs")
}

fn text(bytes: &[u8]) -> String {
    String::from_utf8_lossy(bytes).into_owned()
}

#[test]
fn sdo_read_prints_bytes_numbers_and_text() {
    let (bus, server) = served(Dictionary::sample());
    let output = sdo(&bus, &["read", "0x1000:0"]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert_eq!(
        text(&output.stdout),
        "0x1000:0 4 bytes: 91 01 0C 00 u32=786833 i32=786833\n"
    );
    let output = sdo(&bus, &["read", "1008:0"]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert!(
        text(&output.stdout).ends_with(" text=\"pneuma emulated CiA 401 node\"\n"),
        "{}",
        text(&output.stdout)
    );
    server.stop();
}

#[test]
fn sdo_write_sets_integers_and_strings() {
    let (bus, server) = served(Dictionary::sample());
    // without --size: the object's present length (2 bytes)
    let output = sdo(&bus, &["write", "0x1017:0", "1000"]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    assert_eq!(
        text(&output.stdout),
        "0x1017:0 written: 2 bytes: E8 03 u32=1000 i32=1000\n"
    );
    let output = sdo(&bus, &["write", "0x1001:0", "0xFF", "--size", "1"]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let output = sdo(&bus, &["write", "0x1008:0", "--string", "valve block 7"]);
    assert!(output.status.success(), "{}", text(&output.stderr));
    let od = server.stop();
    assert_eq!(od.objects[&(0x1017, 0)], [0xE8, 0x03]);
    assert_eq!(od.objects[&(0x1001, 0)], [0xFF]);
    assert_eq!(od.objects[&(0x1008, 0)], b"valve block 7");
}

#[test]
fn sdo_failures_have_their_exit_code_and_the_abort_text() {
    let (bus, server) = served(Dictionary::sample());
    let output = sdo(&bus, &["read", "0x1234:0"]);
    assert_eq!(output.status.code(), Some(1));
    assert!(
        text(&output.stderr).contains("object does not exist in the object dictionary"),
        "{}",
        text(&output.stderr)
    );
    let output = sdo(&bus, &["write", "0x1000:0", "1", "--size", "4"]);
    assert_eq!(output.status.code(), Some(1));
    assert!(
        text(&output.stderr).contains("attempt to write a read only object"),
        "{}",
        text(&output.stderr)
    );
    let output = sdo(&bus, &["write", "0x1017:0", "70000", "--size", "2"]);
    assert_eq!(output.status.code(), Some(2), "{}", text(&output.stderr));
    let output = sdo(&bus, &["write", "0x1017:0", "--size", "3", "1"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        text(&output.stderr).contains("--size"),
        "{}",
        text(&output.stderr)
    );
    let output = sdo(&bus, &["read", "0x1017"]);
    assert_eq!(output.status.code(), Some(2));
    assert!(
        text(&output.stderr).contains("INDEX:SUB"),
        "{}",
        text(&output.stderr)
    );
    // without --size the present value's length is read first: a write-only object has none
    let output = sdo(&bus, &["write", "0x2000:0", "5"]);
    assert_eq!(output.status.code(), Some(1));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("give --size") && stderr.contains("write only"),
        "{stderr}"
    );
    server.stop();

    // nobody answers: unavailable
    let (bus, _) = testkit::ports::cannelloni_udp_pair();
    let output = sdo(&bus, &["read", "0x1000:0", "--timeout-ms", "100"]);
    assert_eq!(output.status.code(), Some(3));
    assert!(
        text(&output.stderr).contains("no answer from node 33 within 100ms"),
        "{}",
        text(&output.stderr)
    );
}

#[test]
fn dump_refuses_a_mapping_file_it_cannot_use() {
    let (dump_bus, _) = testkit::ports::cannelloni_udp_pair();
    let config = std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("pneuma_can_sdo_daq.toml");
    std::fs::write(&config, "[bus]\nprofile = \"daq\"\n").unwrap();
    let output = Command::new(PNEUMA_CAN)
        .args([
            "dump",
            "--bus",
            &dump_bus,
            "--profile",
            "cia401",
            "--count",
            "1",
            "--mapping",
        ])
        .arg(&config)
        .output()
        .unwrap();
    assert_eq!(output.status.code(), Some(2));
    let stderr = text(&output.stderr);
    assert!(
        stderr.contains("--mapping") && stderr.contains("not \"cia401\""),
        "{stderr}"
    );
}

#[test]
fn dump_decodes_cia401_traffic() {
    let (dump_bus, send_bus) = testkit::ports::cannelloni_udp_pair();
    // the RPDO's mapping from a pneumad config: 0x6411 sub 2 on RPDO 1 of node 0x21
    let config =
        std::path::Path::new(env!("CARGO_TARGET_TMPDIR")).join("pneuma_can_sdo_cia401.toml");
    let config_text = "[bus]\nprofile = \"cia401\"\nnode_id = 0x21\n[cia401]\nvalve_output = 2\n";
    std::fs::write(&config, config_text).unwrap();
    let dump = Command::new(PNEUMA_CAN)
        .args([
            "dump",
            "--bus",
            &dump_bus,
            "--profile",
            "cia401",
            "--count",
            "7",
            "--duration",
            "20",
        ])
        .args(["--tpdo", "0x1A1=0x64010110,0x64010210", "--mapping"])
        .arg(&config)
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .unwrap();
    std::thread::sleep(Duration::from_millis(300));
    let node = NodeId::new(0x21).unwrap();
    let frames = [
        CanFrame::new_standard(0x000, &[0x01, 0x21]).unwrap(),
        CanFrame::new_standard(0x080, &[]).unwrap(),
        CanFrame::new_standard(0x721, &[0x05]).unwrap(),
        SdoRequest::InitiateUpload {
            index: 0x1018,
            sub: 1,
        }
        .encode(node),
        CanFrame::new_standard(0x5A1, &[0x80, 0x18, 0x10, 0x01, 0x00, 0x00, 0x02, 0x06]).unwrap(),
        CanFrame::new_standard(0x1A1, &[0x18, 0xFC, 0xFA, 0x00]).unwrap(),
        CanFrame::new_standard(0x221, &[0x00, 0x40]).unwrap(),
    ];
    let mut sender = open_bus(&send_bus.parse().unwrap()).unwrap();
    for frame in &frames {
        sender.send(frame).unwrap();
    }
    let output = dump.wait_with_output().unwrap();
    let out = text(&output.stdout);
    let lines: Vec<&str> = out.lines().collect();
    let expected = [
        "000#0121  NMT start node 33",
        "080#  SYNC",
        "721#05  HEARTBEAT node 33 operational",
        "621#4018100100000000  SDO request node 33 upload 0x1018:1",
        "5A1#8018100100000206  SDO response node 33 abort 0x1018:1 0x06020000 (object does not exist in the object dictionary)",
        "1A1#18FCFA00  TPDO1 node 33 0x6401:1=-1000 0x6401:2=250",
        "221#0040  RPDO1 node 33 0x6411:2=16384",
    ];
    assert_eq!(lines.len(), expected.len(), "{out}");
    for (line, expected) in lines.iter().zip(expected) {
        assert!(
            line.ends_with(expected),
            "{line:?} does not end with {expected:?}"
        );
    }
}
