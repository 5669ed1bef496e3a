//! Every fault SPEC of `pneuma-plant serve --fault`, observed on the bus by the test-side
//! master, plus switching faults at run time with the fault control frame (as printed by
//! `pneuma-plant fault-frame`). Over cannelloni UDP (`udp_*`) and on vcan (`vcan_*`).

mod serve_common;

use std::process::Command;
use std::time::Duration;

use io_drivers::protocol::{MessageKind, EMCY_SENSOR, STATUS_SENSOR_FAULT};
use io_drivers::{CanFrame, NodeId};
use serve_common::*;

fn started(transport: Transport, args: &[&str]) -> (NodeProcess, Master) {
    let node = NodeProcess::start(&transport.node_bus, args);
    let mut master = Master::new(transport.master, NodeId::default());
    master.start_node();
    (node, master)
}

/// The raw counter byte of a PDO frame.
fn counter_of(frame: &CanFrame) -> u8 {
    frame.data()[frame.len() - 2]
}

fn drop_tpdo(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "drop-tpdo:0.5", "--seed", "3"]);
    let cycles = 200;
    let mut received = 0usize;
    for _ in 0..cycles {
        let answer = master.sync_cycle(Duration::from_millis(5));
        received += answer.tpdo1_frames.len() + answer.tpdo2_frames.len();
    }
    // late frames (slow machine) still count
    let tpdo1 = MessageKind::Tpdo1.cob_id(master.node);
    let tpdo2 = MessageKind::Tpdo2.cob_id(master.node);
    received += master
        .collect(Duration::from_millis(300))
        .iter()
        .filter(|r| r.frame.id() == tpdo1 || r.frame.id() == tpdo2)
        .count();
    let (summary, _) = node.stop();
    let dropped = num(&summary, "/fault_effects/tpdo_dropped") as usize;
    assert_eq!(
        received + dropped,
        2 * cycles,
        "every TPDO either sent or dropped"
    );
    let fraction = dropped as f64 / (2 * cycles) as f64;
    eprintln!("drop-tpdo:0.5 dropped {dropped} of {} TPDOs", 2 * cycles);
    assert!(
        (0.4..=0.6).contains(&fraction),
        "dropped fraction {fraction}"
    );
    assert_eq!(num(&summary, "/faults_injected"), 1.0);
}

fn duplicate_tpdo(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "duplicate-tpdo"]);
    let cycles = 50;
    let mut repeated = 0;
    let mut frames = 0;
    for _ in 0..cycles {
        let answer = master.sync_cycle(Duration::from_millis(100));
        assert!(answer.tpdo1.is_some() && answer.tpdo2.is_some());
        repeated += answer
            .failures
            .iter()
            .filter(|f| **f == "repeated-counter")
            .count();
        frames += answer.tpdo1_frames.len() + answer.tpdo2_frames.len();
    }
    // the copies of the last cycle may still be on their way
    for received in master.collect(Duration::from_millis(200)) {
        if let Err(e) = master.checker.check(&received.frame) {
            repeated += usize::from(e.code() == "repeated-counter");
            frames += 1;
        }
    }
    let (summary, _) = node.stop();
    assert_eq!(frames, 4 * cycles, "each TPDO twice");
    assert_eq!(repeated, 2 * cycles, "every copy is a repeated counter");
    assert_eq!(
        num(&summary, "/fault_effects/tpdo_duplicated"),
        2.0 * cycles as f64
    );
}

fn delay_tpdo(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "delay-tpdo:20ms"]);
    for _ in 0..15 {
        let answer = master.sync_cycle(Duration::from_secs(2));
        assert!(answer.tpdo1.is_some() && answer.tpdo2.is_some());
        let after = answer.first_tpdo_after.unwrap();
        assert!(after >= Duration::from_millis(20), "TPDO after {after:?}");
    }
    let (summary, _) = node.stop();
    assert_eq!(num(&summary, "/fault_effects/tpdo_delayed"), 30.0);
}

fn corrupt_crc_from_start_time(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "corrupt-crc@30ms"]);
    for j in 0..50 {
        let answer = master.sync_cycle(Duration::from_millis(100));
        if j < 30 {
            assert!(
                answer.failures.is_empty(),
                "cycle {j}: {:?}",
                answer.failures
            );
            assert!(answer.tpdo1.is_some());
        } else {
            assert!(
                answer.tpdo1.is_none() && answer.tpdo2.is_none(),
                "cycle {j}"
            );
            assert_eq!(answer.failures, ["wrong-crc", "wrong-crc"], "cycle {j}");
        }
    }
    let (summary, _) = node.stop();
    assert_eq!(num(&summary, "/fault_effects/tpdo_crc_corrupted"), 40.0);
    assert_eq!(summary["fault_activations"][0]["node_time_s"], 0.03);
}

fn freeze_counter(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "freeze-counter@10ms"]);
    let mut frozen_at = None;
    for j in 0..30 {
        let answer = master.sync_cycle(Duration::from_millis(100));
        let counters: Vec<u8> = answer
            .tpdo1_frames
            .iter()
            .chain(&answer.tpdo2_frames)
            .map(counter_of)
            .collect();
        assert_eq!(counters.len(), 2, "cycle {j}");
        if j <= 10 {
            // the fault switches on at SYNC 10 and captures that SYNC's counter
            assert!(answer.failures.is_empty(), "cycle {j}");
            assert!(counters.iter().all(|c| *c == answer.counter));
            if j == 10 {
                frozen_at = Some(answer.counter);
            }
        } else {
            assert!(counters.iter().all(|c| Some(*c) == frozen_at), "cycle {j}");
            assert_eq!(
                answer.failures,
                ["repeated-counter", "repeated-counter"],
                "cycle {j}"
            );
        }
    }
    let (summary, _) = node.stop();
    assert_eq!(num(&summary, "/fault_effects/tpdo_counter_frozen"), 40.0);
}

fn stuck_sensor(transport: Transport) {
    // the valve is stuck open so the piston moves; the position reading is stuck
    let (node, mut master) = started(
        transport,
        &[
            "--fault",
            "stuck-sensor:position",
            "--fault",
            "stuck-valve:0.5",
        ],
    );
    let mut positions = Vec::new();
    for _ in 0..150 {
        let answer = master.cycle(0.0, false);
        positions.push(answer.tpdo1.unwrap().position_raw);
    }
    let (_, trace) = node.stop();
    assert!(
        positions.iter().all(|p| *p == positions[0]),
        "position reading moved"
    );
    let moved = trace[trace.len() - 1][2] - trace[0][2];
    assert!(moved > 1e-3, "the piston moved {moved} m");
}

fn offset_sensor(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "offset-sensor:p1:20000"]);
    let mut answers = Vec::new();
    for _ in 0..20 {
        answers.push(master.cycle(0.0, false));
    }
    let (_, trace) = node.stop();
    for (answer, row) in answers.iter().zip(&trace) {
        let t1 = answer.tpdo1.unwrap();
        let offset = pressure_pa(t1.p1_raw) - row[4];
        assert!(
            (offset - 20000.0).abs() <= 1e6 / 65535.0,
            "p1 offset {offset} Pa"
        );
        assert!(
            (pressure_pa(t1.p2_raw) - row[5]).abs() <= 1e6 / 65535.0,
            "p2 untouched"
        );
    }
}

fn dropout_sensor(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "dropout-sensor:p2@20ms"]);
    let mut emcy = Vec::new();
    for j in 0..40 {
        let answer = master.cycle(0.0, false);
        let (t1, t2) = (answer.tpdo1.unwrap(), answer.tpdo2.unwrap());
        emcy.extend(answer.emcy.iter().map(|code| (j, *code)));
        if j < 20 {
            assert!(
                t1.p2_raw > 0 && t2.status & STATUS_SENSOR_FAULT == 0,
                "cycle {j}"
            );
        } else {
            assert_eq!(t1.p2_raw, 0, "cycle {j}: open wire reads 0");
            assert!(
                t2.status & STATUS_SENSOR_FAULT != 0,
                "cycle {j}: sensor-fault bit"
            );
        }
    }
    emcy.extend(
        master
            .emcy_codes(Duration::from_millis(100))
            .iter()
            .map(|c| (99, *c)),
    );
    node.stop();
    // one EMCY 0x7300 (sent before the TPDOs of SYNC 20)
    assert_eq!(emcy, [(20, EMCY_SENSOR)]);
}

fn silent_after(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "silent-after:50ms"]);
    for j in 0..50 {
        assert!(
            master
                .sync_cycle(Duration::from_millis(100))
                .tpdo1
                .is_some(),
            "cycle {j}"
        );
    }
    for j in 50..55 {
        let answer = master.sync_cycle(Duration::from_millis(100));
        assert!(
            answer.tpdo1_frames.is_empty() && answer.tpdo2_frames.is_empty(),
            "cycle {j}"
        );
    }
    let heard = master.collect(Duration::from_millis(350));
    assert!(heard.is_empty(), "a silent node sent {:?}", heard[0].frame);
    let (summary, _) = node.stop();
    assert!(num(&summary, "/fault_effects/frames_suppressed_silent") >= 10.0 + 2.0);
}

fn no_heartbeat(transport: Transport) {
    // started operational by itself: the master cannot wait for a heartbeat
    let node = NodeProcess::start(
        &transport.node_bus,
        &["--fault", "no-heartbeat", "--start-operational"],
    );
    let mut master = Master::new(transport.master, NodeId::default());
    let first = master.first_answer(Duration::from_secs(10));
    assert!(first.tpdo1.is_some(), "no answer from the node");
    let hb = master.heartbeat_id();
    let heard = master.collect(Duration::from_millis(400));
    assert!(
        heard.iter().all(|r| r.frame.id() != hb),
        "a heartbeat was sent"
    );
    assert!(
        master
            .sync_cycle(Duration::from_millis(100))
            .tpdo1
            .is_some(),
        "TPDOs go on"
    );
    let (summary, _) = node.stop();
    assert!(num(&summary, "/fault_effects/heartbeats_suppressed") >= 3.0);
    // only the boot-up message went out as a heartbeat frame
    assert_eq!(num(&summary, "/heartbeats_sent"), 1.0);
}

fn stuck_valve(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "stuck-valve:0.3"]);
    let mut first = None;
    let mut last = None;
    for _ in 0..200 {
        // the master holds the valve closed and disabled
        let answer = master.cycle(0.0, false);
        let position = answer.tpdo1.unwrap().position_raw;
        first.get_or_insert(position);
        last = Some(position);
    }
    let (summary, trace) = node.stop();
    let moved = (f64::from(last.unwrap()) - f64::from(first.unwrap())) / 65535.0;
    assert!(
        moved > 0.005,
        "TPDO position moved {moved} m with a stuck valve"
    );
    assert!(
        trace.iter().all(|row| row[1] == 0.3),
        "the trace shows the stuck opening"
    );
    assert_eq!(num(&summary, "/valve_opening"), 0.3);
}

fn emcy_fault(transport: Transport) {
    let (node, mut master) = started(transport, &["--fault", "emcy:0x7300@5ms"]);
    let mut seen = Vec::new();
    for j in 0..10 {
        let answer = master.sync_cycle(Duration::from_millis(100));
        seen.extend(answer.emcy.iter().map(|code| (j, *code)));
    }
    node.stop();
    assert_eq!(seen, [(5, 0x7300)]);
}

/// The control frame exactly as `pneuma-plant fault-frame` prints it.
fn fault_frame(args: &[&str]) -> CanFrame {
    let output = Command::new(PNEUMA_PLANT)
        .arg("fault-frame")
        .args(args)
        .output()
        .unwrap();
    assert!(output.status.success(), "{output:?}");
    String::from_utf8(output.stdout)
        .unwrap()
        .trim()
        .parse()
        .unwrap()
}

fn faults_switched_at_run_time(transport: Transport) {
    let wait = transport.answer_wait;
    let (node, mut master) = started(transport, &[]);
    for _ in 0..5 {
        assert!(master.sync_cycle(wait).tpdo1.is_some());
    }
    master.bus.send(&fault_frame(&["drop-tpdo:1"])).unwrap();
    master
        .bus
        .send(&fault_frame(&["offset-sensor:p2:-30000"]))
        .unwrap();
    for j in 0..5 {
        let answer = master.sync_cycle(wait);
        assert!(answer.tpdo1_frames.is_empty(), "cycle {j}: TPDOs dropped");
    }
    master
        .bus
        .send(&fault_frame(&["--off", "drop-tpdo:1"]))
        .unwrap();
    let answer = master.sync_cycle(wait);
    let with_offset = answer.tpdo1.expect("TPDOs again").p2_raw;
    master.bus.send(&fault_frame(&["--clear-all"])).unwrap();
    let answer = master.sync_cycle(wait);
    let healthy = answer.tpdo1.unwrap().p2_raw;
    let offset = pressure_pa(with_offset) - pressure_pa(healthy);
    assert!((offset + 30000.0).abs() < 50.0, "p2 offset {offset} Pa");
    // a silent node still listens to the control frame
    master.bus.send(&fault_frame(&["silent"])).unwrap();
    assert!(master.sync_cycle(wait).tpdo1_frames.is_empty());
    master.bus.send(&fault_frame(&["--off", "silent"])).unwrap();
    assert!(master.sync_cycle(wait).tpdo1.is_some());
    let (summary, _) = node.stop();
    let sources: Vec<&str> = summary["fault_activations"]
        .as_array()
        .unwrap()
        .iter()
        .map(|a| a["source"].as_str().unwrap())
        .collect();
    assert_eq!(sources, ["control-frame"; 3]);
}

macro_rules! over_udp {
    ($($scenario:ident => $udp:ident;)*) => {$(
        #[test]
        fn $udp() {
            $scenario(udp());
        }
    )*};
}

// Every fault over UDP; on vcan (the suite runs in an emulated VM with a shared time budget)
// the run-time switching test, which goes through several faults, stands for them.
over_udp! {
    drop_tpdo => udp_fault_drop_tpdo;
    duplicate_tpdo => udp_fault_duplicate_tpdo;
    delay_tpdo => udp_fault_delay_tpdo;
    corrupt_crc_from_start_time => udp_fault_corrupt_crc_from_start_time;
    freeze_counter => udp_fault_freeze_counter;
    stuck_sensor => udp_fault_stuck_sensor;
    offset_sensor => udp_fault_offset_sensor;
    dropout_sensor => udp_fault_dropout_sensor;
    silent_after => udp_fault_silent_after;
    no_heartbeat => udp_fault_no_heartbeat;
    stuck_valve => udp_fault_stuck_valve;
    emcy_fault => udp_fault_emcy;
    faults_switched_at_run_time => udp_faults_switched_at_run_time;
}

#[test]
fn vcan_faults_switched_at_run_time() {
    if let Some(transport) = vcan("vcan_faults_switched_at_run_time") {
        faults_switched_at_run_time(transport);
    }
}
