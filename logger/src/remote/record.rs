//! `pneuma-logger record --remote ENDPOINT`: the same recording as `record`, from a bridge's
//! zenoh keys instead of shared memory (docs/remote.md). It writes the state, diagnostics and
//! events channels with the local log's topics and schemas (the `seq` of the envelope is taken
//! off), so `export`, `plot` and Foxglove read it as a local log; it has no inputs or
//! keyframes (they do not leave the machine: a remote log is not replayable). Gaps are counted
//! in the bridge's `seq` per key: zero on a healthy link; a cut link shows as one gap of the
//! messages published meanwhile, a restarted bridge as a restart.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::time::{Duration, Instant, SystemTime, UNIX_EPOCH};

use anyhow::Context;
use serde::Serialize;
use shm_schema::{Diagnostics, EventRecord, StateSample};
use zenoh::Wait;

use crate::gaps::{GapStats, Observation};
use crate::mcap_sink::{ChannelKind, McapSink, SegmentSummary, SinkOptions};
use crate::remote::inbox::{Inbox, Received};
use crate::remote::session::SessionOptions;
use crate::remote::wire::Keys;

/// Messages a subscription queues between two drains (the writer drains every millisecond).
/// When the writer falls behind (a slow disk) the oldest queued message is dropped, so zenoh's
/// receive task never waits for the writer; a drop shows as a gap in the bridge's `seq`.
pub const QUEUE: usize = 16_384;

/// What to record and from where.
#[derive(Debug, Clone)]
pub struct RemoteRecordOptions {
    /// The session (client mode, the endpoint to connect to, authentication).
    pub session: SessionOptions,
    /// The axis's keys.
    pub keys: Keys,
    /// The axis (the MCAP topics' name).
    pub axis: String,
    /// First output file.
    pub out: PathBuf,
    /// Stop after this long from the first state message.
    pub duration: Option<Duration>,
    /// MCAP writing and rotation.
    pub sink: SinkOptions,
    /// Give up when no state message arrives within this long (None: wait until stopped).
    pub wait: Option<Duration>,
}

/// No state message within the wait: the bridge is not publishing, or not reachable.
#[derive(Debug, thiserror::Error)]
#[error("no state message on {key} within {wait:?} (is the bridge's [zenoh] side enabled, the endpoint right, the user allowed?)")]
pub struct NoMessages {
    /// The state key.
    pub key: String,
    /// The wait.
    pub wait: Duration,
}

/// Gaps and counts of one key.
#[derive(Debug, Clone, Default, Serialize)]
pub struct KeyCounts {
    /// Messages received and written.
    pub messages: u64,
    /// Gaps in the bridge's `seq` (messages lost on the way or while the link was down).
    pub gaps: GapStats,
    /// Messages that did not decode as the schema says (not written).
    pub undecodable: u64,
}

/// What a remote recording did, printed at exit.
#[derive(Debug, Clone, Serialize)]
pub struct RemoteRecordSummary {
    /// `pneuma/<site>/<axis>`.
    pub keys: String,
    /// The endpoints connected to.
    pub endpoints: Vec<String>,
    /// The state key.
    pub state: KeyCounts,
    /// The diagnostics key.
    pub diagnostics: KeyCounts,
    /// The events key.
    pub events: KeyCounts,
    /// Gaps in the daemon's cycle numbers of the state received: with the bridge's decimation
    /// these are expected (`state.gaps` is what was lost).
    pub cycle_first: Option<u64>,
    /// The last cycle received.
    pub cycle_last: Option<u64>,
    /// Bytes written over all files.
    pub bytes: u64,
    /// Recording time [s].
    pub duration_s: f64,
    /// Files written.
    pub files: Vec<SegmentSummary>,
}

impl RemoteRecordSummary {
    /// The human-readable summary.
    pub fn to_text(&self) -> String {
        let files: Vec<String> = self
            .files
            .iter()
            .map(|f| f.path.display().to_string())
            .collect();
        format!(
            "recorded {} from {}: {} state messages ({} gaps, {} missing, {} bridge restarts), {} diagnostics ({} gaps), {} events ({} gaps), {} undecodable (not written), cycles {}..{}, {} bytes in {:.2} s; files: {}",
            self.keys,
            self.endpoints.join(", "),
            self.state.messages,
            self.state.gaps.gaps,
            self.state.gaps.missing_cycles,
            self.state.gaps.restarts,
            self.diagnostics.messages,
            self.diagnostics.gaps.gaps,
            self.events.messages,
            self.events.gaps.gaps,
            self.state.undecodable + self.diagnostics.undecodable + self.events.undecodable,
            self.cycle_first.map_or("-".into(), |c| c.to_string()),
            self.cycle_last.map_or("-".into(), |c| c.to_string()),
            self.bytes,
            self.duration_s,
            files.join(", "),
        )
    }
}

fn wall_clock_ns() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos() as u64)
}

/// One key's subscription and counts.
struct Channel {
    inbox: Inbox,
    counts: KeyCounts,
    kind: ChannelKind,
}

impl Channel {
    fn open(session: &zenoh::Session, key: String, kind: ChannelKind) -> anyhow::Result<Self> {
        Ok(Self {
            inbox: Inbox::open(session, key, QUEUE)?,
            counts: KeyCounts::default(),
            kind,
        })
    }

    /// Writes every queued message of type `T` (stamped by `stamp`); returns the messages.
    fn drain<T>(
        &mut self,
        sink: &mut McapSink,
        stamp: impl Fn(&T) -> u64,
        mut each: impl FnMut(&T),
    ) -> anyhow::Result<u64>
    where
        T: serde::de::DeserializeOwned + Serialize,
    {
        let mut written = 0;
        while let Some(received) = self.inbox.try_next::<T>() {
            let Received::Message {
                envelope,
                observation,
            } = received
            else {
                self.counts.undecodable += 1;
                continue;
            };
            let key = self.inbox.key();
            match observation {
                Observation::Gap { missing } => {
                    tracing::warn!(
                        key,
                        seq = envelope.seq,
                        missing,
                        "gap in the bridge's sequence"
                    );
                }
                Observation::Restart => {
                    tracing::warn!(key, seq = envelope.seq, "the bridge restarted");
                }
                Observation::InOrder => {}
            }
            each(&envelope.message);
            sink.write(
                self.kind,
                envelope.seq as u32,
                wall_clock_ns(),
                stamp(&envelope.message),
                &envelope.message,
            )?;
            self.counts.messages += 1;
            written += 1;
        }
        Ok(written)
    }

    fn counts(&self) -> KeyCounts {
        KeyCounts {
            gaps: self.inbox.gaps(),
            ..self.counts.clone()
        }
    }
}

/// Records until `stop` is set or the duration is over.
pub fn record_remote(
    options: &RemoteRecordOptions,
    stop: &AtomicBool,
) -> anyhow::Result<RemoteRecordSummary> {
    let session = options.session.open()?;
    let mut state = Channel::open(&session, options.keys.state(), ChannelKind::State)?;
    let mut diagnostics = Channel::open(
        &session,
        options.keys.diagnostics(),
        ChannelKind::Diagnostics,
    )?;
    let mut events = Channel::open(&session, options.keys.events(), ChannelKind::Events)?;
    let mut sink = McapSink::create(&options.out, &options.axis, options.sink)
        .with_context(|| format!("cannot create {}", options.out.display()))?;
    tracing::info!(keys = options.keys.prefix(), endpoints = ?options.session.connect, out = %options.out.display(), "recording remotely");
    let waiting_since = Instant::now();
    let mut started: Option<Instant> = None;
    let (mut cycle_first, mut cycle_last) = (None, None);
    let mut last_progress = Instant::now();
    while !stop.load(Ordering::Relaxed) {
        let got = state.drain::<StateSample>(
            &mut sink,
            |s| s.monotonic_ns,
            |s| {
                cycle_first.get_or_insert(s.cycle);
                cycle_last = Some(s.cycle);
            },
        )? + diagnostics.drain::<Diagnostics>(&mut sink, |d| d.monotonic_ns, |_| {})?
            + events.drain::<EventRecord>(&mut sink, |e| e.monotonic_ns, |_| {})?;
        if started.is_none() && state.counts.messages > 0 {
            started = Some(Instant::now());
        }
        match started {
            None => {
                if let Some(wait) = options.wait.filter(|w| waiting_since.elapsed() > *w) {
                    return Err(NoMessages {
                        key: options.keys.state(),
                        wait,
                    }
                    .into());
                }
            }
            Some(at) => {
                if options.duration.is_some_and(|d| at.elapsed() >= d) {
                    break;
                }
            }
        }
        if last_progress.elapsed() >= Duration::from_secs(5) {
            tracing::info!(
                state = state.counts.messages,
                gaps = state.inbox.gaps().gaps,
                diagnostics = diagnostics.counts.messages,
                events = events.counts.messages,
                "recording"
            );
            last_progress = Instant::now();
        }
        if got == 0 {
            std::thread::sleep(Duration::from_millis(1));
        }
    }
    let duration_s = started.map_or(0.0, |at| at.elapsed().as_secs_f64());
    let files = sink.finish()?;
    let bytes = files.iter().map(|f| f.bytes).sum();
    let _ = session.close().wait();
    Ok(RemoteRecordSummary {
        keys: options.keys.prefix().to_owned(),
        endpoints: options.session.connect.clone(),
        state: state.counts(),
        diagnostics: diagnostics.counts(),
        events: events.counts(),
        cycle_first,
        cycle_last,
        bytes,
        duration_s,
        files,
    })
}
