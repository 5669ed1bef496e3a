//! The non-real-time service thread of `pneumad run`: everything the RT thread must not wait
//! for. Each [`Service::poll`] (at the drain phase of every loop period, [`next_poll_ns`], and
//! at least every millisecond):
//! - drains the cycle samples the RT thread pushed into its SPSC ring, publishes each as a
//!   shm `state` sample (never blocking: a full subscriber buffer discards and counts), then
//!   notifies `state_ready` once for the batch (clients waiting on it wake at once),
//!   publishes state changes and faults as `events`, and keeps the diagnostics up to date;
//! - serves the `command` service, after the samples and the watchdog and never waiting: at
//!   most [`COMMANDS_PER_POLL`] new requests per iteration, each decoded and checked with
//!   shm-schema's shared rules ([`Command::validate`], [`Command::check_state`]) and, while
//!   Running, its profile from the last reference ([`crate::reference`]); a request whose
//!   client deadline (CLOCK_MONOTONIC, in the request) has passed is answered `expired` and
//!   dropped; a valid one goes to the RT thread through another SPSC ring with its deadline,
//!   and is answered when the RT thread acknowledges it (accepted, or the reason it refused),
//!   in a later iteration. The loop drops a command whose deadline has passed (`expired`),
//!   never applies it late;
//! - publishes `diagnostics` about once a second (latency histogram, overruns, CAN and E2E
//!   counters, Q_hat, the real-time flag) and cleans up the resources of dead shm nodes;
//! - systemd notify: `READY=1` after the first cycle, `WATCHDOG=1` only while the RT cycle
//!   counter advances, `STATUS=` lines, `STOPPING=1` when asked to stop.

use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::Arc;
use std::time::{Duration, Instant};

use pneuma_rt::monotonic_now_ns;
use shm_schema::{
    Command, CommandDisposition, CommandLimits, CommandResponse, Diagnostics, EventKind,
    FaultFlags, MachineState, RejectReason, Rejection, ShmNode,
};

use crate::notify::{Notifier, WatchdogGate};
// the ring elements and the state sample lived here; their old paths stay valid
use crate::replay::record::ReplayTap;

mod schedule;
pub use crate::rings::{
    state_sample, CommandAck, QueuedCommand, RingSample, COMMAND_RING_CAPACITY,
    SAMPLE_RING_CAPACITY,
};
pub use schedule::{next_poll_ns, DRAIN_PHASE};

/// How long a command without a client deadline may wait for the RT loop to take it.
pub const COMMAND_EXPIRY: Duration = Duration::from_millis(200);
/// New command requests taken per service iteration (the rest wait in iceoryx2's queue): the
/// budget that keeps command traffic from delaying sample draining, diagnostics and the
/// watchdog ping.
pub const COMMANDS_PER_POLL: usize = 4;
/// How long after a request's deadline the service gives up on the loop's acknowledgement.
pub const ACK_SLACK: Duration = Duration::from_millis(50);
/// Diagnostics, `STATUS=` and dead-node cleanup interval.
pub const DIAGNOSTICS_INTERVAL: Duration = Duration::from_secs(1);

/// A request queued to the loop, waiting for its acknowledgement.
#[derive(Debug, Clone, Copy)]
struct InFlight {
    id: u64,
    token: u64,
    command: Command,
    expires_ns: u64,
}

/// What the threads share besides the rings.
#[derive(Debug, Default)]
pub struct SharedStatus {
    /// Executed RT cycles (the watchdog looks at this).
    pub cycles: AtomicU64,
    /// Stop requested (SIGTERM/SIGINT through `signal_hook::flag`, or a caller).
    pub stop: Arc<AtomicBool>,
    /// The RT thread has let go of the bus.
    pub rt_finished: AtomicBool,
    /// The RT setup was fully granted.
    pub realtime: AtomicBool,
    /// Samples the RT thread could not push because the ring was full.
    pub samples_dropped: AtomicU64,
}

/// The text of an accepted command.
fn accepted_text(command: &Command) -> String {
    match *command {
        Command::Arm => "armed".to_string(),
        Command::Disarm => "disarmed: valve at the safe command".to_string(),
        Command::Reset => "faults cleared".to_string(),
        Command::SetLaw(law) => format!("law {}", law.short_name()),
        Command::TrajectorySine {
            amplitude_m,
            omega_rad_s,
            offset_m,
        } => format!("sine {amplitude_m} m at {omega_rad_s} rad/s around {offset_m} m"),
        Command::TrajectoryMove { to_m, time_s } => format!("move to {to_m} m in {time_s} s"),
        Command::SetGain { key, value } => format!("{} = {value}", key.name()),
        Command::Adaptation(mode) => format!("adaptation {}", mode.name()),
        Command::SetGains(set) => {
            let keys: Vec<String> = set
                .iter()
                .map(|(key, value)| format!("{} = {value}", key.name()))
                .collect();
            format!("gains {} (one set)", keys.join(", "))
        }
    }
}

/// A trajectory command's profile from the last reference the loop followed (the loop checks
/// it again from the reference of the cycle it applies it in): a move's peaks, the transition
/// into a sine; the rejection names the limit and the value.
fn check_profile(
    command: &Command,
    present: &pneumatics::Reference,
    limits: &CommandLimits,
) -> Result<(), Rejection> {
    let planned = match *command {
        Command::TrajectoryMove { to_m, time_s } => {
            crate::reference::ReferencePlan::for_move(present, to_m, time_s, limits).map(|_| ())
        }
        Command::TrajectorySine {
            amplitude_m,
            omega_rad_s,
            offset_m,
        } => {
            let sine = pneumatics::Trajectory::Sine {
                offset_m,
                amplitude_m,
                omega_rad_s,
                phase_rad: 0.0,
            };
            crate::reference::ReferencePlan::for_sine(present, sine, limits).map(|_| ())
        }
        _ => Ok(()),
    };
    planned.map_err(|violation| Rejection::limit(&violation))
}

/// The text of a refusal by the RT loop.
fn refusal_text(reason: RejectReason, state: MachineState) -> String {
    match reason {
        RejectReason::Busy => "the control loop did not take the command in time".to_string(),
        RejectReason::ArmWhileFaulted => "cannot arm while faulted: reset first".to_string(),
        RejectReason::NotReady => format!("cannot arm in {}", state.name()),
        RejectReason::AlreadyRunning => "already running".to_string(),
        RejectReason::NotFaulted => format!("nothing to reset in {}", state.name()),
        RejectReason::WrongState => format!("rejected in state {}", state.name()),
        RejectReason::Expired => "expired: the client's deadline passed, not applied".to_string(),
        RejectReason::LimitExceeded => {
            "the reference from the present one would exceed a speed, acceleration or position limit"
                .to_string()
        }
        other => format!("refused by the control loop ({})", other.name()),
    }
}

/// The service thread's state. See the module docs.
pub struct Service {
    shm: Option<ShmNode>,
    notifier: Notifier,
    samples: rtrb::Consumer<RingSample>,
    commands: rtrb::Producer<QueuedCommand>,
    acks: rtrb::Consumer<CommandAck>,
    status: Arc<SharedStatus>,
    limits: CommandLimits,
    origin_ns: u64,
    period_ns: u64,
    diagnostics: Box<Diagnostics>,
    last_state: MachineState,
    last_faults: FaultFlags,
    /// The DAQ port's bus-state change count last logged.
    last_bus_state_changes: u64,
    last_sample: Option<RingSample>,
    in_flight: Vec<InFlight>,
    next_command_id: u64,
    gate: WatchdogGate,
    ready_sent: bool,
    stopping_sent: bool,
    last_watchdog: Option<Instant>,
    last_diagnostics: Option<Instant>,
    /// The replay records' side: `inputs` per cycle, `keyframes` from the RT thread.
    replay: Option<ReplayTap>,
}

impl Service {
    /// A service over the rings of one run. `origin_ns` is CLOCK_MONOTONIC of loop time 0.
    #[allow(clippy::too_many_arguments)]
    pub fn new(
        shm: Option<ShmNode>,
        notifier: Notifier,
        samples: rtrb::Consumer<RingSample>,
        commands: rtrb::Producer<QueuedCommand>,
        acks: rtrb::Consumer<CommandAck>,
        status: Arc<SharedStatus>,
        limits: CommandLimits,
        origin_ns: u64,
        period_ns: u64,
    ) -> Self {
        let diagnostics = Box::new(Diagnostics {
            period_ns,
            ..Diagnostics::default()
        });
        Self {
            shm,
            notifier,
            samples,
            commands,
            acks,
            status,
            limits,
            origin_ns,
            period_ns,
            diagnostics,
            last_state: MachineState::Boot,
            last_faults: FaultFlags::NONE,
            last_bus_state_changes: 0,
            last_sample: None,
            in_flight: Vec::with_capacity(COMMAND_RING_CAPACITY),
            next_command_id: 1,
            gate: WatchdogGate::default(),
            ready_sent: false,
            stopping_sent: false,
            last_watchdog: None,
            last_diagnostics: None,
            replay: None,
        }
    }

    /// Publishes the replay records too: `inputs` per cycle and the RT thread's keyframes
    /// ([`ReplayTap`]).
    pub fn with_replay(mut self, tap: ReplayTap) -> Self {
        self.replay = Some(tap);
        self
    }

    /// The state of the last sample seen.
    pub fn last_state(&self) -> MachineState {
        self.last_state
    }

    fn publish_event(&mut self, kind: EventKind, code: u32, detail: u32, text: &str) {
        tracing::info!(event = kind.name(), "{text}");
        if let Some(shm) = self.shm.as_mut() {
            shm.publish_event(kind, code, detail, text);
        }
    }

    fn drain_samples(&mut self) {
        let mut published = false;
        while let Ok(ring) = self.samples.pop() {
            let s = ring.sample;
            published = true;
            if let Some(shm) = self.shm.as_mut() {
                shm.publish_state(&state_sample(&ring, self.origin_ns, self.period_ns));
                if self.replay.is_some() {
                    shm.publish_inputs(&crate::replay::record::loop_input(&ring));
                }
            }
            self.diagnostics.record_latency(s.wake_latency_ns);
            self.diagnostics.record_exec_time(s.execution_ns);
            if s.state != self.last_state {
                let text = format!("{} -> {}", self.last_state.name(), s.state.name());
                self.publish_event(
                    EventKind::StateChange,
                    s.state as u32,
                    self.last_state as u32,
                    &text,
                );
                let status = format!("STATUS={} (cycle {})", s.state.name(), ring.sequence);
                self.notifier.notify(&status);
            }
            if !s.new_faults.is_empty() {
                let mut text = format!("fault: {}", s.new_faults.names().join(", "));
                if s.new_faults.contains(FaultFlags::DAQ_EMERGENCY) {
                    text.push_str(&format!(" (EMCY 0x{:04X})", s.daq.last_emergency_code));
                }
                tracing::warn!(cycle = s.cycle, "{text}");
                self.publish_event(EventKind::FaultRaised, s.new_faults.0, 0, &text);
            }
            let cleared = FaultFlags(self.last_faults.0 & !s.faults.0);
            if !cleared.is_empty() {
                let text = format!("faults cleared: {}", cleared.names().join(", "));
                self.publish_event(EventKind::FaultCleared, cleared.0, 0, &text);
            }
            if s.daq.bus_state_changes != self.last_bus_state_changes {
                // counted on the RT thread, logged here (docs/design.md#the-can-protocol)
                self.last_bus_state_changes = s.daq.bus_state_changes;
                tracing::warn!(
                    cycle = s.cycle,
                    changes = s.daq.bus_state_changes,
                    bus_off_events = s.daq.bus_off_events,
                    "CAN bus state changed"
                );
            }
            self.last_state = s.state;
            self.last_faults = s.faults;
            self.last_sample = Some(ring);
        }
        // one wake-up per batch for the clients waiting on `state_ready`
        if let (true, Some(shm)) = (published, self.shm.as_ref()) {
            shm.notify_state_ready();
        }
    }

    /// The loop's acknowledgements: each answers its deferred request (never waits).
    fn collect_acks(&mut self) {
        while let Ok(ack) = self.acks.pop() {
            let Some(index) = self.in_flight.iter().position(|f| f.id == ack.id) else {
                continue; // answered already (given up on)
            };
            let flight = self.in_flight.swap_remove(index);
            let response = match ack.outcome {
                Ok(()) => {
                    tracing::info!(command = flight.command.kind().name(), "command applied");
                    CommandResponse::accepted(0, ack.state, &accepted_text(&flight.command))
                }
                Err(reason) => CommandResponse::rejected(
                    0,
                    ack.state,
                    &Rejection::new(reason, &refusal_text(reason, ack.state)),
                ),
            };
            if let Some(shm) = self.shm.as_mut() {
                shm.answer_deferred(flight.token, response);
            }
        }
    }

    /// Requests the loop has not acknowledged [`ACK_SLACK`] after their deadline: the loop
    /// drops them at the deadline, so they were not applied; answered `expired`.
    fn expire_in_flight(&mut self, now_ns: u64) {
        let state = self.last_state;
        let mut index = 0;
        while index < self.in_flight.len() {
            let flight = self.in_flight[index];
            if now_ns
                > flight
                    .expires_ns
                    .saturating_add(ACK_SLACK.as_nanos() as u64)
            {
                self.in_flight.swap_remove(index);
                let rejection = Rejection::new(
                    RejectReason::Expired,
                    "expired: the control loop did not take it by the deadline, not applied",
                );
                if let Some(shm) = self.shm.as_mut() {
                    shm.answer_deferred(
                        flight.token,
                        CommandResponse::rejected(0, state, &rejection),
                    );
                }
            } else {
                index += 1;
            }
        }
    }

    /// New requests, at most [`COMMANDS_PER_POLL`] per call and [`COMMAND_RING_CAPACITY`] in
    /// flight: checked, a stale one (its client's deadline passed) answered `expired` and
    /// dropped, a good one queued to the loop with its deadline and answered when the loop
    /// acknowledges it ([`Self::collect_acks`]). Never waits.
    fn serve_commands(&mut self) {
        let Self {
            shm,
            commands,
            in_flight,
            limits,
            last_state,
            last_sample,
            next_command_id,
            ..
        } = self;
        let Some(shm) = shm.as_mut() else {
            return;
        };
        let budget = COMMANDS_PER_POLL.min(COMMAND_RING_CAPACITY.saturating_sub(in_flight.len()));
        let state = *last_state;
        let present = last_sample.map(|ring| ring.sample.reference);
        let result = shm.receive_commands(budget, |received| {
            let command = received.command;
            let now_ns = monotonic_now_ns();
            let answer = |rejection: &Rejection| {
                CommandDisposition::Answer(CommandResponse::rejected(0, state, rejection))
            };
            if received.deadline_ns != 0 && now_ns > received.deadline_ns {
                tracing::info!(
                    command = command.kind().name(),
                    "command expired on arrival"
                );
                return answer(&Rejection::new(
                    RejectReason::Expired,
                    "expired: the client's deadline passed before the daemon got it, not applied",
                ));
            }
            let checked = command
                .validate(limits)
                .and_then(|()| command.check_state(state))
                .and_then(|()| match present {
                    Some(present) if state == MachineState::Running => {
                        check_profile(&command, &present, limits)
                    }
                    _ => Ok(()),
                });
            if let Err(rejection) = checked {
                tracing::info!(
                    command = command.kind().name(),
                    reason = rejection.reason.name(),
                    "command rejected"
                );
                return answer(&rejection);
            }
            let id = *next_command_id;
            *next_command_id += 1;
            let expires_ns = if received.deadline_ns == 0 {
                now_ns + COMMAND_EXPIRY.as_nanos() as u64
            } else {
                received.deadline_ns
            };
            let queued = QueuedCommand {
                id,
                command,
                expires_ns,
            };
            if commands.push(queued).is_err() {
                return answer(&Rejection::new(
                    RejectReason::Busy,
                    "command queue to the control loop is full",
                ));
            }
            in_flight.push(InFlight {
                id,
                token: received.token,
                command,
                expires_ns,
            });
            CommandDisposition::Defer
        });
        if let Err(error) = result {
            tracing::warn!(%error, "serving commands failed");
        }
    }

    fn publish_diagnostics(&mut self) {
        let Some(ring) = self.last_sample else {
            return;
        };
        let s = ring.sample;
        let d = &mut self.diagnostics;
        d.realtime = u8::from(self.status.realtime.load(Ordering::Relaxed));
        d.adaptation_on = u8::from(s.adaptation_on);
        d.cycle = ring.sequence;
        d.monotonic_ns = monotonic_now_ns();
        d.t_s = s.time_s;
        d.overruns = s.overruns;
        d.missed_samples = s.missed_samples;
        d.can_tx_frames = s.daq.tx_frames;
        d.can_rx_frames = s.daq.rx_frames;
        d.can_tx_errors = s.daq.tx_errors;
        d.can_bus_off = s.daq.bus_off_events;
        d.e2e_crc_errors = s.daq.e2e_crc_errors;
        d.e2e_counter_errors = s.daq.e2e_counter_errors;
        d.e2e_length_errors = s.daq.e2e_length_errors;
        d.e2e_timeouts = s.daq.tpdo_timeouts;
        d.q_hat = s.q_hat_kgps;
        d.gains = s.gains;
        if let Some(shm) = self.shm.as_mut() {
            if let Err(error) = shm.publish_diagnostics(d) {
                tracing::debug!(%error, "diagnostics not published");
            }
            let cleaned = shm.cleanup_dead_nodes();
            if cleaned > 0 {
                tracing::info!(cleaned, "removed the shm resources of dead nodes");
            }
        }
        let status = format!(
            "STATUS={} cycle {} faults {} overruns {} missed {}",
            s.state.name(),
            ring.sequence,
            if s.faults.is_empty() {
                "none".to_string()
            } else {
                s.faults.names().join(",")
            },
            s.overruns,
            s.missed_samples
        );
        self.notifier.notify(&status);
    }

    /// One round of the service work (see the module docs).
    pub fn poll(&mut self) {
        // samples, READY/WATCHDOG/STOPPING and diagnostics first; commands after, within their
        // budget and never waiting for the loop
        self.drain_samples();
        if let (Some(tap), Some(shm)) = (self.replay.as_mut(), self.shm.as_mut()) {
            tap.publish_keyframes(shm, self.origin_ns);
        }
        let now = Instant::now();
        let cycles = self.status.cycles.load(Ordering::Acquire);
        if !self.ready_sent && cycles > 0 {
            self.ready_sent = true;
            self.notifier.notify("READY=1\nSTATUS=control loop running");
            tracing::info!("control loop running (READY=1)");
        }
        if let Some(interval) = self.notifier.watchdog_interval() {
            if self
                .last_watchdog
                .is_none_or(|t| now.duration_since(t) >= interval / 2)
            {
                self.last_watchdog = Some(now);
                if self.gate.should_ping(cycles) {
                    self.notifier.notify("WATCHDOG=1");
                } else if cycles > 0 {
                    tracing::warn!(cycles, "RT loop made no progress: no watchdog ping");
                }
            }
        }
        if self.status.stop.load(Ordering::Relaxed) && !self.stopping_sent {
            self.stopping_sent = true;
            self.notifier.notify("STOPPING=1\nSTATUS=stopping");
            tracing::info!("stopping (STOPPING=1)");
        }
        if self
            .last_diagnostics
            .is_none_or(|t| now.duration_since(t) >= DIAGNOSTICS_INTERVAL)
        {
            self.last_diagnostics = Some(now);
            self.publish_diagnostics();
        }
        self.collect_acks();
        self.expire_in_flight(monotonic_now_ns());
        self.serve_commands();
    }

    /// Requests waiting for the loop's acknowledgement.
    pub fn commands_in_flight(&self) -> usize {
        self.in_flight.len()
    }

    /// Polls until the RT thread has finished, then drains what is left: at the drain phase of
    /// every loop period ([`next_poll_ns`]), and at least every `interval`.
    pub fn run_until_rt_finished(&mut self, interval: Duration) {
        let interval_ns = interval.as_nanos() as u64;
        while !self.status.rt_finished.load(Ordering::Acquire) {
            self.poll();
            let now_ns = monotonic_now_ns();
            let next_ns = next_poll_ns(self.origin_ns, self.period_ns, now_ns, interval_ns);
            std::thread::sleep(Duration::from_nanos(next_ns.saturating_sub(now_ns)));
        }
        self.poll();
        self.publish_diagnostics();
        let info = "daemon stopped";
        self.publish_event(EventKind::Info, 0, 0, info);
    }
}
