//! Test helpers: an in-test DAQ node on cannelloni UDP loopback ([`Responder`]), written against
//! io-drivers and the plant library, independent of the `pneuma-plant` binary.
//!
//! It behaves as the DAQ of docs/design.md#the-can-protocol on the SYNC-counted clock
//! (docs/design.md#clocks): boots pre-operational, sends a
//! heartbeat every 100 ms of wall time, goes operational on NMT start, and on each SYNC advances
//! the plant by exactly one period under the valve command in force, samples the sensors
//! (16-bit counts, noise from the plant config) and answers TPDO1 + TPDO2 with the SYNC's
//! counter. RPDO1 is E2E-checked; a valid one with enable applies its command, an invalid one is
//! counted and never applied. No valid RPDO for 3 SYNCs while enabled: the valve goes to the
//! safe command (u = 0), an EMCY 0x8250 goes out and a new enable edge is needed.
//! [`Behaviour`] injects faults.

#![allow(dead_code)]

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use io_drivers::cannelloni_udp::CannelloniUdpBus;
use io_drivers::protocol::{
    DaqMessage, Emcy, Heartbeat, MessageKind, NmtCommand, NmtState, Tpdo1, Tpdo2,
    EMCY_RPDO_TIMEOUT, STATUS_ENABLED, STATUS_SAFE_STATE,
};
use io_drivers::{Bus, E2eChecker, NodeId};
use plant_emulator::{Plant, PlantConfig};

/// Faults the responder injects, counted in SYNCs answered since it went operational.
#[derive(Debug, Clone, Copy, Default)]
pub struct Behaviour {
    /// Stop answering anything (TPDOs and heartbeats) after this many SYNCs.
    pub silent_after: Option<u64>,
    /// Send TPDO1 with a wrong CRC from this SYNC on.
    pub corrupt_tpdo_from: Option<u64>,
    /// Send an EMCY (0x7300 sensor) at this SYNC.
    pub emergency_at: Option<u64>,
    /// Stop the heartbeat (keep answering SYNCs) after this many SYNCs.
    pub heartbeat_stop_after: Option<u64>,
}

/// What the responder saw.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// SYNC frames seen in any NMT state.
    pub sync_frames: u64,
    /// SYNCs answered (operational).
    pub syncs: u64,
    pub rpdo_valid: u64,
    pub rpdo_rejected: u64,
    pub rpdo_applied: u64,
    /// Valid RPDOs with enable off received after one with enable on.
    pub safe_after_enabled: u64,
    /// SYNC number (since operational) of the first valid RPDO with enable off after an
    /// enabled one.
    pub first_disable_at_sync: Option<u64>,
    /// With [`Behaviour::silent_after`]: SYNC number of the first valid RPDO with enable off
    /// for a SYNC the DAQ left unanswered, whatever the loop did before the silence.
    pub first_safe_rpdo_after_silence: Option<u64>,
    /// With [`Behaviour::silent_after`]: whether the valve was enabled (the loop Running) at
    /// the first SYNC left unanswered.
    pub enabled_at_silence: Option<bool>,
    pub valve_safe_events: u64,
    /// Position of the plant at the last SYNC, m.
    pub position_m: f64,
    /// The last valve command applied.
    pub applied_command: f64,
    pub nmt_starts: u64,
}

/// Serializes the tests of one binary that run real-time loops (two cores: parallel loops
/// would measure each other).
pub fn exclusive() -> std::sync::MutexGuard<'static, ()> {
    static LOCK: Mutex<()> = Mutex::new(());
    LOCK.lock().unwrap_or_else(|poisoned| poisoned.into_inner())
}

pub use testkit::ports::free_udp_ports as free_ports;

/// A running responder thread.
pub struct Responder {
    daemon_address: String,
    stop: Arc<AtomicBool>,
    /// Set by [`Responder::send_emergency`]: an EMCY with the next SYNC's answer.
    emergency_request: Arc<AtomicBool>,
    report: Arc<Mutex<Report>>,
    thread: Option<std::thread::JoinHandle<()>>,
}

impl Responder {
    /// Starts a DAQ on 127.0.0.1:`daq_port` talking to the daemon at 127.0.0.1:`daemon_port`.
    pub fn start(
        plant_config: PlantConfig,
        period_s: f64,
        seed: u64,
        behaviour: Behaviour,
    ) -> Self {
        let (daq_port, daemon_port) = free_ports();
        let local: SocketAddr = ([127, 0, 0, 1], daq_port).into();
        let remote: SocketAddr = ([127, 0, 0, 1], daemon_port).into();
        let bus = CannelloniUdpBus::open(local, remote).unwrap();
        let address = format!("cannelloni:127.0.0.1:{daemon_port}:127.0.0.1:{daq_port}");
        Self::start_on(
            Box::new(bus),
            address,
            plant_config,
            period_s,
            seed,
            behaviour,
        )
    }

    /// Starts a DAQ on `bus`; `daemon_address` is the bus address the daemon must open.
    pub fn start_on(
        mut bus: Box<dyn Bus>,
        daemon_address: String,
        plant_config: PlantConfig,
        period_s: f64,
        seed: u64,
        behaviour: Behaviour,
    ) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let report = Arc::new(Mutex::new(Report::default()));
        let thread_stop = Arc::clone(&stop);
        let emergency_request = Arc::new(AtomicBool::new(false));
        let thread_emergency_request = Arc::clone(&emergency_request);
        let thread_report = Arc::clone(&report);
        let thread = std::thread::spawn(move || {
            // a DAQ answers within microseconds: SCHED_FIFO below the daemon's loop (when allowed)
            let _ = pneuma_rt::apply(&pneuma_rt::RtConfig {
                priority: 70,
                lock_memory: false,
                prefault_stack_bytes: 0,
                hold_cpu_dma_latency: false,
                ..Default::default()
            });
            let node = NodeId::default();
            let plant = Plant::new(plant_config).unwrap();
            let mut state = plant.initial_state();
            let mut sensors = plant.sensor_model(seed);
            let supply = plant_config.cylinder.supply_pressure_pa;
            let mut checker = E2eChecker::new(node);
            let mut nmt = NmtState::PreOperational;
            let mut next_heartbeat = Instant::now();
            let mut syncs = 0u64;
            let mut enabled = false;
            let mut safe_latched = false;
            let mut last_valid_rpdo_sync = 0u64;
            let mut command = 0.0f64;
            // the plant was already advanced to the next SYNC's time
            let mut advanced = false;
            let _ = bus.send(
                &Heartbeat {
                    state: NmtState::BootUp,
                }
                .encode(node),
            );
            while !thread_stop.load(Ordering::Relaxed) {
                let silent = behaviour.silent_after.is_some_and(|n| syncs >= n);
                let heartbeat_on =
                    !silent && behaviour.heartbeat_stop_after.is_none_or(|n| syncs < n);
                if Instant::now() >= next_heartbeat {
                    next_heartbeat += Duration::from_millis(100);
                    if heartbeat_on {
                        let _ = bus.send(&Heartbeat { state: nmt }.encode(node));
                    }
                }
                let Ok(Some(frame)) = bus.recv_timeout(Duration::from_millis(5)) else {
                    continue;
                };
                let checked = checker.check(&frame);
                let mut r = thread_report.lock().unwrap();
                if matches!(checked, Ok(DaqMessage::Sync(_))) {
                    r.sync_frames += 1;
                }
                match checked {
                    Ok(DaqMessage::Nmt(m))
                        if (m.target_node == 0 || m.target_node == node.get())
                            && m.command == NmtCommand::Start =>
                    {
                        nmt = NmtState::Operational;
                        r.nmt_starts += 1;
                    }
                    Ok(DaqMessage::Sync(sync)) if nmt == NmtState::Operational => {
                        // DAQ deadline: no valid RPDO for 3 SYNCs while enabled -> safe + EMCY
                        if enabled && syncs.saturating_sub(last_valid_rpdo_sync) >= 3 {
                            enabled = false;
                            safe_latched = true;
                            command = 0.0;
                            r.valve_safe_events += 1;
                            let _ = bus.send(
                                &Emcy {
                                    error_code: EMCY_RPDO_TIMEOUT,
                                    error_register: 0x11,
                                    detail: [0; 5],
                                }
                                .encode(node),
                            );
                        }
                        syncs += 1;
                        r.syncs = syncs;
                        // the plant reaches t_k: already, if the RPDO of the previous cycle
                        // advanced it, else now under the held command
                        if !advanced {
                            plant.advance(&mut state, command, period_s);
                        }
                        advanced = false;
                        r.position_m = state.position_m;
                        if silent {
                            if r.enabled_at_silence.is_none() {
                                r.enabled_at_silence = Some(enabled);
                            }
                            continue;
                        }
                        let counts = sensors.sample(&state, supply);
                        let mut tpdo1 = Tpdo1 {
                            position_raw: counts.position,
                            p1_raw: counts.p1,
                            p2_raw: counts.p2,
                            counter: sync.counter,
                        }
                        .encode(node);
                        if behaviour.corrupt_tpdo_from.is_some_and(|n| syncs >= n) {
                            let mut data = [0u8; 8];
                            data.copy_from_slice(tpdo1.data());
                            data[7] ^= 0x5A;
                            tpdo1 = io_drivers::CanFrame::new_standard(tpdo1.id(), &data).unwrap();
                        }
                        let status = if enabled { STATUS_ENABLED } else { 0 }
                            | if safe_latched { STATUS_SAFE_STATE } else { 0 };
                        let tpdo2 = Tpdo2 {
                            supply_raw: counts.supply,
                            temperature_raw: counts.temperature_raw,
                            status,
                            counter: sync.counter,
                        }
                        .encode(node);
                        let _ = bus.send(&tpdo1);
                        let _ = bus.send(&tpdo2);
                        if behaviour.emergency_at == Some(syncs)
                            || thread_emergency_request.swap(false, Ordering::Relaxed)
                        {
                            let _ = bus.send(
                                &Emcy {
                                    error_code: 0x7300,
                                    error_register: 0x01,
                                    detail: [0; 5],
                                }
                                .encode(node),
                            );
                        }
                    }
                    Ok(DaqMessage::Rpdo1(rpdo)) => {
                        r.rpdo_valid += 1;
                        last_valid_rpdo_sync = syncs;
                        if !rpdo.enable
                            && behaviour.silent_after.is_some_and(|n| syncs > n)
                            && r.first_safe_rpdo_after_silence.is_none()
                        {
                            r.first_safe_rpdo_after_silence = Some(syncs);
                        }
                        if rpdo.enable {
                            // after a safe-state latch only a new enable edge (an enable off
                            // first) re-enables
                            if !safe_latched {
                                enabled = true;
                            }
                        } else {
                            if enabled {
                                r.safe_after_enabled += 1;
                                if r.first_disable_at_sync.is_none() {
                                    r.first_disable_at_sync = Some(syncs);
                                }
                            }
                            enabled = false;
                            safe_latched = false;
                        }
                        command = if enabled && nmt == NmtState::Operational {
                            r.rpdo_applied += 1;
                            rpdo.valve_command()
                        } else {
                            0.0
                        };
                        r.applied_command = command;
                        // sync-stepped: the command of period k is known now; advance the plant
                        // to t_(k+1) at once, so the next SYNC is answered without delay
                        if !advanced && syncs > 0 {
                            drop(r);
                            plant.advance(&mut state, command, period_s);
                            advanced = true;
                        }
                    }
                    Err(_) if frame.id() == MessageKind::Rpdo1.cob_id(node) => {
                        r.rpdo_rejected += 1;
                    }
                    _ => {}
                }
            }
        });
        Self {
            daemon_address,
            stop,
            emergency_request,
            report,
            thread: Some(thread),
        }
    }

    /// Sends an EMCY (0x7300 sensor) with the answer to the next SYNC: a fault the test
    /// injects when it is ready for it, whatever the wall clock did meanwhile.
    pub fn send_emergency(&self) {
        self.emergency_request.store(true, Ordering::Relaxed);
    }

    /// The daemon's bus address for this responder.
    pub fn daemon_address(&self) -> String {
        self.daemon_address.clone()
    }

    /// What it saw so far.
    pub fn report(&self) -> Report {
        self.report.lock().unwrap().clone()
    }

    /// Stops the thread and returns the final report.
    pub fn stop(mut self) -> Report {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            thread.join().unwrap();
        }
        self.report()
    }
}

impl Drop for Responder {
    fn drop(&mut self) {
        self.stop.store(true, Ordering::Relaxed);
        if let Some(thread) = self.thread.take() {
            let _ = thread.join();
        }
    }
}

/// A daemon config for tests against a responder, from a built-in scenario: the scenario's
/// controller, the responder's bus, no shm, gentle RT setup (no mlockall of the test process,
/// no /dev/cpu_dma_latency hold). Returns the config and the scenario's plant.
pub fn scenario_config(scenario: &str) -> (pneuma_daemon::DaemonConfig, PlantConfig) {
    let file = pneuma_daemon::sim::scenario(scenario).unwrap();
    let mut config = file.daemon.clone();
    config.shm.enabled = false;
    config.realtime.lock_memory = false;
    config.realtime.hold_cpu_dma_latency = false;
    // the responder steps its plant one period per SYNC
    config.bus.sample_time = pneuma_daemon::config::SampleTime::SyncStepped;
    (config, file.plant)
}
