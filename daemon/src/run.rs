//! `pneumad run`: the control loop in real time on the CAN bus (the imperative shell around
//! [`ControlLoop`]).
//!
//! Threads:
//! - the **RT thread** (SCHED_FIFO, memory locked, stack prefaulted, pinned, from `[realtime]`;
//!   a refusal runs on at normal priority with a loud warning, or fails the start with
//!   `require_realtime = true`) owns `ControlLoop<BusDaq, RtClock>` (the pneuma DAQ, or a
//!   CiA 401 module set up over SDO first, by `bus.profile`) and runs the cycles; after
//!   each it pushes the sample into a lock-free SPSC ring (never blocking: a full ring drops
//!   and counts), bumps the cycle counter (an `AtomicU64` the watchdog reads) and applies the
//!   validated commands waiting in another ring. The whole loop runs under `catch_unwind`: on a
//!   panic, on a stop request (a stop signal or a panic elsewhere, [`crate::stop`]), at the end of `--duration`, the valve gets the
//!   safe command (a fresh SYNC, then RPDO1 u = 0, enable off) before the thread lets go of the
//!   bus;
//! - the **service thread** (the main thread, normal priority): [`crate::service::Service`]
//!   (shm, commands, diagnostics, systemd notify), run under [`crate::stop::serve_guarded`]:
//!   its panic stops the RT loop and waits for the safe command before it is reported.
//!
//! The shm services are created before the loop starts (a crashed earlier run's resources are
//! cleaned up first; another daemon on the same axis is refused).

use std::panic::AssertUnwindSafe;
use std::sync::atomic::Ordering;
use std::sync::Arc;
use std::time::Duration;

use anyhow::Context as _;
use io_drivers::{open_bus, BusAddress};
use pneuma_rt::{monotonic_now_ns, RtReport};
use shm_schema::{AxisName, RejectReason, ShmNode, ShmNodeOptions};

use crate::bus_daq::BusDaq;
use crate::can_daq::CanDaq;
use crate::cia401::{start_module, Cia401Daq, StartupError};
use crate::clock::RtClock;
use crate::config::{BusProfile, DaemonConfig};
use crate::control_loop::ControlLoop;
use crate::notify::Notifier;
use crate::port::{CycleClock, DaqPort};
use crate::replay::record::ReplayTap;
use crate::rings::KeyframeSlot;
pub use crate::rings::{rings, RtRings, ServiceRings};
use crate::service::{CommandAck, QueuedCommand, RingSample, Service, SharedStatus};
use crate::stats::{RunAccumulator, RunStats, TimingStats};
use shm_schema::replay::{AppliedCommand, COMMANDS_PER_CYCLE};

/// Stack of the RT thread beyond the prefaulted part, bytes.
const RT_STACK_MARGIN_BYTES: usize = 1024 * 1024;
/// Loop time 0 is this far after the RT thread is ready (so the first deadline is ahead).
const START_LEAD: Duration = Duration::from_millis(2);
/// How often the service thread polls.
const SERVICE_INTERVAL: Duration = Duration::from_millis(1);

/// Options of one run (the command line's part; the rest is the config).
#[derive(Debug, Clone, Default)]
pub struct RunOptions {
    /// Stop after this much loop time (else run until SIGTERM/SIGINT).
    pub duration: Option<Duration>,
    /// Arm as soon as the state machine reaches Ready.
    pub arm: bool,
    /// Testing the watchdog: after this much loop time the RT thread stops cycling (it keeps
    /// the valve safe and waits for the stop request), as a hung loop would.
    pub stall_after: Option<Duration>,
}

/// What a run produced.
#[derive(Debug, Clone)]
pub struct RunOutcome {
    /// The `--stats-json` document.
    pub stats: RunStats,
    /// The `--timing-json` document.
    pub timing: TimingStats,
    /// The RT setup as granted.
    pub rt_report: RtReport,
    /// Samples the RT thread could not hand to the service thread (ring full).
    pub samples_dropped: u64,
}

/// A run that could not start or ended abnormally.
#[derive(Debug, thiserror::Error)]
pub enum RunError {
    /// The real-time setup was refused and `require_realtime = true`.
    #[error("{0}")]
    RealtimeRefused(String),
    /// The RT thread panicked (the valve was put to the safe command first).
    #[error("the RT thread panicked: {0}")]
    Panicked(String),
    /// The CiA 401 module could not be set up (`bus.profile = "cia401"`).
    #[error("{0}")]
    Cia401Startup(#[from] StartupError),
    /// Anything else (bus, shm, threads), with context.
    #[error("{0:#}")]
    Other(#[from] anyhow::Error),
}

/// The transport name of a bus address (`socketcan`, `cannelloni`, ...).
pub fn transport_name(address: &BusAddress) -> &'static str {
    match address {
        BusAddress::SocketCan { .. } => "socketcan",
        BusAddress::CannelloniUdp { .. } => "cannelloni",
        BusAddress::CannelloniTcpServer { .. } => "cannelloni-tcp-server",
        BusAddress::CannelloniTcpClient { .. } => "cannelloni-tcp",
    }
}

/// When the RT loop ends by itself, in cycles of the loop (`None`: never).
#[derive(Debug, Clone, Copy, Default)]
pub struct RtLoopLimits {
    /// End once the next cycle number reaches this (`--duration`).
    pub duration_cycles: Option<u64>,
    /// Stall (stop cycling, valve safe, wait for the stop request) once the next cycle number
    /// reaches this (`--debug-stall-after`).
    pub stall_cycles: Option<u64>,
}

/// One iteration of the RT thread: a cycle, then at most [`COMMANDS_PER_CYCLE`] of the
/// queued commands (`next_command`), each applied unless its deadline has passed (`expired`),
/// acknowledged (`ack`) and recorded in the returned sample (the replay applies them after the
/// same cycle, docs/replay.md). Allocation-free.
pub fn rt_step<D: DaqPort, C: CycleClock>(
    control: &mut ControlLoop<D, C>,
    sequence: u64,
    mut next_command: impl FnMut() -> Option<QueuedCommand>,
    mut ack: impl FnMut(CommandAck),
) -> RingSample {
    let sample = control.run_cycle();
    let mut ring = RingSample::of(sequence, sample);
    while (ring.applied_count as usize) < COMMANDS_PER_CYCLE {
        let Some(queued) = next_command() else {
            break;
        };
        let outcome = if monotonic_now_ns() > queued.expires_ns {
            Err(RejectReason::Expired)
        } else {
            control.apply_command(queued.command)
        };
        ring.applied[ring.applied_count as usize] = AppliedCommand {
            reject_code: outcome.err().map_or(0, |reason| reason as u32),
            reserved: 0,
            request: queued.command.to_request(queued.id),
        };
        ring.applied_count += 1;
        ack(CommandAck {
            id: queued.id,
            outcome,
            state: control.state(),
        });
    }
    ring
}

/// The RT thread's loop: cycles until `status.stop` or the limits, each cycle recorded, its
/// sample pushed into the ring (never blocking; a full ring drops and counts), the executed
/// cycle counter bumped, and the queued commands applied (or refused as `expired` when their
/// deadline passed), at most [`COMMANDS_PER_CYCLE`] after one cycle, each recorded in the
/// cycle's sample; a keyframe of the loop's state before the first cycle and every
/// `rings.keyframe_interval_cycles` (a full ring skips one). The body runs under
/// `catch_unwind`; on every way out the valve gets the safe command
/// ([`ControlLoop::make_safe`]). Returns the panic's message, if the body panicked.
pub fn rt_loop<D: DaqPort, C: CycleClock>(
    control: &mut ControlLoop<D, C>,
    accumulator: &mut RunAccumulator,
    rings: &mut RtRings,
    status: &SharedStatus,
    limits: RtLoopLimits,
) -> Option<String> {
    let mut sequence = 0u64;
    let body = std::panic::catch_unwind(AssertUnwindSafe(|| {
        let _ = rings.keyframes.push(KeyframeSlot {
            sequence,
            state: control.keyframe(),
        });
        while !status.stop.load(Ordering::Relaxed) {
            if limits
                .duration_cycles
                .is_some_and(|n| control.next_cycle() >= n)
            {
                break;
            }
            if limits
                .stall_cycles
                .is_some_and(|n| control.next_cycle() >= n)
            {
                // injected stall: no more cycles (the DAQ's RPDO deadline makes the valve safe
                // on its side); wait for the stop request
                control.make_safe();
                while !status.stop.load(Ordering::Relaxed) {
                    std::thread::sleep(Duration::from_millis(5));
                }
                break;
            }
            let ring = rt_step(
                control,
                sequence,
                || rings.commands.pop().ok(),
                |ack| {
                    let _ = rings.acks.push(ack);
                },
            );
            accumulator.record(&ring.sample);
            if rings.samples.push(ring).is_err() {
                status.samples_dropped.fetch_add(1, Ordering::Relaxed);
            }
            sequence += 1;
            status.cycles.store(sequence, Ordering::Release);
            if sequence.is_multiple_of(rings.keyframe_interval_cycles) {
                let _ = rings.keyframes.push(KeyframeSlot {
                    sequence,
                    state: control.keyframe(),
                });
            }
        }
    }));
    // every way out: the valve safe before the bus is let go (dropped with the loop)
    control.make_safe();
    body.err().map(|payload| panic_text(payload.as_ref()))
}

struct RtThreadResult {
    accumulator: RunAccumulator,
    rt_report: RtReport,
    panic: Option<String>,
}

use crate::stop::{panic_text, serve_guarded};

/// Runs the daemon until `status.stop` is set (signals) or the duration is over.
/// `config` must be valid ([`DaemonConfig::problems`] empty).
pub fn run(
    config: &DaemonConfig,
    options: &RunOptions,
    status: Arc<SharedStatus>,
) -> Result<RunOutcome, RunError> {
    config
        .validate()
        .map_err(|e| anyhow::anyhow!("invalid config: {e}"))?;
    let period_ns = u64::from(config.loop_.period_us) * 1000;

    // shared memory first: publishers exist before the loop starts
    let shm = if config.shm.enabled {
        let axis = AxisName::new(&config.shm.axis).context("shm.axis")?;
        Some(
            ShmNode::create(&axis, &ShmNodeOptions::default())
                .with_context(|| format!("shared memory for axis {axis}"))?,
        )
    } else {
        tracing::info!("shared memory disabled ([shm] enabled = false)");
        None
    };
    let notifier = Notifier::from_env().unwrap_or_else(|error| {
        tracing::warn!(%error, "systemd notify disabled");
        Notifier::disabled()
    });

    let bus = open_bus(&config.bus.address)
        .with_context(|| format!("opening bus {}", config.bus.address))?;
    tracing::info!(bus = %config.bus.address, node_id = config.bus.node_id.get(), "bus open");
    let daq = match config.bus.profile {
        BusProfile::Pneuma => {
            BusDaq::Pneuma(CanDaq::new(bus, config).context("setting the bus's receive filters")?)
        }
        BusProfile::Cia401 => {
            let mut bus = bus;
            // SDO set-up before the loop (blocking, logging; never on the RT thread)
            let layout = start_module(bus.as_mut(), config)?;
            BusDaq::Cia401(
                Cia401Daq::new(bus, config, layout).context("setting the bus's receive filters")?,
            )
        }
    };

    let (mut rt_rings, service_rings) =
        rings(config.shm.keyframe_interval_cycles(config.loop_.period_s()));
    // the replay records are not a protection: a config they cannot carry (a bug) runs
    // without keyframes, loudly, rather than not at all
    let replay_tap = ReplayTap::new(service_rings.keyframes, config)
        .inspect_err(|error| {
            tracing::error!(%error, "no keyframes: the logs of this run will not be replayable (docs/replay.md)");
        })
        .ok();
    let (origin_tx, origin_rx) = std::sync::mpsc::channel::<Result<u64, String>>();

    let rt_config = config.realtime.clone();
    let loop_config = config.clone();
    let rt_status = Arc::clone(&status);
    let duration_cycles = options
        .duration
        .map(|d| (d.as_nanos() as u64).div_ceil(period_ns));
    let stall_cycles = options
        .stall_after
        .map(|d| (d.as_nanos() as u64).div_ceil(period_ns));
    let arm = options.arm;
    let stack = rt_config.prefault_stack_bytes + RT_STACK_MARGIN_BYTES;

    let rt_thread = std::thread::Builder::new()
        .name("pneumad-rt".to_string())
        .stack_size(stack.max(2 * RT_STACK_MARGIN_BYTES))
        .spawn(move || -> Result<RtThreadResult, String> {
            let rt_report = match pneuma_rt::apply(&rt_config) {
                Ok(report) => report,
                Err(error) => {
                    let text = error.to_string();
                    let _ = origin_tx.send(Err(text.clone()));
                    return Err(text);
                }
            };
            rt_status
                .realtime
                .store(rt_report.realtime, Ordering::Relaxed);
            let clock = RtClock::starting_in(START_LEAD);
            let mut control = match ControlLoop::new(&loop_config, daq, clock) {
                Ok(control) => control,
                Err(error) => {
                    let text = error.to_string();
                    let _ = origin_tx.send(Err(text.clone()));
                    return Err(text);
                }
            };
            control.arm_when_ready(arm);
            let mut accumulator = RunAccumulator::new();
            let _ = origin_tx.send(Ok(clock.origin_ns()));

            let limits = RtLoopLimits {
                duration_cycles,
                stall_cycles,
            };
            let panic = rt_loop(
                &mut control,
                &mut accumulator,
                &mut rt_rings,
                &rt_status,
                limits,
            );
            Ok(RtThreadResult {
                accumulator,
                rt_report,
                panic,
            })
        })
        .context("spawning the RT thread")?;

    let origin_ns = match origin_rx.recv() {
        Ok(Ok(origin)) => origin,
        Ok(Err(text)) => {
            let _ = rt_thread.join();
            return Err(RunError::RealtimeRefused(text));
        }
        Err(_) => {
            let message = match rt_thread.join() {
                Ok(Err(text)) => text,
                Ok(Ok(_)) => "the RT thread ended before starting".to_string(),
                Err(payload) => panic_text(payload.as_ref()),
            };
            return Err(RunError::Panicked(message));
        }
    };

    let limits = config.command_limits();
    let mut service = Service::new(
        shm,
        notifier,
        service_rings.samples,
        service_rings.commands,
        service_rings.acks,
        Arc::clone(&status),
        limits,
        origin_ns,
        period_ns,
    );
    if let Some(tap) = replay_tap {
        service = service.with_replay(tap);
    }
    // the RT thread ends on a stop request or at the end of --duration
    let rt_watch = Arc::clone(&status);
    let finished = std::thread::Builder::new()
        .name("pneumad-join".to_string())
        .spawn(move || {
            let result = rt_thread.join();
            rt_watch.rt_finished.store(true, Ordering::Release);
            result
        })
        .context("spawning the RT join thread")?;
    // a panic of the service side stops the loop (safe RPDO) before it is reported
    let service_panic = serve_guarded(&status, || service.run_until_rt_finished(SERVICE_INTERVAL));
    let result = finished
        .join()
        .map_err(|_| RunError::Panicked("RT join thread".to_string()))?;
    let rt = match result {
        Ok(Ok(rt)) => rt,
        Ok(Err(text)) => return Err(RunError::Other(anyhow::anyhow!(text))),
        Err(payload) => return Err(RunError::Panicked(panic_text(payload.as_ref()))),
    };
    if let Some(text) = rt.panic {
        return Err(RunError::Panicked(text));
    }
    if let Some(text) = service_panic {
        return Err(RunError::Panicked(format!("service thread: {text}")));
    }
    let stats = rt.accumulator.stats(rt.rt_report.realtime);
    let timing = rt.accumulator.timing(
        config.loop_.period_us,
        transport_name(&config.bus.address),
        rt.rt_report.sched_fifo_priority,
    );
    Ok(RunOutcome {
        stats,
        timing,
        rt_report: rt.rt_report,
        samples_dropped: status.samples_dropped.load(Ordering::Relaxed),
    })
}
