//! [`Cia401Daq`] against a scripted module: the answers to what the port sends, each ready
//! after a delay (a late TPDO is one ready after the in-cycle deadline).

use std::collections::VecDeque;
use std::sync::{Arc, Mutex};

use io_drivers::canopen::PdoField;
use io_drivers::scaling::LinearScale;
use io_drivers::{BusCounters, BusState};

use super::*;
use crate::config::BusProfile;

/// The scripted module's answers to one sent frame: (delay, frame) each.
type Script = Box<dyn FnMut(&CanFrame) -> Vec<(Duration, CanFrame)> + Send>;

/// A bus whose peer is a script: frames sent are recorded and answered by `script`; an
/// answer is received once its delay has passed (a deadline before that gives `None`).
struct ScriptBus {
    inbox: VecDeque<(Instant, CanFrame)>,
    sent: Arc<Mutex<Vec<CanFrame>>>,
    script: Arc<Mutex<Script>>,
}

impl Bus for ScriptBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        self.sent.lock().unwrap().push(*frame);
        let now = Instant::now();
        let answers = (self.script.lock().unwrap())(frame);
        self.inbox
            .extend(answers.into_iter().map(|(delay, f)| (now + delay, f)));
        Ok(())
    }
    fn recv_deadline(&mut self, deadline: Instant) -> Result<Option<CanFrame>, BusError> {
        let ready = self.inbox.front().map(|(at, _)| *at);
        match ready {
            Some(at) if at <= deadline.max(Instant::now()) => {
                std::thread::sleep(at.saturating_duration_since(Instant::now()));
                Ok(self.inbox.pop_front().map(|(_, f)| f))
            }
            _ => {
                std::thread::sleep(deadline.saturating_duration_since(Instant::now()));
                Ok(None)
            }
        }
    }
    fn set_filters(&mut self, _filters: &[CanFilter]) -> Result<(), BusError> {
        Ok(())
    }
    fn bus_state(&self) -> BusState {
        BusState::Active
    }
    fn counters(&self) -> BusCounters {
        BusCounters::default()
    }
    fn name(&self) -> &str {
        "script"
    }
}

const NODE: u8 = 0x10;
const TPDO: u32 = 0x180 + NODE as u32;
const RPDO: u32 = 0x200 + NODE as u32;

fn layout() -> Cia401Layout {
    let field = |byte_offset| PdoField {
        byte_offset,
        bits: 16,
    };
    Cia401Layout {
        tpdo_cob_id: TPDO,
        tpdo_len: 8,
        inputs: [field(0), field(2), field(4), field(6)],
        rpdo_cob_id: RPDO,
        rpdo_len: 2,
        valve: field(0),
    }
}

fn config() -> DaemonConfig {
    let mut config = DaemonConfig::default();
    config.bus.profile = BusProfile::Cia401;
    config.loop_.period_us = 2000;
    config.bus.tpdo_deadline_fraction = 0.5; // a 1 ms in-cycle deadline
    config.scaling.position = LinearScale::new([0, 32767], [0.0, 0.5]);
    let pressure = LinearScale::new([0, 32767], [0.0, 1.0e6]);
    config.scaling.p1 = pressure;
    config.scaling.p2 = pressure;
    config.scaling.supply = pressure;
    config.cia401.heartbeat_timeout_ms = Some(200);
    config
}

fn tpdo(raw: [i16; 4]) -> CanFrame {
    let mut data = [0u8; 8];
    for (i, r) in raw.iter().enumerate() {
        data[2 * i..2 * i + 2].copy_from_slice(&r.to_le_bytes());
    }
    CanFrame::new_standard(TPDO, &data).unwrap()
}

fn heartbeat(state: u8) -> CanFrame {
    CanFrame::new_standard(0x700 + u32::from(NODE), &[state]).unwrap()
}

fn emcy(code: u16) -> CanFrame {
    let c = code.to_le_bytes();
    CanFrame::new_standard(0x080 + u32::from(NODE), &[c[0], c[1], 0, 0, 0, 0, 0, 0]).unwrap()
}

/// The frames the port sent.
type Sent = Arc<Mutex<Vec<CanFrame>>>;
/// A port, what it sent, and its module's script (to change it mid-test).
type Port = (Cia401Daq, Sent, Arc<Mutex<Script>>);

/// The port against `script`, with `queued` frames already waiting; the frames it sends.
fn port(config: &DaemonConfig, queued: Vec<CanFrame>, script: Script) -> Port {
    let sent = Arc::new(Mutex::new(Vec::new()));
    let script = Arc::new(Mutex::new(script));
    let now = Instant::now();
    let bus = ScriptBus {
        inbox: queued.into_iter().map(|f| (now, f)).collect(),
        sent: Arc::clone(&sent),
        script: Arc::clone(&script),
    };
    let daq = Cia401Daq::new(Box::new(bus), config, layout()).unwrap();
    (daq, sent, script)
}

/// A module that answers every SYNC with the TPDO `raw` after `delay`.
fn answering(delay: Duration, raw: [i16; 4]) -> Script {
    Box::new(move |frame: &CanFrame| {
        if frame.id() == 0x080 {
            vec![(delay, tpdo(raw))]
        } else {
            Vec::new()
        }
    })
}

fn silent() -> Script {
    Box::new(|_: &CanFrame| Vec::new())
}

#[test]
fn a_tpdo_in_the_sync_window_is_a_fresh_scaled_sample() {
    let (mut daq, sent, _) = port(
        &config(),
        Vec::new(),
        answering(Duration::ZERO, [16384, 3277, 32767, 0]),
    );
    let m = daq.read(0).expect("fresh sample");
    assert!((m.position_m - 0.25).abs() < 1e-4, "{m:?}");
    assert!((m.pressure_1_pa - 1.0e5).abs() < 50.0, "{m:?}");
    assert!((m.pressure_2_pa - 1.0e6).abs() < 1e-6, "{m:?}");
    assert_eq!(m.supply_pressure_pa, 0.0);
    // SYNC with DLC 0 by default
    let sync = sent.lock().unwrap()[0];
    assert_eq!((sync.id(), sync.len()), (0x080, 0));
    assert_eq!(daq.counters().stale_tpdos, 0);
}

#[test]
fn a_late_tpdo_is_missing_in_its_cycle_and_stale_in_the_next() {
    // answered 5 ms after the SYNC: after the 1 ms deadline
    let (mut daq, _, script) = port(
        &config(),
        Vec::new(),
        answering(Duration::from_millis(5), [100, 100, 100, 100]),
    );
    assert_eq!(daq.read(0), Err(SampleFault::Timeout));
    std::thread::sleep(Duration::from_millis(6));
    // the late TPDO is queued before this cycle's SYNC: stale, never this cycle's sample
    *script.lock().unwrap() = silent();
    assert_eq!(daq.read(1), Err(SampleFault::Timeout));
    assert_eq!(daq.counters().stale_tpdos, 1);
    assert_eq!(daq.counters().tpdo_timeouts, 2);
    // on time again: fresh
    *script.lock().unwrap() = answering(Duration::ZERO, [100, 100, 100, 100]);
    assert!(daq.read(2).is_ok());
}

#[test]
fn a_short_tpdo_is_corrupt_and_an_invalid_input_out_of_range() {
    let short: Script = Box::new(|frame: &CanFrame| {
        if frame.id() == 0x080 {
            vec![(
                Duration::ZERO,
                CanFrame::new_standard(TPDO, &[1, 2, 3, 4]).unwrap(),
            )]
        } else {
            Vec::new()
        }
    });
    let (mut daq, _, script) = port(&config(), Vec::new(), short);
    assert_eq!(daq.read(0), Err(SampleFault::Corrupt));
    assert_eq!(daq.counters().e2e_length_errors, 1);
    *script.lock().unwrap() = answering(Duration::ZERO, [100, i16::MIN, 100, 100]);
    assert_eq!(daq.read(1), Err(SampleFault::OutOfRange));
}

#[test]
fn the_module_is_alive_while_its_operational_heartbeat_is_fresh() {
    let (mut daq, _, _) = port(&config(), vec![heartbeat(0x05)], silent());
    let _ = daq.read(0);
    assert!(daq.health().alive, "{:?}", daq.health());
    assert!(!daq.health().heartbeat_lost);
    // no heartbeat for longer than the 200 ms timeout
    std::thread::sleep(Duration::from_millis(250));
    let _ = daq.read(1);
    assert!(!daq.health().alive);
    assert!(daq.health().heartbeat_lost);
    // pre-operational is not alive either
    let (mut daq, _, _) = port(&config(), vec![heartbeat(0x7F)], silent());
    let _ = daq.read(0);
    assert!(!daq.health().alive);
}

#[test]
fn an_emcy_latches_until_the_error_reset() {
    let (mut daq, _, _) = port(&config(), vec![heartbeat(0x05), emcy(0x8130)], silent());
    let _ = daq.read(0);
    let health = daq.health();
    assert_eq!(health.emergency_code, Some(0x8130));
    assert!(health.emergency_active);
    let _ = daq.read(1);
    assert_eq!(daq.health().emergency_code, None);
    assert!(daq.health().emergency_active, "latched");
    let (mut daq, _, _) = port(&config(), vec![emcy(0x8130), emcy(0x0000)], silent());
    let _ = daq.read(0);
    assert!(!daq.health().emergency_active);
    assert_eq!(daq.counters().last_emergency_code, 0);
}

fn rpdo_values(sent: &Mutex<Vec<CanFrame>>) -> Vec<i16> {
    sent.lock()
        .unwrap()
        .iter()
        .filter(|f| f.id() == RPDO)
        .map(|f| {
            assert_eq!(f.len(), 2);
            i16::from_le_bytes([f.data()[0], f.data()[1]])
        })
        .collect()
}

#[test]
fn write_encodes_the_scaled_raw_value_and_safe_is_the_centre() {
    let (mut daq, sent, _) = port(&config(), Vec::new(), silent());
    let on = |command| ValveCommand {
        command,
        enable: true,
    };
    daq.write(0, on(0.5));
    daq.write(1, on(1.0));
    daq.write(2, on(-1.0));
    daq.write(3, on(7.0));
    daq.write(4, on(f64::NAN));
    daq.write(
        5,
        ValveCommand {
            command: 1.0,
            enable: false,
        },
    );
    daq.safe();
    daq.shutdown();
    assert_eq!(
        rpdo_values(&sent),
        [24576, 32767, 1, 32767, 16384, 16384, 16384, 16384]
    );
}

#[test]
fn the_valve_scaling_and_its_clamp_come_from_the_config() {
    let mut config = config();
    config.scaling.valve = ValveScaling {
        centre: 2000,
        half_range: 1000,
        min: 1500,
        max: 2600,
    };
    let (mut daq, sent, _) = port(&config, Vec::new(), silent());
    for u in [0.25, -1.0, 1.0] {
        daq.write(
            0,
            ValveCommand {
                command: u,
                enable: true,
            },
        );
    }
    daq.safe();
    assert_eq!(rpdo_values(&sent), [2250, 1500, 2600, 2000]);
}

fn master_heartbeats(sent: &Mutex<Vec<CanFrame>>) -> usize {
    sent.lock()
        .unwrap()
        .iter()
        .filter(|f| f.id() == 0x701)
        .inspect(|f| assert_eq!(f.data(), [0x05]))
        .count()
}

#[test]
fn the_daemons_heartbeat_goes_out_by_its_interval_and_stops_at_shutdown() {
    let mut config = config();
    config.cia401.master_heartbeat_ms = 20;
    let (mut daq, sent, _) = port(&config, Vec::new(), silent());
    daq.safe();
    daq.safe();
    assert_eq!(master_heartbeats(&sent), 1, "once per interval");
    std::thread::sleep(Duration::from_millis(25));
    daq.safe();
    assert_eq!(master_heartbeats(&sent), 2);
    daq.shutdown();
    std::thread::sleep(Duration::from_millis(25));
    daq.safe();
    daq.write(
        0,
        ValveCommand {
            command: 0.0,
            enable: true,
        },
    );
    assert_eq!(master_heartbeats(&sent), 2, "no heartbeat after shutdown");
}

fn nmt_starts(sent: &Mutex<Vec<CanFrame>>) -> usize {
    sent.lock()
        .unwrap()
        .iter()
        .filter(|f| f.id() == 0 && f.data() == [0x01, NODE])
        .count()
}

#[test]
fn nmt_start_goes_to_a_pre_operational_module_only_when_the_loop_allows() {
    let (mut daq, sent, _) = port(&config(), vec![heartbeat(0x7F)], silent());
    let _ = daq.read(0);
    daq.allow_nmt_start(false);
    daq.safe();
    assert_eq!(nmt_starts(&sent), 0);
    daq.allow_nmt_start(true);
    daq.safe();
    assert_eq!(nmt_starts(&sent), 1);
}

#[test]
fn a_reset_module_is_never_alive_nor_started_again() {
    // boot-up, then pre-operational and even operational heartbeats
    let (mut daq, sent, _) = port(&config(), vec![heartbeat(0x00), heartbeat(0x7F)], silent());
    let _ = daq.read(0);
    daq.safe();
    assert!(daq.module_reset());
    assert_eq!(nmt_starts(&sent), 0);
    let (mut daq, _, _) = port(&config(), vec![heartbeat(0x00), heartbeat(0x05)], silent());
    let _ = daq.read(0);
    assert!(!daq.health().alive);
    assert!(daq.health().emergency_active);
}

#[test]
fn the_sync_counter_runs_1_to_240_when_configured() {
    let mut config = config();
    config.cia401.sync_counter = true;
    let (mut daq, sent, _) = port(&config, Vec::new(), silent());
    let _ = daq.read(0);
    let _ = daq.read(1);
    let syncs: Vec<Vec<u8>> = sent
        .lock()
        .unwrap()
        .iter()
        .filter(|f| f.id() == 0x080)
        .map(|f| f.data().to_vec())
        .collect();
    assert_eq!(syncs, [vec![1], vec![2]]);
}

#[test]
fn shutdown_sends_a_sync_after_the_safe_rpdo_when_the_rpdo_waits_for_one() {
    let mut config = config();
    config.cia401.rpdo_transmission_type = 1;
    let (mut daq, sent, _) = port(&config, Vec::new(), silent());
    daq.shutdown();
    let ids: Vec<u32> = sent.lock().unwrap().iter().map(|f| f.id()).collect();
    assert_eq!(ids, [RPDO, 0x080]);
}
