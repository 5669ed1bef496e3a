//! `pneuma-logger record`: attach to an axis and write every state sample, diagnostics record
//! and event to MCAP until the duration is over or SIGINT/SIGTERM arrives.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use serde::Serialize;
use shm_schema::monotonic_now_ns;
use shm_schema::{
    wait_for_daemon, AxisName, ClientNode, DiagnosticsSubscriber, EventSubscriber, InputSubscriber,
    KeyframeMessage, KeyframeSubscriber, ShmError, StateReadyListener, StateSample,
    StateSubscriber,
};

use crate::gaps::{GapCounter, GapStats, Observation};
use crate::mcap_sink::{ChannelKind, McapSink, SegmentSummary, SinkOptions};

/// What to record and how.
#[derive(Debug, Clone)]
pub struct RecordOptions {
    /// Axis to attach to.
    pub axis: AxisName,
    /// First output file (rotated files get `.1`, `.2`, ... before the extension).
    pub out: PathBuf,
    /// Stop after this long (from the moment the daemon was found).
    pub duration: Option<Duration>,
    /// MCAP writing and rotation.
    pub sink: SinkOptions,
    /// State buffer of the subscription [samples]; at 1 kHz, 4096 bridges a 4 s stall.
    pub state_buffer: usize,
    /// Sleep between polls when nothing arrived.
    pub poll_interval: Duration,
    /// Give up when no daemon appears within this long (None: wait until stopped).
    pub wait_for_daemon: Option<Duration>,
}

/// Publish-to-receive latency histogram, 1 us buckets up to 20 ms.
#[derive(Debug, Clone)]
pub struct LatencyHistogram {
    buckets: Vec<u64>,
    overflow: u64,
    count: u64,
    max_ns: u64,
}

impl Default for LatencyHistogram {
    fn default() -> Self {
        Self {
            buckets: vec![0; 20_000],
            overflow: 0,
            count: 0,
            max_ns: 0,
        }
    }
}

impl LatencyHistogram {
    /// Adds one latency [ns].
    pub fn record(&mut self, latency_ns: u64) {
        match self.buckets.get_mut((latency_ns / 1000) as usize) {
            Some(bucket) => *bucket += 1,
            None => self.overflow += 1,
        }
        self.count += 1;
        self.max_ns = self.max_ns.max(latency_ns);
    }

    /// Upper edge of the bucket holding the `quantile` [us] (None without samples).
    pub fn quantile_us(&self, quantile: f64) -> Option<u64> {
        if self.count == 0 {
            return None;
        }
        let target = ((quantile.clamp(0.0, 1.0) * self.count as f64).ceil() as u64).max(1);
        let mut seen = 0;
        for (index, bucket) in self.buckets.iter().enumerate() {
            seen += bucket;
            if seen >= target {
                return Some(index as u64 + 1);
            }
        }
        Some(self.max_ns.div_ceil(1000))
    }
}

/// What a recording did, printed at exit.
#[derive(Debug, Clone, Serialize)]
pub struct RecordSummary {
    /// Axis recorded.
    pub axis: String,
    /// State samples written.
    pub samples: u64,
    /// Gap statistics of the cycle numbers.
    pub gaps: GapStats,
    /// Diagnostics records written.
    pub diagnostics: u64,
    /// Events written.
    pub events: u64,
    /// Loop-input records written (one per cycle; docs/replay.md).
    pub inputs: u64,
    /// Keyframes written.
    pub keyframes: u64,
    /// Bytes written over all files.
    pub bytes: u64,
    /// Recording time [s].
    pub duration_s: f64,
    /// Files written.
    pub files: Vec<SegmentSummary>,
    /// Publish-to-receive latency, median [us] (upper bucket edge).
    pub latency_p50_us: Option<u64>,
    /// Publish-to-receive latency, 99th percentile [us].
    pub latency_p99_us: Option<u64>,
    /// Largest publish-to-receive latency [us].
    pub latency_max_us: u64,
    /// Most state samples written in one batch (one every 10 ms; more: how far the writer fell
    /// behind).
    pub max_backlog: u64,
}

impl RecordSummary {
    /// The human-readable summary.
    pub fn to_text(&self) -> String {
        let files: Vec<String> = self
            .files
            .iter()
            .map(|f| f.path.display().to_string())
            .collect();
        format!(
            "recorded axis {}: {} samples, {} gaps ({} missing cycles, {} restarts), {} diagnostics, {} events, {} inputs, {} keyframes, {} bytes in {:.2} s; files: {}\n\
             latency publish->receive p50 {} us, p99 {} us, max {} us; max backlog {} samples",
            self.axis,
            self.samples,
            self.gaps.gaps,
            self.gaps.missing_cycles,
            self.gaps.restarts,
            self.diagnostics,
            self.events,
            self.inputs,
            self.keyframes,
            self.bytes,
            self.duration_s,
            files.join(", "),
            self.latency_p50_us.map_or("-".into(), |v| v.to_string()),
            self.latency_p99_us.map_or("-".into(), |v| v.to_string()),
            self.latency_max_us,
            self.max_backlog,
        )
    }
}

/// Reports gaps at most once a second (a logger that falls behind would otherwise flood its
/// own log): the first gap at once, then a sum per second.
#[derive(Debug, Default)]
struct GapReporter {
    gaps: u64,
    missing: u64,
    last_report: Option<Instant>,
}

impl GapReporter {
    fn note(&mut self, cycle: u64, missing: u64) {
        if self.last_report.is_none() {
            tracing::warn!(cycle, missing, "gap in the cycle numbers");
            self.last_report = Some(Instant::now());
        } else {
            self.gaps += 1;
            self.missing += missing;
        }
    }

    fn flush_if_due(&mut self) {
        if self.gaps > 0
            && self
                .last_report
                .is_some_and(|at| at.elapsed() >= Duration::from_secs(1))
        {
            tracing::warn!(
                gaps = self.gaps,
                missing = self.missing,
                "more gaps in the cycle numbers"
            );
            (self.gaps, self.missing) = (0, 0);
            self.last_report = Some(Instant::now());
        }
    }
}

fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// The subscriptions of a recording.
struct Subscriptions {
    state: StateSubscriber,
    diagnostics: DiagnosticsSubscriber,
    events: EventSubscriber,
    /// `None`: the log will not be replayable (no subscriber slot left, see the warning).
    inputs: Option<InputSubscriber>,
    keyframes: Option<KeyframeSubscriber>,
}

/// A replay service's subscription, or `None` with a warning when it cannot be had (its
/// subscriber slots are taken: [`shm_schema::node::REPLAY_SUBSCRIBERS_MAX`]); a service not
/// created yet is waited for like the others.
fn optional<T>(service: &str, opened: Result<T, ShmError>) -> Result<Option<T>, ShmError> {
    match opened {
        Ok(subscription) => Ok(Some(subscription)),
        Err(error @ ShmError::DaemonNotRunning { .. }) => Err(error),
        Err(error) => {
            tracing::warn!(%error, "recording without the {service} service: this log will not be replayable (docs/replay.md)");
            Ok(None)
        }
    }
}

fn open_all(client: &ClientNode, options: &RecordOptions) -> Result<Subscriptions, ShmError> {
    Ok(Subscriptions {
        state: client.open_state(options.state_buffer)?,
        diagnostics: client.open_diagnostics()?,
        events: client.open_events()?,
        inputs: optional("inputs", client.open_inputs(options.state_buffer))?,
        keyframes: optional("keyframes", client.open_keyframes())?,
    })
}

/// Waits for the daemon's services; `Ok(None)` when stopped or the wait timed out.
fn attach(
    client: &ClientNode,
    options: &RecordOptions,
    stop: &AtomicBool,
) -> anyhow::Result<Option<Subscriptions>> {
    wait_for_daemon(|| open_all(client, options), stop, options.wait_for_daemon)
        .context("attaching to the daemon's services")
}

/// Capacity of the hand-over queue from the state receiver thread to the writer [samples]: 16 s
/// at 1 kHz, about 3.8 MB, allocated when the recording starts.
const HANDOVER_CAPACITY: usize = 16_384;

/// How often the writer takes the received samples and drains the other subscriptions:
/// 10 cycles at 1 kHz (the queue holds 16 s, the `inputs` buffer 2 s).
const WRITE_INTERVAL: Duration = Duration::from_millis(10);

/// What the state receiver thread measured.
struct ReceiverOutcome {
    /// Daemon sample time -> receipt, in this thread.
    latency: LatencyHistogram,
    /// Samples the writer had no room for (the queue was full).
    dropped: u64,
}

/// The state receiver thread: drains the subscription into `queue` until `receiving` is
/// cleared; when nothing came it waits on the daemon's `state_ready` event (`ready`) or, without
/// one, sleeps `poll`. So the receive latency is bounded by `poll` (with the event: the wake-up
/// after the daemon's publish), not by the writer's compression or file rotation. Keeps
/// `publisher_connected` current.
fn receive_state(
    state: &StateSubscriber,
    mut ready: Option<&StateReadyListener>,
    queue: std::sync::mpsc::SyncSender<StateSample>,
    poll: Duration,
    receiving: &AtomicBool,
    publisher_connected: &AtomicBool,
) -> anyhow::Result<ReceiverOutcome> {
    let mut outcome = ReceiverOutcome {
        latency: LatencyHistogram::default(),
        dropped: 0,
    };
    while receiving.load(Ordering::Relaxed) {
        let mut drained = false;
        while let Some(sample) = state.receive().context("receiving state")? {
            let received_ns = monotonic_now_ns();
            outcome
                .latency
                .record(received_ns.saturating_sub(sample.monotonic_ns));
            drained = true;
            match queue.try_send(sample) {
                Ok(()) => {}
                Err(std::sync::mpsc::TrySendError::Full(_)) => outcome.dropped += 1,
                Err(std::sync::mpsc::TrySendError::Disconnected(_)) => return Ok(outcome),
            }
        }
        if !drained {
            publisher_connected.store(state.publisher_connected(), Ordering::Relaxed);
            // woken by the daemon's notification, or after `poll` at the latest; a failed wait
            // costs only the wake-up: poll from then on
            match ready.map(|listener| listener.wait(poll)) {
                Some(Ok(_)) => {}
                Some(Err(error)) => {
                    tracing::warn!(%error, "state_ready wait failed: polling for state samples");
                    ready = None;
                }
                None => std::thread::sleep(poll),
            }
        }
    }
    Ok(outcome)
}

/// Writes one received state sample, counting gaps.
fn write_state(
    sink: &mut McapSink,
    gaps: &mut GapCounter,
    gap_reporter: &mut GapReporter,
    sample: StateSample,
) -> anyhow::Result<()> {
    match gaps.observe(sample.cycle) {
        Observation::InOrder => {}
        Observation::Gap { missing } => gap_reporter.note(sample.cycle, missing),
        Observation::Restart => tracing::warn!(
            cycle = sample.cycle,
            "cycle number went back: daemon restarted"
        ),
    }
    sink.write(
        ChannelKind::State,
        sample.cycle as u32,
        wall_clock_ns(),
        sample.monotonic_ns,
        &sample,
    )?;
    Ok(())
}

/// Records until the duration is over or `stop` is set. Errors only on setup or write failure.
/// The state samples are received in a thread of their own ([`receive_state`]) and written here.
pub fn record(options: &RecordOptions, stop: &AtomicBool) -> anyhow::Result<RecordSummary> {
    let client =
        ClientNode::new(&options.axis, "logger").context("creating the logger's iceoryx2 node")?;
    let Some(Subscriptions {
        state,
        diagnostics,
        events,
        inputs,
        keyframes,
    }) = attach(&client, options, stop)?
    else {
        anyhow::bail!(
            "daemon not running on axis {} (gave up waiting)",
            options.axis
        );
    };
    let mut sink = McapSink::create(&options.out, options.axis.as_str(), options.sink)
        .with_context(|| format!("creating {}", options.out.display()))?;
    tracing::info!(axis = %options.axis, out = %options.out.display(), "recording");

    let started = Instant::now();
    let mut gaps = GapCounter::default();
    let (mut diagnostics_written, mut events_written, mut max_backlog) = (0u64, 0u64, 0u64);
    let (mut inputs_written, mut keyframes_written) = (0u64, 0u64);
    let mut gap_reporter = GapReporter::default();
    let mut daemon_gone_reported = false;
    let mut last_sample_at = Instant::now();
    // the daemon's wake-up for new state samples; without it (an older daemon) the receiver polls
    let ready = match client.open_state_ready() {
        Ok(listener) => Some(listener),
        Err(error) => {
            tracing::info!(%error, "no state_ready event: polling for state samples");
            None
        }
    };
    let receiving = AtomicBool::new(true);
    let publisher_connected = AtomicBool::new(true);
    let (queue, received) = std::sync::mpsc::sync_channel::<StateSample>(HANDOVER_CAPACITY);
    let receiver_outcome = std::thread::scope(|scope| -> anyhow::Result<ReceiverOutcome> {
        let receiver = std::thread::Builder::new()
            .name("state-receiver".into())
            .spawn_scoped(scope, || {
                receive_state(
                    &state,
                    ready.as_ref(),
                    queue,
                    options.poll_interval,
                    &receiving,
                    &publisher_connected,
                )
            })
            .context("starting the state receiver thread")?;
        let written = (|| -> anyhow::Result<()> {
            loop {
                if stop.load(Ordering::Relaxed)
                    || options
                        .duration
                        .is_some_and(|limit| started.elapsed() >= limit)
                {
                    return Ok(());
                }
                // the writer takes what the receiver handed over every WRITE_INTERVAL (it
                // needs no low latency; waking per sample would cost a context switch per
                // cycle); the receiver thread keeps receiving while a chunk is compressed or a
                // file rotated
                std::thread::sleep(WRITE_INTERVAL);
                let mut drained = 0u64;
                loop {
                    match received.try_recv() {
                        Ok(next) => {
                            write_state(&mut sink, &mut gaps, &mut gap_reporter, next)?;
                            drained += 1;
                        }
                        Err(std::sync::mpsc::TryRecvError::Empty) => break,
                        // the receiver ended: its error is returned below
                        Err(std::sync::mpsc::TryRecvError::Disconnected) => return Ok(()),
                    }
                }
                while let Some(record) = diagnostics.receive().context("receiving diagnostics")? {
                    sink.write(
                        ChannelKind::Diagnostics,
                        record.cycle as u32,
                        wall_clock_ns(),
                        record.monotonic_ns,
                        &record,
                    )?;
                    diagnostics_written += 1;
                }
                while let Some(event) = events.receive().context("receiving events")? {
                    sink.write(
                        ChannelKind::Events,
                        event.sequence as u32,
                        wall_clock_ns(),
                        event.monotonic_ns,
                        &event,
                    )?;
                    events_written += 1;
                }
                while let Some(input) = inputs
                    .as_ref()
                    .map_or(Ok(None), |inputs| inputs.receive())
                    .context("receiving inputs")?
                {
                    sink.write(
                        ChannelKind::Inputs,
                        input.sequence as u32,
                        wall_clock_ns(),
                        input.sequence,
                        &input,
                    )?;
                    inputs_written += 1;
                }
                while let Some(keyframe) = keyframes
                    .as_ref()
                    .map_or(Ok(None), |keyframes| keyframes.receive())
                    .context("receiving keyframes")?
                {
                    let message = KeyframeMessage::of(&keyframe);
                    let now = wall_clock_ns();
                    sink.write_config_once(&message.config_toml, now)?;
                    sink.write(
                        ChannelKind::Keyframes,
                        keyframe.sequence as u32,
                        now,
                        keyframe.sequence,
                        &message,
                    )?;
                    keyframes_written += 1;
                }
                gap_reporter.flush_if_due();
                max_backlog = max_backlog.max(drained);
                if drained > 0 {
                    last_sample_at = Instant::now();
                    daemon_gone_reported = false;
                } else {
                    if !daemon_gone_reported
                        && last_sample_at.elapsed() > Duration::from_secs(1)
                        && !publisher_connected.load(Ordering::Relaxed)
                    {
                        tracing::warn!(
                            "daemon gone; waiting for it to come back (recording continues)"
                        );
                        daemon_gone_reported = true;
                    }
                    sink.rotate_if_due(Instant::now())?;
                }
            }
        })();
        receiving.store(false, Ordering::Relaxed);
        let outcome = receiver
            .join()
            .map_err(|_| anyhow::anyhow!("the state receiver thread panicked"))?;
        // what the receiver had handed over before it stopped
        while let Ok(next) = received.try_recv() {
            write_state(&mut sink, &mut gaps, &mut gap_reporter, next)?;
        }
        written?;
        outcome
    })?;
    if receiver_outcome.dropped > 0 {
        tracing::warn!(
            dropped = receiver_outcome.dropped,
            "the writer fell {HANDOVER_CAPACITY} samples behind: samples dropped (counted as gaps)"
        );
    }
    let latency = receiver_outcome.latency;
    let duration_s = started.elapsed().as_secs_f64();
    let bytes_before_close = sink.bytes_written();
    let files = sink.finish().context("closing the MCAP file")?;
    let bytes = files
        .iter()
        .map(|f| f.bytes)
        .sum::<u64>()
        .max(bytes_before_close);
    let gap_stats = gaps.stats();
    Ok(RecordSummary {
        axis: options.axis.to_string(),
        samples: gap_stats.samples,
        gaps: gap_stats,
        diagnostics: diagnostics_written,
        events: events_written,
        inputs: inputs_written,
        keyframes: keyframes_written,
        bytes,
        duration_s,
        files,
        latency_p50_us: latency.quantile_us(0.5),
        latency_p99_us: latency.quantile_us(0.99),
        latency_max_us: latency.max_ns.div_ceil(1000),
        max_backlog,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_quantiles() {
        let mut histogram = LatencyHistogram::default();
        for latency_ns in (1..=100).map(|i| i * 1000 - 500) {
            histogram.record(latency_ns);
        }
        assert_eq!(histogram.quantile_us(0.5), Some(50));
        assert_eq!(histogram.quantile_us(0.99), Some(99));
        histogram.record(50_000_000);
        assert_eq!(histogram.quantile_us(1.0), Some(50_000));
    }
}
