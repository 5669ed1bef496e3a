//! `shm-anchor`: pneuma's state path against iceoryx2's plain publish-subscribe, side by side in
//! one run (docs/performance.md, "The shm path against iceoryx2's own").
//!
//! The anchor has the layout of iceoryx2's own publish-subscribe benchmark
//! (`benchmarks/publish-subscribe` in the iceoryx2 repository): two threads of one process, two
//! `ipc` services `a2b` and `b2a` of `[u8]` payloads with history 0, a subscriber buffer of 1
//! and safe overflow; A sends, B waits for it and answers, A waits for the answer. iceoryx2
//! reports the mean of the round trip / 2; here the payload is a [`StateSample`]'s size and
//! each forward leg is timed on its own (a `CLOCK_MONOTONIC` stamp in the payload, read on
//! receipt), so percentiles come too.
//!
//! The anchor runs in both of iceoryx2's inter-process flavours, `ipc` (its headline figure) and
//! `ipc_threadsafe` (the one pneuma's services use: ports behind a mutex, so the daemon can
//! build them in one thread and use them in another). The pneuma run is the same, with the forward leg on the daemon's `state` service
//! ([`ShmNode::publish_state`] to a [`ClientNode::open_state`] subscriber with the logger's
//! buffer) and the plain `b2a` as the way back: the two differ in the forward leg only.
//!
//! Both sides wait in one of three ways (`--wait`): spinning on `receive` (iceoryx2's benchmark);
//! asleep on an iceoryx2 event the sender notifies after each send (the anchor: an event service
//! per direction; pneuma: the daemon's `state_ready`, which the logger waits on); or polling
//! every `--poll-us` with a sleep in between, as pneuma's clients did before `state_ready`.

use std::mem::MaybeUninit;
use std::sync::Barrier;
use std::time::{Duration, Instant};

use anyhow::Context;
use shm_schema::iceoryx2::port::listener::Listener;
use shm_schema::iceoryx2::port::notifier::Notifier;
use shm_schema::iceoryx2::port::publisher::Publisher;
use shm_schema::iceoryx2::port::subscriber::Subscriber;
use shm_schema::iceoryx2::prelude::*;
use shm_schema::{monotonic_now_ns, AxisName, ClientNode, ShmNode, ShmNodeOptions, StateSample};

/// A plain `[u8]` publish-subscribe service.
type PubSubFactory<S> =
    shm_schema::iceoryx2::service::port_factory::publish_subscribe::PortFactory<S, [u8], ()>;
/// A plain event service.
type EventFactory<S> = shm_schema::iceoryx2::service::port_factory::event::PortFactory<S>;

/// How the receiving side waits for the next sample.
#[derive(Debug, Clone, Copy, PartialEq, Eq, clap::ValueEnum)]
pub enum Wait {
    /// Spins on `receive` (iceoryx2's benchmark).
    Spin,
    /// Sleeps on an iceoryx2 event until the sender notifies (pneuma: `state_ready`).
    Event,
    /// Sleeps `--poll-us` between receives (pneuma's clients without the event).
    Poll,
}

/// One run's settings.
#[derive(Debug, Clone, Copy)]
pub struct AnchorOptions {
    /// Round trips timed per path.
    pub round_trips: usize,
    /// Round trips before the timed ones (caches, page faults).
    pub warm_up: usize,
    /// How B waits.
    pub wait: Wait,
    /// B's sleep between receives when polling.
    pub poll: Duration,
}

/// The forward legs' one-way latencies and the round trips of one path, ns.
#[derive(Debug, Default)]
pub struct PathTimes {
    pub one_way_ns: Vec<u64>,
    pub round_trip_ns: Vec<u64>,
}

impl PathTimes {
    fn extend(&mut self, run: PathTimes) {
        self.one_way_ns.extend(run.one_way_ns);
        self.round_trip_ns.extend(run.round_trip_ns);
    }

    fn after_warm_up(one_way_ns: Vec<u64>, round_trip_ns: Vec<u64>, warm_up: usize) -> Self {
        Self {
            one_way_ns: one_way_ns.get(warm_up..).unwrap_or_default().to_vec(),
            round_trip_ns: round_trip_ns.get(warm_up..).unwrap_or_default().to_vec(),
        }
    }
}

/// Quantile `q` of sorted `values`, us.
fn quantile_us(sorted: &[u64], q: f64) -> f64 {
    if sorted.is_empty() {
        return f64::NAN;
    }
    let index = ((sorted.len() - 1) as f64 * q).round() as usize;
    sorted[index] as f64 / 1e3
}

/// p50, p99, max and mean of `values`, us.
#[derive(Debug, Clone, Copy)]
pub struct Summary {
    pub p50_us: f64,
    pub p99_us: f64,
    pub max_us: f64,
    pub mean_us: f64,
}

impl Summary {
    fn of(values: &[u64]) -> Self {
        let mut sorted = values.to_vec();
        sorted.sort_unstable();
        let mean_ns = sorted.iter().map(|&v| v as f64).sum::<f64>() / sorted.len().max(1) as f64;
        Self {
            p50_us: quantile_us(&sorted, 0.5),
            p99_us: quantile_us(&sorted, 0.99),
            max_us: quantile_us(&sorted, 1.0),
            mean_us: mean_ns / 1e3,
        }
    }
}

/// The plain iceoryx2 service `name` of `[u8]`, as iceoryx2's benchmark sets it up.
fn plain_service<S: Service>(node: &Node<S>, name: &str) -> anyhow::Result<PubSubFactory<S>> {
    node.service_builder(&ServiceName::new(name).context("service name")?)
        .publish_subscribe::<[u8]>()
        .max_publishers(1)
        .max_subscribers(1)
        .history_size(0)
        .subscriber_max_buffer_size(1)
        .enable_safe_overflow(true)
        .create()
        .with_context(|| format!("create the service {name}"))
}

/// Waits for one sample from `receive` (`None`: nothing yet, or a receive error) the way
/// `options` says; `sleep_on_event` blocks on the sender's event (only called in [`Wait::Event`]).
fn wait_for<T>(
    options: &AnchorOptions,
    mut receive: impl FnMut() -> Option<T>,
    mut sleep_on_event: impl FnMut(),
) -> T {
    loop {
        if let Some(sample) = receive() {
            return sample;
        }
        match options.wait {
            Wait::Spin => std::hint::spin_loop(),
            Wait::Event => sleep_on_event(),
            Wait::Poll => std::thread::sleep(options.poll),
        }
    }
}

/// An event wait's timeout: a lost notification costs at most this.
const EVENT_TIMEOUT: Duration = Duration::from_millis(100);

/// The plain iceoryx2 event service `name` (one notifier, one listener).
fn plain_event<S: Service>(node: &Node<S>, name: &str) -> anyhow::Result<EventFactory<S>> {
    node.service_builder(&ServiceName::new(name).context("service name")?)
        .event()
        .max_notifiers(1)
        .max_listeners(1)
        .create()
        .with_context(|| format!("create the event service {name}"))
}

/// The size of the payloads: a state sample's.
pub const PAYLOAD_BYTES: usize = std::mem::size_of::<StateSample>();

/// B's side of the way back: the plain `b2a` publisher and its event's notifier.
struct Answerer<S: Service> {
    sender: Publisher<S, [u8], ()>,
    notifier: Notifier<S>,
}

impl<S: Service> Answerer<S> {
    fn new(b2a: &PubSubFactory<S>, b2a_ready: &EventFactory<S>) -> anyhow::Result<Self> {
        Ok(Self {
            sender: b2a
                .publisher_builder()
                .initial_max_slice_len(8)
                .create()
                .context("b2a publisher")?,
            notifier: b2a_ready
                .notifier_builder()
                .create()
                .context("b2a notifier")?,
        })
    }

    /// Sends the 8-byte answer (and notifies, in [`Wait::Event`]).
    fn answer(&self, options: &AnchorOptions) -> anyhow::Result<()> {
        self.sender
            .loan_slice_uninit(8)
            .context("loan the answer")?
            .write_from_fn(|_| 0u8)
            .send()
            .context("send the answer")?;
        if options.wait == Wait::Event {
            self.notifier.notify().context("notify b2a")?;
        }
        Ok(())
    }
}

/// A's side of the way back: the plain `b2a` subscriber and its event's listener.
struct AnswerWaiter<S: Service> {
    receiver: Subscriber<S, [u8], ()>,
    woken: Listener<S>,
}

impl<S: Service> AnswerWaiter<S> {
    fn new(b2a: &PubSubFactory<S>, b2a_ready: &EventFactory<S>) -> anyhow::Result<Self> {
        Ok(Self {
            receiver: b2a
                .subscriber_builder()
                .create()
                .context("b2a subscriber")?,
            woken: b2a_ready
                .listener_builder()
                .create()
                .context("b2a listener")?,
        })
    }

    fn wait(&self, options: &AnchorOptions) {
        wait_for(
            options,
            || self.receiver.receive().ok().flatten(),
            || {
                let _ = self.woken.timed_wait(|_| {}, EVENT_TIMEOUT);
            },
        );
    }
}

/// B's loop: `total` times, waits for the forward sample (`receive` gives its one-way
/// latency, ns, when one is there; `sleep` blocks on the forward event), then answers.
fn echo_loop<S: Service>(
    options: &AnchorOptions,
    total: usize,
    mut receive: impl FnMut() -> Option<u64>,
    mut sleep: impl FnMut(),
    answerer: &Answerer<S>,
) -> anyhow::Result<Vec<u64>> {
    let mut one_way = Vec::with_capacity(total);
    for _ in 0..total {
        one_way.push(wait_for(options, &mut receive, &mut sleep));
        answerer.answer(options)?;
    }
    Ok(one_way)
}

/// A's loop: `total` times, `send`s a forward sample and waits for the answer; the round
/// trips, ns.
fn send_loop<S: Service>(
    options: &AnchorOptions,
    total: usize,
    mut send: impl FnMut(u64) -> anyhow::Result<()>,
    waiter: &AnswerWaiter<S>,
) -> anyhow::Result<Vec<u64>> {
    let mut round_trip = Vec::with_capacity(total);
    for cycle in 0..total as u64 {
        let started = Instant::now();
        send(cycle)?;
        waiter.wait(options);
        round_trip.push(started.elapsed().as_nanos() as u64);
    }
    Ok(round_trip)
}

/// The way back of both paths: a plain `b2a` service and its event.
fn way_back<S: Service>(
    node: &Node<S>,
    tag: &str,
) -> anyhow::Result<(PubSubFactory<S>, EventFactory<S>)> {
    Ok((
        plain_service(node, &format!("pneuma-anchor/{tag}/b2a"))?,
        plain_event(node, &format!("pneuma-anchor/{tag}/b2a_ready"))?,
    ))
}

/// The echo thread's outcome joined with A's round trips.
fn joined(
    echo: std::thread::ScopedJoinHandle<'_, anyhow::Result<Vec<u64>>>,
    round_trip: Vec<u64>,
    options: &AnchorOptions,
) -> anyhow::Result<PathTimes> {
    let one_way = echo
        .join()
        .map_err(|_| anyhow::anyhow!("the echo thread panicked"))??;
    Ok(PathTimes::after_warm_up(
        one_way,
        round_trip,
        options.warm_up,
    ))
}

/// The anchor: iceoryx2's publish-subscribe round trip with a `PAYLOAD_BYTES` slice; in
/// [`Wait::Event`] each send is followed by a notify on an event service of its own.
pub fn run_plain<S: Service>(tag: &str, options: &AnchorOptions) -> anyhow::Result<PathTimes> {
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<S>()
        .context("iceoryx2 node")?;
    let a2b = plain_service(&node, &format!("pneuma-anchor/{tag}/a2b"))?;
    let a2b_ready = plain_event(&node, &format!("pneuma-anchor/{tag}/a2b_ready"))?;
    let (b2a, b2a_ready) = way_back(&node, tag)?;
    let total = options.warm_up + options.round_trips;
    let ready = Barrier::new(2);
    std::thread::scope(|scope| {
        let echo = scope.spawn(|| -> anyhow::Result<Vec<u64>> {
            let receiver = a2b
                .subscriber_builder()
                .create()
                .context("a2b subscriber")?;
            let woken = a2b_ready
                .listener_builder()
                .create()
                .context("a2b listener")?;
            let answerer = Answerer::new(&b2a, &b2a_ready)?;
            ready.wait();
            let receive = || {
                let sample = receiver.receive().ok().flatten()?;
                let received_ns = monotonic_now_ns();
                let mut stamp = [0u8; 8];
                stamp.copy_from_slice(&sample.payload()[..8]);
                Some(received_ns.saturating_sub(u64::from_le_bytes(stamp)))
            };
            let sleep = || {
                let _ = woken.timed_wait(|_| {}, EVENT_TIMEOUT);
            };
            echo_loop(options, total, receive, sleep, &answerer)
        });
        let sender = a2b
            .publisher_builder()
            .initial_max_slice_len(PAYLOAD_BYTES)
            .create()
            .context("a2b publisher")?;
        let notifier = a2b_ready
            .notifier_builder()
            .create()
            .context("a2b notifier")?;
        let waiter = AnswerWaiter::new(&b2a, &b2a_ready)?;
        ready.wait();
        let send = |_cycle| -> anyhow::Result<()> {
            let mut sample = sender
                .loan_slice_uninit(PAYLOAD_BYTES)
                .context("loan a sample")?;
            let stamp = monotonic_now_ns().to_le_bytes();
            for (index, byte) in sample.payload_mut().iter_mut().enumerate() {
                *byte = MaybeUninit::new(stamp.get(index).copied().unwrap_or(0));
            }
            // SAFETY: every byte was written just above
            unsafe { sample.assume_init() }
                .send()
                .context("send a sample")?;
            if options.wait == Wait::Event {
                notifier.notify().context("notify a2b")?;
            }
            Ok(())
        };
        let round_trip = send_loop(options, total, send, &waiter)?;
        joined(echo, round_trip, options)
    })
}

/// pneuma's path: the forward leg on the daemon's `state` service (woken by its `state_ready`
/// event in [`Wait::Event`]), the way back on a plain `b2a` as in [`run_plain`].
pub fn run_pneuma(tag: &str, options: &AnchorOptions) -> anyhow::Result<PathTimes> {
    let axis = AxisName::new(&format!("anchor{}{tag}", std::process::id())).context("axis")?;
    let mut daemon = ShmNode::create(&axis, &ShmNodeOptions::default())?;
    let node = NodeBuilder::new()
        .signal_handling_mode(SignalHandlingMode::Disabled)
        .create::<ipc::Service>()
        .context("iceoryx2 node")?;
    let (b2a, b2a_ready) = way_back(&node, &format!("{tag}-pneuma"))?;
    let total = options.warm_up + options.round_trips;
    let ready = Barrier::new(2);
    std::thread::scope(|scope| {
        let echo = scope.spawn(|| -> anyhow::Result<Vec<u64>> {
            let client = ClientNode::new(&axis, "anchor")?;
            // the logger's buffer and wake-up
            let receiver = client.open_state(4096)?;
            let woken = client.open_state_ready()?;
            let answerer = Answerer::new(&b2a, &b2a_ready)?;
            ready.wait();
            let receive = || {
                let sample = receiver.receive().ok().flatten()?;
                Some(monotonic_now_ns().saturating_sub(sample.monotonic_ns))
            };
            let sleep = || {
                let _ = woken.wait(EVENT_TIMEOUT);
            };
            echo_loop(options, total, receive, sleep, &answerer)
        });
        let waiter = AnswerWaiter::new(&b2a, &b2a_ready)?;
        ready.wait();
        let send = |cycle| -> anyhow::Result<()> {
            daemon.publish_state(&StateSample {
                cycle,
                monotonic_ns: monotonic_now_ns(),
                ..StateSample::default()
            });
            if options.wait == Wait::Event {
                daemon.notify_state_ready();
            }
            Ok(())
        };
        let round_trip = send_loop(options, total, send, &waiter)?;
        joined(echo, round_trip, options)
    })
}

/// Runs the paths (iceoryx2 `ipc`, iceoryx2 `ipc_threadsafe`, pneuma; `repeats` times in
/// turn) and prints the table and the ratios.
pub fn shm_anchor(options: &AnchorOptions, repeats: usize) -> anyhow::Result<()> {
    let mut plain = PathTimes::default();
    let mut plain_threadsafe = PathTimes::default();
    let mut pneuma = PathTimes::default();
    for repeat in 0..repeats.max(1) {
        let tag = format!("{}r{repeat}", std::process::id());
        plain.extend(run_plain::<ipc::Service>(&tag, options)?);
        plain_threadsafe.extend(run_plain::<ipc_threadsafe::Service>(
            &format!("{tag}ts"),
            options,
        )?);
        pneuma.extend(run_pneuma(&format!("r{repeat}"), options)?);
    }
    let wait = match options.wait {
        Wait::Spin => "spinning".to_owned(),
        Wait::Event => "woken by an iceoryx2 event".to_owned(),
        Wait::Poll => format!("polling every {} us", options.poll.as_micros()),
    };
    println!(
        "shm-anchor: {} round trips x {} per path, payload {PAYLOAD_BYTES} B, receiver {wait}",
        options.round_trips,
        repeats.max(1)
    );
    println!(
        "| path | one-way p50 us | p99 us | max us | round trip / 2, mean us (iceoryx2's figure) |"
    );
    println!("|---|---|---|---|---|");
    let rows = [
        (
            "iceoryx2 `ipc` (anchor: iceoryx2's headline flavour)",
            &plain,
        ),
        (
            "iceoryx2 `ipc_threadsafe` (anchor: pneuma's flavour)",
            &plain_threadsafe,
        ),
        (
            "pneuma `state` (ShmNode -> ClientNode, ipc_threadsafe)",
            &pneuma,
        ),
    ];
    let mut summaries = Vec::new();
    for (name, times) in rows {
        let one_way = Summary::of(&times.one_way_ns);
        let round_trip = Summary::of(&times.round_trip_ns);
        println!(
            "| {name} | {:.2} | {:.2} | {:.1} | {:.2} |",
            one_way.p50_us,
            one_way.p99_us,
            one_way.max_us,
            round_trip.mean_us / 2.0
        );
        summaries.push((one_way, round_trip));
    }
    let path = summaries[2];
    for (anchor, name) in [(summaries[0], "ipc"), (summaries[1], "ipc_threadsafe")] {
        println!(
            "ratio pneuma / iceoryx2 {name}: one-way p50 {:.2}, p99 {:.2}; round trip mean {:.2}",
            path.0.p50_us / anchor.0.p50_us,
            path.0.p99_us / anchor.0.p99_us,
            path.1.mean_us / anchor.1.mean_us
        );
    }
    Ok(())
}
