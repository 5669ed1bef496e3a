//! Helpers of the `pneuma-plant serve` tests: the node as a child process, and a test-side
//! master written against io-drivers (its own E2E checker, its own encoding of every frame).
//!
//! Transports: cannelloni UDP on loopback (unique ports per test), or SocketCAN on the vcan
//! interface named by `PNEUMA_VCAN_IFACE` (the vcan suite's convention: tests named `vcan_*`,
//! skipped loudly with `SKIPPED (no vcan): NAME` when unset).

#![allow(dead_code)]

use std::net::SocketAddr;
use std::path::PathBuf;
use std::process::{Child, Command, Stdio};
use std::time::{Duration, Instant};

use io_drivers::cannelloni_udp::CannelloniUdpBus;
use io_drivers::protocol::{
    next_counter, DaqMessage, MessageKind, Nmt, NmtCommand, NmtState, Rpdo1, Sync, Tpdo1, Tpdo2,
};
use io_drivers::socketcan_bus::SocketCanBus;
use io_drivers::{Bus, CanFrame, E2eChecker, NodeId};

pub const PNEUMA_PLANT: &str = env!("CARGO_BIN_EXE_pneuma-plant");

/// Where the node and the master meet.
pub struct Transport {
    /// The node's `--bus` argument.
    pub node_bus: String,
    /// The master's end.
    pub master: Box<dyn Bus>,
    /// How long to wait for an answer that is meant to come (the vcan suite runs in an
    /// emulated VM, much slower than loopback UDP).
    pub answer_wait: Duration,
    /// True on vcan.
    pub is_vcan: bool,
}

/// Cannelloni UDP on loopback: the master binds an ephemeral port first (kept), the node gets
/// another free one.
pub fn udp() -> Transport {
    let node_port = testkit::ports::free_udp_port();
    let node_addr: SocketAddr = ([127, 0, 0, 1], node_port).into();
    let master = CannelloniUdpBus::open(([127, 0, 0, 1], 0).into(), node_addr).unwrap();
    let master_port = master.local_addr().unwrap().port();
    Transport {
        node_bus: format!("cannelloni:127.0.0.1:{node_port}:127.0.0.1:{master_port}"),
        master: Box::new(master),
        answer_wait: Duration::from_millis(100),
        is_vcan: false,
    }
}

/// The vcan interface of the suite, or `None` after the loud skip line.
pub fn vcan(test_name: &str) -> Option<Transport> {
    let iface = testkit::vcan::iface_or_skip(test_name)?;
    let master = SocketCanBus::open(&iface).unwrap();
    Some(Transport {
        node_bus: format!("socketcan:{iface}"),
        master: Box::new(master),
        answer_wait: Duration::from_secs(1),
        is_vcan: true,
    })
}

/// A running `pneuma-plant serve`.
pub struct NodeProcess {
    child: Option<Child>,
    pub dir: tempfile::TempDir,
    pub summary_path: PathBuf,
    pub trace_path: PathBuf,
}

impl NodeProcess {
    /// Starts the node on `bus` with extra arguments (summary and trace go to a temp dir).
    pub fn start(bus: &str, args: &[&str]) -> NodeProcess {
        let dir = tempfile::tempdir().unwrap();
        let summary_path = dir.path().join("summary.json");
        let trace_path = dir.path().join("trace.csv");
        let child = Command::new(PNEUMA_PLANT)
            .arg("serve")
            .arg("--bus")
            .arg(bus)
            .arg("--summary-json")
            .arg(&summary_path)
            .arg("--trace-csv")
            .arg(&trace_path)
            .args(args)
            .env("RUST_LOG", "warn")
            .stdout(Stdio::null())
            .stderr(Stdio::inherit())
            .spawn()
            .unwrap();
        NodeProcess {
            child: Some(child),
            dir,
            summary_path,
            trace_path,
        }
    }

    /// Sends `signal` (e.g. SIGSTOP / SIGCONT to emulate a stall of the node's process).
    pub fn signal(&self, signal: i32) {
        let pid = self.child.as_ref().unwrap().id() as i32;
        // SAFETY: kill(2) of our own child.
        unsafe { libc::kill(pid, signal) };
    }

    /// SIGTERM, wait, and read the summary and the trace.
    pub fn stop(mut self) -> (serde_json::Value, Vec<Vec<f64>>) {
        let mut child = self.child.take().unwrap();
        // SAFETY: a plain kill(2) of our own child.
        unsafe { libc::kill(child.id() as i32, libc::SIGTERM) };
        let status = child.wait().unwrap();
        assert!(status.success(), "pneuma-plant serve exited with {status}");
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(&self.summary_path).unwrap()).unwrap();
        (summary, read_csv(&self.trace_path))
    }
}

impl Drop for NodeProcess {
    fn drop(&mut self) {
        if let Some(mut child) = self.child.take() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// The numeric rows of a CSV file with a header.
pub fn read_csv(path: &std::path::Path) -> Vec<Vec<f64>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .skip(1)
        .filter(|l| !l.trim().is_empty())
        .map(|l| l.split(',').map(|f| f.parse::<f64>().unwrap()).collect())
        .collect()
}

/// One received frame with its arrival time.
#[derive(Debug, Clone, Copy)]
pub struct Received {
    pub at: Instant,
    pub frame: CanFrame,
}

/// What one SYNC cycle brought back.
#[derive(Debug, Clone, Default)]
pub struct CycleAnswer {
    pub counter: u8,
    /// TPDO1 frames answering this SYNC (raw, before any check).
    pub tpdo1_frames: Vec<CanFrame>,
    pub tpdo2_frames: Vec<CanFrame>,
    /// The first TPDO1 / TPDO2 that passed the master's E2E check.
    pub tpdo1: Option<Tpdo1>,
    pub tpdo2: Option<Tpdo2>,
    /// E2E failures seen (codes).
    pub failures: Vec<&'static str>,
    /// EMCY codes received.
    pub emcy: Vec<u16>,
    /// Heartbeat states received.
    pub heartbeats: Vec<u8>,
    /// Time from SYNC to the first TPDO of this cycle, if any.
    pub first_tpdo_after: Option<Duration>,
}

/// The test-side master (the daemon's role), written against io-drivers.
pub struct Master {
    pub bus: Box<dyn Bus>,
    pub node: NodeId,
    pub checker: E2eChecker,
    pub counter: u8,
    /// Frames received outside of cycles, kept for inspection.
    pub log: Vec<Received>,
}

impl Master {
    pub fn new(bus: Box<dyn Bus>, node: NodeId) -> Master {
        Master {
            bus,
            node,
            checker: E2eChecker::new(node),
            counter: 0,
            log: Vec::new(),
        }
    }

    fn is_ours(&self, frame: &CanFrame) -> bool {
        !frame.is_extended()
            && MessageKind::of_cob_id(frame.id(), self.node).is_some_and(|k| {
                matches!(
                    k,
                    MessageKind::Tpdo1
                        | MessageKind::Tpdo2
                        | MessageKind::Emcy
                        | MessageKind::Heartbeat
                )
            })
    }

    /// Receives our node's frames until `predicate` holds for one (returned) or `timeout`.
    pub fn wait_for(
        &mut self,
        timeout: Duration,
        mut predicate: impl FnMut(&CanFrame) -> bool,
    ) -> Option<Received> {
        let end = Instant::now() + timeout;
        while Instant::now() < end {
            if let Some(frame) = self.bus.recv_deadline(end).unwrap() {
                if !self.is_ours(&frame) {
                    continue;
                }
                let received = Received {
                    at: Instant::now(),
                    frame,
                };
                self.log.push(received);
                if predicate(&frame) {
                    return Some(received);
                }
            }
        }
        None
    }

    /// Everything of our node that arrives during `duration`.
    pub fn collect(&mut self, duration: Duration) -> Vec<Received> {
        let end = Instant::now() + duration;
        let mut out = Vec::new();
        while Instant::now() < end {
            if let Some(frame) = self.bus.recv_deadline(end).unwrap() {
                if self.is_ours(&frame) {
                    out.push(Received {
                        at: Instant::now(),
                        frame,
                    });
                }
            }
        }
        out
    }

    pub fn heartbeat_id(&self) -> u32 {
        MessageKind::Heartbeat.cob_id(self.node)
    }

    pub fn nmt(&mut self, command: NmtCommand) {
        let frame = Nmt {
            command,
            target_node: self.node.get(),
        }
        .encode();
        self.bus.send(&frame).unwrap();
    }

    /// Waits for the node's first heartbeat, sends NMT start, waits for "operational".
    pub fn start_node(&mut self) {
        let hb = self.heartbeat_id();
        self.wait_for(Duration::from_secs(10), |f| f.id() == hb)
            .expect("no heartbeat from the node");
        self.nmt(NmtCommand::Start);
        let operational = NmtState::Operational.to_byte();
        self.wait_for(Duration::from_secs(5), |f| {
            f.id() == hb && f.data() == [operational]
        })
        .expect("node did not report operational");
    }

    /// Sends one SYNC with the next counter; returns the counter.
    pub fn send_sync(&mut self) -> u8 {
        self.counter = next_counter(self.counter);
        self.checker.expect_counter(self.counter);
        self.bus
            .send(
                &Sync {
                    counter: self.counter,
                }
                .encode(),
            )
            .unwrap();
        self.counter
    }

    /// One cycle: SYNC, then frames until both TPDOs answered (or `wait` passed).
    pub fn sync_cycle(&mut self, wait: Duration) -> CycleAnswer {
        let sent = Instant::now();
        let counter = self.send_sync();
        let mut answer = CycleAnswer {
            counter,
            ..Default::default()
        };
        let end = sent + wait;
        let tpdo1_id = MessageKind::Tpdo1.cob_id(self.node);
        let tpdo2_id = MessageKind::Tpdo2.cob_id(self.node);
        while answer.tpdo1.is_none() || answer.tpdo2.is_none() {
            let Some(frame) = self.bus.recv_deadline(end).unwrap() else {
                if Instant::now() >= end {
                    break;
                }
                continue;
            };
            if !self.is_ours(&frame) {
                continue;
            }
            if frame.id() == tpdo1_id || frame.id() == tpdo2_id {
                answer.first_tpdo_after.get_or_insert(sent.elapsed());
                if frame.id() == tpdo1_id {
                    answer.tpdo1_frames.push(frame);
                } else {
                    answer.tpdo2_frames.push(frame);
                }
            }
            match self.checker.check(&frame) {
                Ok(DaqMessage::Tpdo1(t)) => answer.tpdo1 = answer.tpdo1.or(Some(t)),
                Ok(DaqMessage::Tpdo2(t)) => answer.tpdo2 = answer.tpdo2.or(Some(t)),
                Ok(DaqMessage::Emcy(e)) => answer.emcy.push(e.error_code),
                Ok(DaqMessage::Heartbeat(h)) => answer.heartbeats.push(h.state.to_byte()),
                Ok(_) => {}
                Err(e) => answer.failures.push(e.code()),
            }
        }
        answer
    }

    /// SYNC cycles every 100 ms until one is answered (a node that is still starting), up to
    /// `timeout`; returns the last answer.
    pub fn first_answer(&mut self, timeout: Duration) -> CycleAnswer {
        let end = Instant::now() + timeout;
        loop {
            let answer = self.sync_cycle(Duration::from_millis(100));
            if answer.tpdo1.is_some() || Instant::now() >= end {
                return answer;
            }
        }
    }

    /// Sends RPDO1 for the current cycle.
    pub fn send_rpdo(&mut self, command: f64, enable: bool) {
        self.send_rpdo_raw(Rpdo1::valve_raw_from_command(command), enable);
    }

    pub fn send_rpdo_raw(&mut self, valve_raw: i16, enable: bool) {
        let frame = Rpdo1 {
            valve_raw,
            enable,
            counter: self.counter.max(1),
        }
        .encode(self.node);
        self.bus.send(&frame).unwrap();
    }

    /// A full cycle: SYNC, wait for the answer, RPDO.
    pub fn cycle(&mut self, command: f64, enable: bool) -> CycleAnswer {
        let answer = self.sync_cycle(Duration::from_secs(2));
        self.send_rpdo(command, enable);
        answer
    }

    /// Drains our frames for `duration` and returns the EMCY codes seen.
    pub fn emcy_codes(&mut self, duration: Duration) -> Vec<u16> {
        let emcy = MessageKind::Emcy.cob_id(self.node);
        self.collect(duration)
            .iter()
            .filter(|r| r.frame.id() == emcy)
            .map(|r| u16::from_le_bytes([r.frame.data()[0], r.frame.data()[1]]))
            .collect()
    }
}

/// Position in m from TPDO1 counts (DBC default scaling).
pub fn position_m(tpdo1: &Tpdo1) -> f64 {
    f64::from(tpdo1.position_raw) / 65535.0
}

/// Pressure in Pa from counts (DBC default scaling).
pub fn pressure_pa(raw: u16) -> f64 {
    f64::from(raw) * 1.0e6 / 65535.0
}

/// A JSON number of the summary.
pub fn num(summary: &serde_json::Value, pointer: &str) -> f64 {
    summary
        .pointer(pointer)
        .and_then(serde_json::Value::as_f64)
        .unwrap_or_else(|| panic!("summary has no number at {pointer}: {summary}"))
}
