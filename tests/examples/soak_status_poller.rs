//! `soak_status_poller`: what `pneuma-supervisor status --json` reads, at 1 kHz, in one process.
//!
//! `scripts/soak` needs a supervisor polling the daemon's status at 1 kHz. The CLI cannot: each
//! `status` run starts a process, creates an iceoryx2 node, opens three services and waits
//! 150 ms for the diagnostics and event history, so it manages a few calls per second. This
//! poller attaches once (as the supervisor does, a `ClientNode` with a 4096-sample state
//! buffer, the diagnostics and the events) and then, every period on an absolute grid, drains
//! what arrived and builds and encodes the same `pneuma_supervisor::status::StatusReport` as
//! `status --json`. It counts what a soak needs: polls, late polls, gaps in the cycle numbers
//! it received, faults and states seen; and writes them as JSON at the end (SIGINT/SIGTERM, the
//! daemon gone for `--daemon-gone-s`, or `--duration`).
//!
//! Run: `cargo run --release -p pneuma-tests --example soak_status_poller -- --axis soak
//! --summary-json poller.json`.

use std::collections::BTreeSet;
use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant};

use anyhow::Context;
use clap::Parser;
use pneuma_supervisor::status::StatusReport;
use shm_schema::{AxisName, ClientNode, EventRecord, ShmError};

/// Poll the daemon's status at a fixed rate (as `pneuma-supervisor status --json` reads it) and
/// report polls, late polls, cycle gaps and faults as JSON.
#[derive(Parser, Debug)]
#[command(version)]
struct Args {
    /// Axis whose services are read (pneuma/<axis>/v2/...).
    #[arg(long, default_value = "axis0")]
    axis: String,
    /// Poll rate, Hz.
    #[arg(long, default_value_t = 1000.0)]
    rate_hz: f64,
    /// Give up when no daemon appears within this many seconds.
    #[arg(long, default_value_t = 30.0)]
    wait_s: f64,
    /// Stop when the daemon has published nothing for this many seconds (after it was seen).
    #[arg(long, default_value_t = 3.0)]
    daemon_gone_s: f64,
    /// Stop after this many seconds of polling (default: until SIGINT/SIGTERM or the daemon goes).
    #[arg(long)]
    duration_s: Option<f64>,
    /// Write the summary JSON here (it is also printed as one line on stdout).
    #[arg(long)]
    summary_json: Option<PathBuf>,
}

static STOP: AtomicBool = AtomicBool::new(false);

extern "C" fn on_signal(_signal: libc::c_int) {
    STOP.store(true, Ordering::SeqCst);
}

/// Counters of one poller run. Durations in us.
#[derive(Debug, Default, serde::Serialize)]
struct PollerSummary {
    axis: String,
    rate_hz: f64,
    /// Polls done (each one a StatusReport built and encoded as JSON).
    polls: u64,
    /// Polls that started more than one period after their grid time (the grid is then skipped
    /// forward, as the daemon's skip-missed policy does).
    late_polls: u64,
    /// Grid slots skipped by late polls.
    skipped_polls: u64,
    /// Largest lateness of a poll behind its grid time, us.
    max_poll_lateness_us: f64,
    /// Polls that found no new state sample (the daemon publishes at its own rate).
    polls_without_new_sample: u64,
    /// State samples received.
    state_samples: u64,
    /// Cycle-number jumps > 1 between consecutive received samples, and the cycles they skip.
    state_gaps: u64,
    state_cycles_missing: u64,
    /// Diagnostics records and events received.
    diagnostics: u64,
    events: u64,
    /// Every machine state and fault name that the reports showed.
    states_seen: BTreeSet<String>,
    faults_seen: BTreeSet<String>,
    /// Bytes of the last status JSON.
    last_report_bytes: usize,
    /// The last report's cycle and the daemon-side state discards it showed.
    last_cycle: u64,
    state_samples_discarded_by_daemon: u64,
    /// Wall time polled, s.
    duration_s: f64,
    /// Why the poller stopped.
    stop_reason: String,
}

fn attach(axis: &AxisName, wait: Duration) -> anyhow::Result<ClientNode> {
    let deadline = Instant::now() + wait;
    loop {
        match ClientNode::new(axis, "soak-poller") {
            Ok(client) => match client.open_state(4096) {
                Ok(_) => return Ok(client),
                Err(ShmError::DaemonNotRunning { .. }) if Instant::now() < deadline => {}
                Err(error) => return Err(error).context("opening the state service"),
            },
            Err(error) => return Err(error).context("creating the iceoryx2 client node"),
        }
        if STOP.load(Ordering::SeqCst) {
            anyhow::bail!("stopped while waiting for the daemon");
        }
        std::thread::sleep(Duration::from_millis(50));
    }
}

/// Bad arguments, named: exit code 2.
fn check_args(args: &Args) -> Result<AxisName, String> {
    if !(args.rate_hz.is_finite() && args.rate_hz > 0.0 && args.rate_hz <= 100_000.0) {
        return Err(format!(
            "--rate-hz: must be in (0, 100000], got {}",
            args.rate_hz
        ));
    }
    if !(args.wait_s.is_finite() && args.wait_s >= 0.0) {
        return Err(format!("--wait-s: must be >= 0, got {}", args.wait_s));
    }
    if !(args.daemon_gone_s.is_finite() && args.daemon_gone_s > 0.0) {
        return Err(format!(
            "--daemon-gone-s: must be > 0, got {}",
            args.daemon_gone_s
        ));
    }
    args.axis
        .parse()
        .map_err(|error| format!("--axis: {error}"))
}

fn run(args: &Args, axis: AxisName) -> anyhow::Result<PollerSummary> {
    let client = attach(&axis, Duration::from_secs_f64(args.wait_s))?;
    let state = client.open_state(4096).context("opening state")?;
    let diagnostics = client.open_diagnostics().context("opening diagnostics")?;
    let events = client.open_events().context("opening events")?;
    tracing::info!(axis = %args.axis, rate_hz = args.rate_hz, "attached; polling");

    let period = Duration::from_secs_f64(1.0 / args.rate_hz);
    let mut summary = PollerSummary {
        axis: args.axis.clone(),
        rate_hz: args.rate_hz,
        ..PollerSummary::default()
    };
    let (mut last_sample, mut last_diagnostics) = (None, None);
    let mut recent_events: Vec<EventRecord> = Vec::with_capacity(8);
    let start = Instant::now();
    let mut last_new_sample = start;
    let mut next = start + period;
    summary.stop_reason = loop {
        if STOP.load(Ordering::SeqCst) {
            break "signal".to_owned();
        }
        if let Some(limit) = args.duration_s {
            if start.elapsed().as_secs_f64() >= limit {
                break "duration".to_owned();
            }
        }
        let now = Instant::now();
        if now < next {
            std::thread::sleep(next - now);
        }
        let lateness = Instant::now().saturating_duration_since(next);
        summary.max_poll_lateness_us = summary
            .max_poll_lateness_us
            .max(lateness.as_secs_f64() * 1e6);
        if lateness > period {
            summary.late_polls += 1;
            let behind = (lateness.as_nanos() / period.as_nanos()) as u32;
            summary.skipped_polls += u64::from(behind);
            next += period * behind;
        }
        next += period;

        let mut new_sample = false;
        while let Some(sample) = state.receive().context("receiving state")? {
            if let Some(previous) = &last_sample {
                let previous: &shm_schema::StateSample = previous;
                if sample.cycle > previous.cycle + 1 {
                    summary.state_gaps += 1;
                    summary.state_cycles_missing += sample.cycle - previous.cycle - 1;
                }
            }
            summary.state_samples += 1;
            last_sample = Some(sample);
            new_sample = true;
        }
        while let Some(record) = diagnostics.receive().context("receiving diagnostics")? {
            summary.diagnostics += 1;
            last_diagnostics = Some(record);
        }
        while let Some(event) = events.receive().context("receiving events")? {
            summary.events += 1;
            if recent_events.len() == 5 {
                recent_events.remove(0);
            }
            recent_events.push(event);
        }
        if new_sample {
            last_new_sample = Instant::now();
        } else {
            summary.polls_without_new_sample += 1;
            if last_new_sample.elapsed().as_secs_f64() > args.daemon_gone_s {
                break "daemon gone".to_owned();
            }
        }
        if let Some(sample) = &last_sample {
            let report = StatusReport::new(
                &args.axis,
                sample,
                last_diagnostics.as_ref(),
                &recent_events,
            );
            let text = serde_json::to_string(&report).context("encoding the status")?;
            summary.last_report_bytes = text.len();
            summary.last_cycle = report.cycle;
            if let Some(latency) = &report.latency {
                summary.state_samples_discarded_by_daemon = latency.state_samples_discarded;
            }
            if !summary.states_seen.contains(&report.state) {
                summary.states_seen.insert(report.state.clone());
            }
            for fault in report.faults {
                summary.faults_seen.insert(fault);
            }
        }
        summary.polls += 1;
    };
    summary.duration_s = start.elapsed().as_secs_f64();
    Ok(summary)
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| "info,iceoryx2_bb_loggers=error".into()),
        )
        .init();
    let args = Args::parse();
    // SAFETY: installing an async-signal-safe handler (one atomic store).
    unsafe {
        libc::signal(libc::SIGINT, on_signal as *const () as libc::sighandler_t);
        libc::signal(libc::SIGTERM, on_signal as *const () as libc::sighandler_t);
    }
    let axis = match check_args(&args) {
        Ok(axis) => axis,
        Err(problem) => {
            eprintln!("soak_status_poller: {problem}");
            return ExitCode::from(2);
        }
    };
    let summary = match run(&args, axis) {
        Ok(summary) => summary,
        Err(error) => {
            eprintln!("soak_status_poller: {error:#}");
            return ExitCode::FAILURE;
        }
    };
    let text = match serde_json::to_string(&summary) {
        Ok(text) => text,
        Err(error) => {
            eprintln!("soak_status_poller: encoding the summary: {error}");
            return ExitCode::FAILURE;
        }
    };
    println!("{text}");
    if let Some(path) = &args.summary_json {
        if let Err(error) = std::fs::write(path, &text) {
            eprintln!("soak_status_poller: writing {}: {error}", path.display());
            return ExitCode::FAILURE;
        }
    }
    ExitCode::SUCCESS
}
