//! Test helpers: an in-test DAQ on cannelloni UDP loopback (or any [`Bus`]), [`Responder`]: a
//! thin shell around the reference DAQ firmware, `plant_emulator::DaqNode` (the node of
//! `pneuma-plant serve`), in process and independent of the binary.
//!
//! The node decides every frame (docs/design.md#the-can-protocol, on the sync-stepped clock of
//! docs/design.md#clocks): boot-up then pre-operational, a heartbeat every 100 ms of wall time,
//! operational on NMT start; the first valid SYNC samples t = 0 and each later one advances the
//! plant by exactly one period under the valve command in force, then samples the sensors
//! (16-bit counts, noise from the plant config) and, in operational, answers TPDO1 + TPDO2 with
//! the SYNC's counter. RPDO1 is E2E-checked; a valid one with enable applies its command, an
//! invalid one is counted and never applied. No valid RPDO for 3 SYNCs while enabled: the valve
//! goes to the safe command (u = 0), an EMCY 0x8250 goes out and a new enable edge is needed.
//!
//! The shell's thread receives frames from its bus, hands them and the wall clock to the node,
//! sends the node's frames, switches the [`Behaviour`]'s faults on at their SYNC
//! (`DaqNode::switch_fault_on`), and keeps the [`Report`] from the node's summary and what it
//! sees.

#![allow(dead_code)]

pub mod node_bus;

use std::net::SocketAddr;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use io_drivers::cannelloni_udp::CannelloniUdpBus;
use io_drivers::protocol::{NmtState, EMCY_SENSOR};
use io_drivers::Bus;
use plant_emulator::{
    Actions, ClockMode, DaqNode, FaultKind, NodeSettings, NodeSummary, Plant, PlantConfig,
};

/// Faults the responder injects, counted in valid SYNCs since the node went operational.
#[derive(Debug, Clone, Copy, Default)]
pub struct Behaviour {
    /// Stop answering anything (TPDOs, heartbeats, EMCYs) after this many SYNCs (`silent`).
    pub silent_after: Option<u64>,
    /// Send TPDOs with a wrong CRC from this SYNC on (`corrupt-crc`: TPDO1 and TPDO2).
    pub corrupt_tpdo_from: Option<u64>,
    /// Send an EMCY (0x7300 sensor) with the answer to this SYNC (`emcy:0x7300`).
    pub emergency_at: Option<u64>,
    /// Stop the heartbeat (keep answering SYNCs) after this many SYNCs (`no-heartbeat`).
    pub heartbeat_stop_after: Option<u64>,
}

/// What the responder saw. SYNC numbers count valid SYNCs since the node went operational.
#[derive(Debug, Clone, Default)]
pub struct Report {
    /// Valid SYNC frames in any NMT state.
    pub sync_frames: u64,
    /// Valid SYNCs in operational.
    pub syncs: u64,
    /// E2E-valid RPDOs (in any NMT state; only operational ones can apply).
    pub rpdo_valid: u64,
    pub rpdo_rejected: u64,
    pub rpdo_applied: u64,
    /// Valid RPDOs with enable off that disabled an enabled valve.
    pub safe_after_enabled: u64,
    /// SYNC number of the first valid RPDO with enable off that disabled an enabled valve.
    pub first_disable_at_sync: Option<u64>,
    /// With [`Behaviour::silent_after`]: SYNC number of the first valid RPDO with enable off
    /// for a SYNC the DAQ left unanswered, whatever the loop did before the silence.
    pub first_safe_rpdo_after_silence: Option<u64>,
    /// With [`Behaviour::silent_after`]: whether the valve was enabled (the loop Running) at
    /// the first SYNC left unanswered.
    pub enabled_at_silence: Option<bool>,
    /// RPDO deadline expiries (safe command + EMCY 0x8250).
    pub valve_safe_events: u64,
    /// Position of the plant at the last SYNC, m.
    pub position_m: f64,
    /// The valve opening applied now (0 when disabled or safe).
    pub applied_command: f64,
    /// NMT commands that left the node operational (the daemon sends only start).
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
    /// Set by [`Responder::clear_emergency`]: EMCY 0x0000 with the next SYNC's answer.
    clear_request: Arc<AtomicBool>,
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
        bus: Box<dyn Bus>,
        daemon_address: String,
        plant_config: PlantConfig,
        period_s: f64,
        seed: u64,
        behaviour: Behaviour,
    ) -> Self {
        let stop = Arc::new(AtomicBool::new(false));
        let report = Arc::new(Mutex::new(Report::default()));
        let emergency_request = Arc::new(AtomicBool::new(false));
        let clear_request = Arc::new(AtomicBool::new(false));
        let settings = NodeSettings {
            clock: ClockMode::SyncStepped,
            period_s,
            rpdo_deadline_periods: 3,
            heartbeat_interval_s: 0.1,
            start_operational: false,
            seed,
            ..NodeSettings::default()
        };
        let node = DaqNode::new(Plant::new(plant_config).unwrap(), settings, &[]);
        let last = node.summary();
        let mut shell = Shell {
            bus,
            node,
            behaviour,
            emergency_request: Arc::clone(&emergency_request),
            clear_request: Arc::clone(&clear_request),
            shared: Arc::clone(&report),
            report: Report::default(),
            last,
            operational: false,
        };
        let thread_stop = Arc::clone(&stop);
        let thread = std::thread::spawn(move || {
            // a DAQ answers within microseconds: SCHED_FIFO below the daemon's loop (when allowed)
            let _ = pneuma_rt::apply(&pneuma_rt::RtConfig {
                priority: 70,
                lock_memory: false,
                prefault_stack_bytes: 0,
                hold_cpu_dma_latency: false,
                ..Default::default()
            });
            shell.run(&thread_stop);
        });
        Self {
            daemon_address,
            stop,
            emergency_request,
            clear_request,
            report,
            thread: Some(thread),
        }
    }

    /// Sends an EMCY (0x7300 sensor) with the answer to the next SYNC: a fault the test
    /// injects when it is ready for it, whatever the wall clock did meanwhile.
    pub fn send_emergency(&self) {
        self.emergency_request.store(true, Ordering::Relaxed);
    }

    /// Sends EMCY 0x0000 ("error reset": the DAQ's error is gone) with the answer to the
    /// next SYNC.
    pub fn clear_emergency(&self) {
        self.clear_request.store(true, Ordering::Relaxed);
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

/// The responder thread: the bus, the node, and what it saw of the node.
struct Shell {
    bus: Box<dyn Bus>,
    node: DaqNode,
    behaviour: Behaviour,
    emergency_request: Arc<AtomicBool>,
    clear_request: Arc<AtomicBool>,
    /// The report as the test reads it, refreshed after every frame.
    shared: Arc<Mutex<Report>>,
    report: Report,
    /// The node's summary after the previous frame.
    last: NodeSummary,
    /// The node has gone operational (the SYNC count runs).
    operational: bool,
}

/// Longest wait for a frame (the stop flag is checked at least this often).
const LONGEST_WAIT: Duration = Duration::from_millis(5);

impl Shell {
    fn run(&mut self, stop: &AtomicBool) {
        let started = Instant::now();
        let now_ns = || started.elapsed().as_nanos() as u64;
        let boot = self.node.boot(now_ns());
        self.send(&boot);
        while !stop.load(Ordering::Relaxed) {
            let until_wake =
                Duration::from_nanos(self.node.next_wakeup_ns().saturating_sub(now_ns()));
            match self
                .bus
                .recv_deadline(Instant::now() + until_wake.min(LONGEST_WAIT))
            {
                Ok(Some(frame)) => {
                    let actions = self.node.on_frame(&frame, now_ns());
                    self.send(&actions);
                    self.observe();
                }
                Ok(None) => {}
                // e.g. the daemon's port not open yet (ICMP unreachable on loopback UDP)
                Err(_) => std::thread::sleep(Duration::from_millis(1)),
            }
            let timed = self.node.on_tick(now_ns());
            self.send(&timed);
        }
    }

    fn send(&mut self, actions: &Actions) {
        for frame in actions.frames() {
            let _ = self.bus.send(frame);
        }
    }

    /// After a frame: counts the operational SYNCs, switches the behaviour's faults on at
    /// theirs, notes the RPDO observations, publishes the report.
    fn observe(&mut self) {
        let summary = self.node.summary();
        let last = std::mem::replace(&mut self.last, summary.clone());
        let operational = self.node.nmt_state() == NmtState::Operational;
        if operational && !self.operational {
            self.operational = true;
            self.after_syncs(0);
        }
        if operational && summary.nmt_commands > last.nmt_commands {
            self.report.nmt_starts += 1;
        }
        if operational && summary.syncs > last.syncs {
            self.report.syncs += 1;
            self.after_syncs(self.report.syncs);
        }
        let r = &mut self.report;
        if summary.rpdo_disables > last.rpdo_disables {
            r.first_disable_at_sync.get_or_insert(r.syncs);
        }
        if summary.rpdo_enable_clear > last.rpdo_enable_clear
            && self.behaviour.silent_after.is_some_and(|n| r.syncs > n)
        {
            r.first_safe_rpdo_after_silence.get_or_insert(r.syncs);
        }
        r.sync_frames = summary.syncs;
        r.rpdo_valid = summary.rpdo_valid + summary.rpdo_ignored_not_operational;
        r.rpdo_rejected = summary.rpdo_rejected.total();
        r.rpdo_applied = summary.rpdo_applied;
        r.safe_after_enabled = summary.rpdo_disables;
        r.valve_safe_events = summary.safe_state_events;
        r.position_m = self.node.plant_state().position_m;
        r.applied_command = self.node.valve_opening();
        *self.shared.lock().unwrap() = r.clone();
    }

    /// Once `k` SYNCs in operational have been handled (k = 0: on going operational): the
    /// faults of the behaviour due now, and an EMCY requested by the test.
    fn after_syncs(&mut self, k: u64) {
        let b = self.behaviour;
        let due = [
            (b.silent_after == Some(k), FaultKind::Silent),
            (b.heartbeat_stop_after == Some(k), FaultKind::NoHeartbeat),
            // from SYNC n on: on once n - 1 have been answered
            (
                b.corrupt_tpdo_from
                    .is_some_and(|n| n.saturating_sub(1) == k),
                FaultKind::CorruptCrc,
            ),
            (
                k > 0 && b.emergency_at == Some(k),
                FaultKind::Emcy { code: EMCY_SENSOR },
            ),
            (
                k > 0 && self.emergency_request.swap(false, Ordering::Relaxed),
                FaultKind::Emcy { code: EMCY_SENSOR },
            ),
            (
                k > 0 && self.clear_request.swap(false, Ordering::Relaxed),
                FaultKind::Emcy { code: 0x0000 },
            ),
        ];
        for (_, kind) in due.into_iter().filter(|(on, _)| *on) {
            let actions = self.node.switch_fault_on(kind);
            self.send(&actions);
        }
        if b.silent_after.is_some_and(|n| k == n + 1) {
            self.report.enabled_at_silence = Some(self.node.enabled());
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
