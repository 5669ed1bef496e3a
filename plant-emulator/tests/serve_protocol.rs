//! `pneuma-plant serve` on the bus, against a test-side master written against io-drivers:
//! boot-up and heartbeat, NMT, SYNC -> TPDO1/TPDO2 (counter, CRC, values = the plant state
//! within one count), RPDO applied, RPDO deadline -> safe command + EMCY and the new enable
//! edge, corrupted RPDOs counted and never applied.
//!
//! Each scenario runs over cannelloni UDP on loopback (`udp_*`) and on vcan (`vcan_*`, the vcan
//! suite; skipped loudly without `PNEUMA_VCAN_IFACE`).

mod serve_common;

use std::time::Duration;

use io_drivers::protocol::{
    MessageKind, NmtCommand, NmtState, Rpdo1, EMCY_NO_ERROR, EMCY_PDO_LENGTH, EMCY_RPDO_TIMEOUT,
    STATUS_ENABLED, STATUS_SAFE_STATE,
};
use io_drivers::{CanFrame, NodeId};
use serve_common::*;

// ---- scenarios ------------------------------------------------------------------------------

fn boot_heartbeat_and_nmt(transport: Transport) {
    let node = NodeId::new(0x21).unwrap();
    let node_process = NodeProcess::start(&transport.node_bus, &["--node-id", "0x21"]);
    let mut master = Master::new(transport.master, node);
    let hb = master.heartbeat_id();
    let start = std::time::Instant::now();
    // the node's start-up (exec, mlockall) takes up to a second or so in the vcan suite's
    // software-emulated VM: wait for its first frame, then watch 1.1 s of heartbeats
    let boot_up = master
        .wait_for(Duration::from_secs(10), |f| f.id() == hb)
        .expect("no heartbeat within 10 s");
    // the master's socket was open before the node started: the boot-up message comes first
    assert_eq!(boot_up.frame.data(), [0x00], "boot-up message first");
    let frames = master.collect(Duration::from_millis(1100));
    let heartbeats: Vec<&Received> = frames.iter().filter(|r| r.frame.id() == hb).collect();
    assert!(
        heartbeats
            .iter()
            .all(|r| r.frame.data() == [NmtState::PreOperational.to_byte()]),
        "pre-operational after boot"
    );
    let mut intervals_ms: Vec<f64> = heartbeats
        .windows(2)
        .map(|w| (w[1].at - w[0].at).as_secs_f64() * 1e3)
        .collect();
    intervals_ms.sort_by(f64::total_cmp);
    assert!(
        intervals_ms.len() >= 4,
        "{} heartbeats in the 1.1 s after the boot-up message",
        heartbeats.len()
    );
    let median = intervals_ms[intervals_ms.len() / 2];
    eprintln!(
        "heartbeat intervals (ms, sorted): {intervals_ms:?}; median {median:.1} ms; boot-up after {:?}",
        boot_up.at - start
    );
    assert!(
        (70.0..=150.0).contains(&median),
        "median heartbeat interval {median} ms, expected 100"
    );

    // pre-operational: SYNC is not answered
    let answer = master.sync_cycle(Duration::from_millis(150));
    assert!(answer.tpdo1_frames.is_empty() && answer.tpdo2_frames.is_empty());

    let state_after = |master: &mut Master, command: NmtCommand, state: u8| {
        master.nmt(command);
        master
            .wait_for(Duration::from_secs(3), |f| {
                f.id() == hb && f.data() == [state]
            })
            .unwrap_or_else(|| panic!("no heartbeat {state:#04x} after {command:?}"));
    };
    state_after(&mut master, NmtCommand::Start, 0x05);
    let answer = master.sync_cycle(Duration::from_secs(2));
    assert!(
        answer.tpdo1.is_some() && answer.tpdo2.is_some(),
        "operational answers"
    );
    state_after(&mut master, NmtCommand::Stop, 0x04);
    let answer = master.sync_cycle(Duration::from_millis(150));
    assert!(answer.tpdo1_frames.is_empty(), "stopped: no PDOs");
    state_after(&mut master, NmtCommand::EnterPreOperational, 0x7F);
    // reset node: boot-up message again, then pre-operational
    master.nmt(NmtCommand::ResetNode);
    master
        .wait_for(Duration::from_secs(3), |f| {
            f.id() == hb && f.data() == [0x00]
        })
        .expect("boot-up after reset node");
    master
        .wait_for(Duration::from_secs(3), |f| {
            f.id() == hb && f.data() == [0x7F]
        })
        .expect("pre-operational after reset node");
    // an NMT for all nodes (node 0) starts it too; one for another node does not
    master
        .bus
        .send(
            &io_drivers::protocol::Nmt {
                command: NmtCommand::Start,
                target_node: 0x22,
            }
            .encode(),
        )
        .unwrap();
    let answer = master.sync_cycle(Duration::from_millis(150));
    assert!(answer.tpdo1_frames.is_empty(), "NMT for node 0x22 ignored");
    master
        .bus
        .send(
            &io_drivers::protocol::Nmt {
                command: NmtCommand::Start,
                target_node: 0,
            }
            .encode(),
        )
        .unwrap();
    master
        .wait_for(Duration::from_secs(3), |f| {
            f.id() == hb && f.data() == [0x05]
        })
        .expect("operational after NMT start to all");
    let (summary, _) = node_process.stop();
    assert_eq!(num(&summary, "/node_id"), 33.0);
    assert_eq!(summary["nmt_state"], "operational");
    assert!(num(&summary, "/nmt_commands") >= 5.0);
}

fn sync_answers_and_rpdo_applied(transport: Transport) {
    let node_process = NodeProcess::start(&transport.node_bus, &[]);
    let mut master = Master::new(transport.master, NodeId::default());
    master.start_node();
    master.counter = 230; // the counter wraps 240 -> 1 within the run
    let command = Rpdo1 {
        valve_raw: 13107, // u = 0.4
        enable: true,
        counter: 1,
    }
    .valve_command();
    let cycles = 300;
    let mut answers = Vec::new();
    for j in 0..cycles {
        let enable = j >= 10;
        let answer = master.cycle(if enable { command } else { 0.0 }, enable);
        answers.push(answer);
    }
    let (summary, trace) = node_process.stop();
    assert_eq!(trace.len(), cycles, "one trace row per SYNC");
    let mut wrapped = false;
    for (j, (answer, row)) in answers.iter().zip(&trace).enumerate() {
        assert!(
            answer.failures.is_empty(),
            "cycle {j}: {:?}",
            answer.failures
        );
        let t1 = answer
            .tpdo1
            .unwrap_or_else(|| panic!("cycle {j}: no TPDO1"));
        let t2 = answer
            .tpdo2
            .unwrap_or_else(|| panic!("cycle {j}: no TPDO2"));
        assert_eq!(t1.counter, answer.counter);
        assert_eq!(t2.counter, answer.counter);
        wrapped |= answer.counter == 1;
        // decoded values = the plant state at the SYNC within one quantization step
        let (y, p1, p2) = (row[2], row[4], row[5]);
        assert!(
            (position_m(&t1) - y).abs() <= 1.0 / 65535.0,
            "cycle {j}: position"
        );
        assert!(
            (pressure_pa(t1.p1_raw) - p1).abs() <= 1e6 / 65535.0,
            "cycle {j}: p1"
        );
        assert!(
            (pressure_pa(t1.p2_raw) - p2).abs() <= 1e6 / 65535.0,
            "cycle {j}: p2"
        );
        assert!((pressure_pa(t2.supply_raw) - 7.0e5).abs() <= 1e6 / 65535.0);
        assert_eq!(t2.temperature_raw, 2000, "293.15 K at 0.01 K per count");
        // sync-stepped: SYNC j samples t = j T
        assert!((row[0] - j as f64 * 1e-3).abs() < 1e-9);
        // the RPDO answering SYNC j is applied over the next period (trace u)
        let expected_u = if j >= 10 { command } else { 0.0 };
        assert_eq!(row[1], expected_u, "cycle {j}: applied command");
        // TPDO2 status: enabled from the SYNC after the first enabled RPDO
        assert_eq!(
            t2.status & STATUS_ENABLED != 0,
            j >= 11,
            "cycle {j}: status"
        );
    }
    assert!(wrapped, "the counter wrapped from 240 to 1");
    // the command filled chamber 1: the piston moved towards L
    let moved = trace[cycles - 1][2] - trace[10][2];
    assert!(moved > 0.005, "piston moved {moved} m under u = 0.4");
    assert_eq!(num(&summary, "/syncs"), cycles as f64);
    assert_eq!(num(&summary, "/tpdo_sent"), 2.0 * cycles as f64);
    assert_eq!(num(&summary, "/rpdo_valid"), cycles as f64);
    assert_eq!(num(&summary, "/rpdo_applied"), (cycles - 10) as f64);
    assert_eq!(num(&summary, "/enable_edges"), 1.0);
    assert_eq!(num(&summary, "/safe_state_events"), 0.0);
    assert!(num(&summary, "/frames_out") >= 2.0 * cycles as f64);
    assert!(num(&summary, "/frames_in") >= 2.0 * cycles as f64);
}

fn rpdo_deadline_safe_state(transport: Transport) {
    let node_process = NodeProcess::start(&transport.node_bus, &[]);
    let mut master = Master::new(transport.master, NodeId::default());
    master.start_node();
    let u = Rpdo1 {
        valve_raw: 9830,
        enable: true,
        counter: 1,
    }
    .valve_command(); // about 0.3
    for _ in 0..20 {
        let answer = master.cycle(u, true);
        assert!(answer.emcy.is_empty());
    }
    // RPDOs stop: 3 cycles missing are tolerated, the 4th SYNC finds the deadline passed
    let mut emcy_at = None;
    let mut answers = Vec::new();
    for k in 0..6 {
        let answer = master.sync_cycle(Duration::from_secs(2));
        if answer.emcy.contains(&EMCY_RPDO_TIMEOUT) && emcy_at.is_none() {
            emcy_at = Some(k);
        }
        answers.push(answer);
    }
    assert_eq!(
        emcy_at,
        Some(3),
        "EMCY 0x8250 at the 4th SYNC without RPDO (sync-stepped)"
    );
    for (k, answer) in answers.iter().enumerate() {
        let status = answer.tpdo2.expect("TPDO2").status;
        assert_eq!(
            status & STATUS_SAFE_STATE != 0,
            k >= 3,
            "SYNC {k}: safe bit"
        );
        assert_eq!(status & STATUS_ENABLED != 0, k < 3, "SYNC {k}: enabled bit");
    }
    // enable stays set: the latch ignores it
    for _ in 0..5 {
        let answer = master.cycle(u, true);
        assert!(answer.tpdo2.unwrap().status & STATUS_SAFE_STATE != 0);
    }
    // a new enable edge: enable clear releases the latch (EMCY 0x0000), then enable set
    master.cycle(0.0, false);
    let answer = master.cycle(u, true);
    assert!(
        answer.emcy.contains(&EMCY_NO_ERROR),
        "error reset EMCY after the latch released: {:?}",
        answer.emcy
    );
    assert_eq!(answer.tpdo2.unwrap().status & STATUS_SAFE_STATE, 0);
    let answer = master.cycle(u, true);
    assert!(answer.tpdo2.unwrap().status & STATUS_ENABLED != 0);
    let (summary, trace) = node_process.stop();
    // trace u: 20 + 3 held periods at u, then 0 through the latch, u again after the edge
    let commands: Vec<f64> = trace.iter().map(|row| row[1]).collect();
    assert!(
        commands[..23].iter().all(|&c| c == u),
        "{:?}",
        &commands[..24]
    );
    assert!(
        commands[23..32].iter().all(|&c| c == 0.0),
        "{:?}",
        &commands[20..34]
    );
    assert_eq!(commands[32], u);
    assert_eq!(num(&summary, "/safe_state_events"), 1.0);
    assert_eq!(num(&summary, "/enable_edges"), 2.0);
}

fn corrupted_rpdos_never_reach_the_valve(transport: Transport) {
    let node_process = NodeProcess::start(&transport.node_bus, &[]);
    let mut master = Master::new(transport.master, NodeId::default());
    master.start_node();
    let node = master.node;
    let rpdo_id = MessageKind::Rpdo1.cob_id(node);
    let mut bad_frames = 0;
    let mut emcy = Vec::new();
    for j in 0..40u32 {
        let answer = master.sync_cycle(Duration::from_secs(2));
        assert!(answer.tpdo1.is_some());
        emcy.extend(answer.emcy.iter().copied());
        // a valid RPDO holding the valve closed, then a bad one asking for full opening
        master.send_rpdo(0.0, true);
        let full = Rpdo1 {
            valve_raw: 32767,
            enable: true,
            counter: master.counter,
        }
        .encode(node);
        let mut data = [0u8; 6];
        data.copy_from_slice(full.data());
        let bad = match j % 4 {
            0 => {
                data[5] ^= 0x01; // wrong CRC
                CanFrame::new_standard(rpdo_id, &data).unwrap()
            }
            1 => {
                // stale counter with a valid CRC
                let stale = if master.counter > 1 {
                    master.counter - 1
                } else {
                    240
                };
                Rpdo1 {
                    valve_raw: 32767,
                    enable: true,
                    counter: stale,
                }
                .encode(node)
            }
            2 => CanFrame::new_standard(rpdo_id, &data[..5]).unwrap(), // wrong length
            _ => full, // the valid RPDO's counter again: repeated
        };
        master.bus.send(&bad).unwrap();
        bad_frames += 1;
    }
    // EMCY 0x8210 for every rejected RPDO (once per run of bad frames; a valid RPDO between
    // them re-arms it, so each of the 40 here is reported)
    let rejected_emcys = emcy.iter().filter(|c| **c == EMCY_PDO_LENGTH).count();
    assert!(rejected_emcys >= 36, "{emcy:?}");
    // only bad RPDOs now: the deadline still passes
    for _ in 0..6 {
        let answer = master.sync_cycle(Duration::from_secs(2));
        emcy.extend(answer.emcy.iter().copied());
        let full = Rpdo1 {
            valve_raw: 32767,
            enable: true,
            counter: master.counter,
        }
        .encode(node);
        let mut data = [0u8; 6];
        data.copy_from_slice(full.data());
        data[5] ^= 0x80;
        master
            .bus
            .send(&CanFrame::new_standard(rpdo_id, &data).unwrap())
            .unwrap();
        bad_frames += 1;
    }
    let (summary, trace) = node_process.stop();
    assert!(emcy.contains(&EMCY_RPDO_TIMEOUT), "{emcy:?}");
    assert!(
        trace.iter().all(|row| row[1] == 0.0),
        "a corrupted RPDO reached the valve"
    );
    let rejected = |key: &str| num(&summary, &format!("/rpdo_rejected/{key}"));
    assert_eq!(rejected("wrong_crc"), 10.0 + 6.0);
    assert_eq!(rejected("stale_counter"), 10.0);
    assert_eq!(rejected("wrong_length"), 10.0);
    assert_eq!(rejected("repeated_counter"), 10.0);
    let total: f64 = [
        "wrong_crc",
        "stale_counter",
        "wrong_length",
        "repeated_counter",
    ]
    .iter()
    .map(|k| rejected(k))
    .sum();
    assert_eq!(total, f64::from(bad_frames));
    assert_eq!(num(&summary, "/rpdo_valid"), 40.0);
    // 0x8250 once, 0x8210 for each of the 40 runs of one bad RPDO (the last run of 6 follows
    // a bad one: already reported)
    assert_eq!(num(&summary, "/emcy_sent"), 1.0 + 40.0);
}

// ---- the tests ------------------------------------------------------------------------------

#[test]
fn udp_boot_heartbeat_and_nmt() {
    boot_heartbeat_and_nmt(udp());
}

#[test]
fn udp_sync_answers_and_rpdo_applied() {
    sync_answers_and_rpdo_applied(udp());
}

#[test]
fn udp_rpdo_deadline_safe_state() {
    rpdo_deadline_safe_state(udp());
}

#[test]
fn udp_corrupted_rpdos_never_reach_the_valve() {
    corrupted_rpdos_never_reach_the_valve(udp());
}

#[test]
fn vcan_boot_heartbeat_and_nmt() {
    if let Some(t) = vcan("vcan_boot_heartbeat_and_nmt") {
        boot_heartbeat_and_nmt(t);
    }
}

#[test]
fn vcan_sync_answers_and_rpdo_applied() {
    if let Some(t) = vcan("vcan_sync_answers_and_rpdo_applied") {
        sync_answers_and_rpdo_applied(t);
    }
}

#[test]
fn vcan_rpdo_deadline_safe_state() {
    if let Some(t) = vcan("vcan_rpdo_deadline_safe_state") {
        rpdo_deadline_safe_state(t);
    }
}

#[test]
fn vcan_corrupted_rpdos_never_reach_the_valve() {
    if let Some(t) = vcan("vcan_corrupted_rpdos_never_reach_the_valve") {
        corrupted_rpdos_never_reach_the_valve(t);
    }
}
