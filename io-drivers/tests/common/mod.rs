//! Helpers of the transport tests: free ports, sequence-numbered frames, and a peer in a second
//! process (this test binary re-run with `--ignored --exact <entry>` and the role in env vars).
#![allow(dead_code, unused_imports)] // each test binary uses a different part

use std::io::{BufRead, BufReader};
use std::net::TcpListener;
use std::process::{Child, ChildStdout, Command, Stdio};
use std::time::{Duration, Instant};

use io_drivers::{Bus, CanFrame};

pub mod dictionary;

/// The identifier of the test's sequence frames.
pub const SEQUENCE_ID: u32 = 0x190;

pub use testkit::ports::free_udp_ports;

/// A free TCP port on 127.0.0.1.
pub fn free_tcp_port() -> u16 {
    let listener = TcpListener::bind("127.0.0.1:0").expect("bind a probe listener");
    listener.local_addr().unwrap().port()
}

/// Frame `seq` of a test sequence: the number in the first 4 bytes (little endian).
pub fn sequence_frame(seq: u32) -> CanFrame {
    let b = seq.to_le_bytes();
    CanFrame::new_standard(
        SEQUENCE_ID,
        &[b[0], b[1], b[2], b[3], 0xA5, 0x5A, 0xC3, 0x3C],
    )
    .unwrap()
}

/// The sequence number of a test frame.
pub fn sequence_of(frame: &CanFrame) -> Option<u32> {
    let data = frame.data();
    (frame.id() == SEQUENCE_ID && data.len() == 8)
        .then(|| u32::from_le_bytes([data[0], data[1], data[2], data[3]]))
}

/// What a receiver saw of a sequence 0..expected.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct SequenceReport {
    pub received: u64,
    pub out_of_order: u64,
    pub duplicates: u64,
    /// Largest number of consecutive missing sequence numbers.
    pub longest_loss_run: u64,
    pub corrupt: u64,
}

impl SequenceReport {
    pub fn to_line(self) -> String {
        format!(
            "RESULT received={} out_of_order={} duplicates={} longest_loss_run={} corrupt={}",
            self.received, self.out_of_order, self.duplicates, self.longest_loss_run, self.corrupt
        )
    }
    pub fn from_line(line: &str) -> Option<Self> {
        let rest = line.strip_prefix("RESULT ")?;
        let mut report = SequenceReport::default();
        for pair in rest.split_whitespace() {
            let (key, value) = pair.split_once('=')?;
            let value: u64 = value.parse().ok()?;
            match key {
                "received" => report.received = value,
                "out_of_order" => report.out_of_order = value,
                "duplicates" => report.duplicates = value,
                "longest_loss_run" => report.longest_loss_run = value,
                "corrupt" => report.corrupt = value,
                _ => return None,
            }
        }
        Some(report)
    }
}

/// Receives sequence frames until `expected` arrived or nothing came for `idle` (after the first
/// frame) or `first_wait` (before it).
pub fn receive_sequence(
    bus: &mut dyn Bus,
    expected: u64,
    first_wait: Duration,
    idle: Duration,
) -> SequenceReport {
    let mut report = SequenceReport::default();
    let mut seen = vec![false; expected as usize];
    let mut next_expected: u64 = 0;
    let mut wait = first_wait;
    while report.received < expected {
        let frame = match bus.recv_timeout(wait) {
            Ok(Some(frame)) => frame,
            Ok(None) => break,
            Err(error) => panic!("receive failed: {error}"),
        };
        wait = idle;
        let Some(seq) = sequence_of(&frame).map(u64::from) else {
            report.corrupt += 1;
            continue;
        };
        if seq >= expected || frame.data()[4..] != [0xA5, 0x5A, 0xC3, 0x3C] {
            report.corrupt += 1;
            continue;
        }
        if seen[seq as usize] {
            report.duplicates += 1;
            continue;
        }
        seen[seq as usize] = true;
        report.received += 1;
        if seq < next_expected {
            report.out_of_order += 1;
        } else {
            report.longest_loss_run = report.longest_loss_run.max(seq - next_expected);
            next_expected = seq + 1;
        }
    }
    report.longest_loss_run = report
        .longest_loss_run
        .max(expected - next_expected.min(expected));
    report
}

/// A peer process running the ignored test `entry` of this binary with `env`.
pub struct Peer {
    pub child: Child,
    stdout: BufReader<ChildStdout>,
}

impl Peer {
    pub fn spawn(entry: &str, env: &[(&str, String)]) -> Peer {
        let exe = std::env::current_exe().expect("the test binary's path");
        let mut command = Command::new(exe);
        command
            .args([
                "--ignored",
                "--exact",
                "--nocapture",
                "--test-threads=1",
                entry,
            ])
            .env("PNEUMA_TEST_PEER", "1")
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        for (key, value) in env {
            command.env(key, value);
        }
        let mut child = command.spawn().expect("spawn the peer process");
        let stdout = BufReader::new(child.stdout.take().expect("piped stdout"));
        Peer { child, stdout }
    }

    /// The next line starting with `prefix`, waiting at most `timeout`.
    pub fn line_with(&mut self, prefix: &str, timeout: Duration) -> Option<String> {
        let end = Instant::now() + timeout;
        let mut line = String::new();
        while Instant::now() < end {
            line.clear();
            match self.stdout.read_line(&mut line) {
                Ok(0) | Err(_) => return None,
                Ok(_) => {
                    if let Some(at) = line.find(prefix) {
                        return Some(line[at..].trim_end().to_string());
                    }
                }
            }
        }
        None
    }

    pub fn finish(mut self) -> bool {
        self.child
            .wait()
            .map(|status| status.success())
            .unwrap_or(false)
    }
}

/// A setting of the peer process. The ignored entry tests are only run by `Peer::spawn`; run by
/// hand without the role they fail with a message saying so.
pub fn peer_env(key: &str) -> String {
    assert!(
        std::env::var("PNEUMA_TEST_PEER").is_ok(),
        "this ignored test is the entry of a peer process; other tests run it"
    );
    std::env::var(key).unwrap_or_else(|_| panic!("peer process needs {key}"))
}

/// Sleeps until `deadline` (absolute), the way a control loop paces itself.
pub fn sleep_until(deadline: Instant) {
    let now = Instant::now();
    if deadline > now {
        std::thread::sleep(deadline - now);
    }
}
