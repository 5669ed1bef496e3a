//! A synthetic daemon for tests, benchmarks and demos: publishes plausible state at a fixed rate,
//! diagnostics once a second and events, and serves the command service with the same rules as
//! the real daemon ([`Command::validate`], [`Command::check_state`]). The signals are made up
//! (y follows y_d through a first-order lag, the pressures follow u), not a plant simulation.
//!
//! [`SyntheticDaemon`] is the pure part (a `step` per cycle, `handle` per command); [`run`] is
//! the shell that owns the clock and the [`ShmNode`].

use std::sync::atomic::{AtomicBool, Ordering};
use std::time::Duration;

use serde::Serialize;

use shm_schema::command::{
    AdaptationMode, Command, CommandLimits, CommandResponse, GainKey, Rejection,
};
use shm_schema::diagnostics::Diagnostics;
use shm_schema::error::ShmError;
use shm_schema::events::EventKind;
use shm_schema::names::{AxisName, SCHEMA_VERSION};
use shm_schema::node::{ShmNode, ShmNodeOptions};
use shm_schema::state::{ControlLaw, FaultFlags, MachineState, StateSample};

/// Supply pressure of the made-up plant, absolute [Pa] (docs/model.md#reference-plant's p_s).
const SUPPLY_PA: f64 = 7.0e5;
/// Atmospheric pressure [Pa].
const ATMOSPHERE_PA: f64 = 1.013e5;
/// True flow maxima the synthetic Q_hat converges to [kg/s] (docs/model.md#reference-plant).
const Q_TRUE: [f64; 4] = [0.0110, 0.0125, 0.0105, 0.0120];

/// The reference trajectory of the synthetic daemon.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Trajectory {
    /// y_d = offset + amplitude*sin(omega*t) [m, rad/s, m].
    Sine {
        amplitude_m: f64,
        omega_rad_s: f64,
        offset_m: f64,
        start_s: f64,
    },
    /// Cosine-blended move from `from_m` to `to_m` over `time_s`, starting at `start_s`.
    Move {
        from_m: f64,
        to_m: f64,
        time_s: f64,
        start_s: f64,
    },
}

/// The pure state of the synthetic daemon.
#[derive(Debug, Clone)]
pub struct SyntheticDaemon {
    period_s: f64,
    limits: CommandLimits,
    cycle: u64,
    machine_state: MachineState,
    faults: FaultFlags,
    law: ControlLaw,
    trajectory: Trajectory,
    gains: [f64; 5],
    adaptation_on: bool,
    q_hat: [f64; 4],
    y: f64,
    y_dot: f64,
    u: f64,
    fault_at_cycle: Option<u64>,
    /// State changes and faults since the last [`Self::take_events`].
    pending_events: Vec<(EventKind, u32, u32, String)>,
}

impl SyntheticDaemon {
    /// A daemon in Ready with the paper's sine (0.5 + 0.45 sin 2t), Q_hat at half the truth,
    /// adaptation on; `fault_at_cycle` latches a following-error fault at that cycle.
    pub fn new(period_s: f64, fault_at_cycle: Option<u64>) -> Self {
        Self {
            period_s,
            limits: CommandLimits::default(),
            cycle: 0,
            machine_state: MachineState::Ready,
            faults: FaultFlags::NONE,
            law: ControlLaw::Proportional,
            trajectory: Trajectory::Sine {
                amplitude_m: 0.45,
                omega_rad_s: 2.0,
                offset_m: 0.5,
                start_s: 0.0,
            },
            gains: [100.0, 300.0, 30.0, 2.0e8, 2.0e6],
            adaptation_on: true,
            q_hat: Q_TRUE.map(|q| 0.5 * q),
            y: 0.5,
            y_dot: 0.0,
            u: 0.0,
            fault_at_cycle,
            pending_events: Vec::new(),
        }
    }

    /// Current state machine state.
    pub fn machine_state(&self) -> MachineState {
        self.machine_state
    }

    /// Current gain value of `key`.
    pub fn gain(&self, key: GainKey) -> f64 {
        self.gains[key as usize - 1]
    }

    fn time_s(&self) -> f64 {
        self.cycle as f64 * self.period_s
    }

    fn reference(&self, t: f64) -> (f64, f64) {
        match self.trajectory {
            Trajectory::Sine {
                amplitude_m,
                omega_rad_s,
                offset_m,
                start_s,
            } => {
                let phase = omega_rad_s * (t - start_s);
                (
                    offset_m + amplitude_m * phase.sin(),
                    amplitude_m * omega_rad_s * phase.cos(),
                )
            }
            Trajectory::Move {
                from_m,
                to_m,
                time_s,
                start_s,
            } => {
                let progress = ((t - start_s) / time_s).clamp(0.0, 1.0);
                let blend = 0.5 - 0.5 * (std::f64::consts::PI * progress).cos();
                let speed = if progress < 1.0 {
                    (to_m - from_m) * 0.5 * std::f64::consts::PI / time_s
                        * (std::f64::consts::PI * progress).sin()
                } else {
                    0.0
                };
                (from_m + (to_m - from_m) * blend, speed)
            }
        }
    }

    fn set_state(&mut self, next: MachineState) {
        if next != self.machine_state {
            let text = format!("{} -> {}", self.machine_state.name(), next.name());
            self.pending_events.push((
                EventKind::StateChange,
                next as u32,
                self.machine_state as u32,
                text,
            ));
            self.machine_state = next;
        }
    }

    /// One cycle: advance the made-up signals and return the sample to publish.
    pub fn step(&mut self) -> StateSample {
        let t = self.time_s();
        if self.fault_at_cycle == Some(self.cycle) {
            self.faults = self.faults.union(FaultFlags::FOLLOWING_ERROR);
            self.pending_events.push((
                EventKind::FaultRaised,
                FaultFlags::FOLLOWING_ERROR.0,
                0,
                "following error beyond limit (synthetic)".to_owned(),
            ));
            self.set_state(MachineState::Fault);
        }
        let (y_d, y_d_dot) = self.reference(t);
        let running = self.machine_state == MachineState::Running;
        let lambda = self.gain(GainKey::Lambda);
        let previous_y_dot = self.y_dot;
        if running {
            // First-order tracking with time constant 1/lambda, plus the feed-forward velocity.
            self.y_dot = y_d_dot + lambda * (y_d - self.y);
            self.y += self.y_dot * self.period_s;
            self.u = ((y_d_dot + lambda * (y_d - self.y)) / 1.5).clamp(-1.0, 1.0);
            if self.adaptation_on {
                for (estimate, truth) in self.q_hat.iter_mut().zip(Q_TRUE) {
                    *estimate += (truth - *estimate) * (self.period_s / 0.05);
                }
            }
        } else {
            self.y_dot = 0.0;
            self.u = 0.0;
        }
        let y_ddot = (self.y_dot - previous_y_dot) / self.period_s;
        let mid = 0.5 * (SUPPLY_PA + ATMOSPHERE_PA);
        let swing = 0.5 * (SUPPLY_PA - ATMOSPHERE_PA);
        let p1 = mid + swing * 0.8 * self.u;
        let p2 = mid - swing * 0.8 * self.u;
        let tracking_error = self.y - y_d;
        let sample = StateSample {
            schema_version: SCHEMA_VERSION,
            machine_state: self.machine_state as u32,
            cycle: self.cycle,
            monotonic_ns: 0,
            t_s: t,
            fault_flags: self.faults.0,
            law: self.law as u32,
            y_d,
            y_d_dot,
            y: self.y,
            y_dot: self.y_dot,
            y_ddot,
            p1,
            p2,
            p_supply: SUPPLY_PA,
            p_delta: p1 - p2,
            p_delta_d: p1 - p2 - 1.0e3 * tracking_error,
            tracking_error,
            s: (self.y_dot - y_d_dot) + lambda * tracking_error,
            u_hat: self.u * 1.0e6,
            u: self.u,
            q_hat: self.q_hat,
            wake_latency_ns: 0,
            exec_time_ns: 0,
            missed_samples: 0,
            overruns: 0,
            saturated: u8::from(self.u.abs() >= 1.0),
            adaptation_on: u8::from(self.adaptation_on),
            reserved: [0; 6],
        };
        self.cycle += 1;
        sample
    }

    /// Applies `command` if the shared rules allow it.
    pub fn handle(&mut self, command: Command) -> CommandResponse {
        let state = self.machine_state;
        let checked = command
            .validate(&self.limits)
            .and_then(|()| command.check_state(state));
        if let Err(rejection) = checked {
            return CommandResponse::rejected(0, state, &rejection);
        }
        let t = self.time_s();
        let text = match command {
            Command::Arm => {
                self.set_state(MachineState::Running);
                "armed".to_owned()
            }
            Command::Disarm => {
                if self.machine_state == MachineState::Running {
                    self.set_state(MachineState::Ready);
                }
                "disarmed".to_owned()
            }
            Command::Reset => {
                let cleared = self.faults;
                self.faults = FaultFlags::NONE;
                self.pending_events.push((
                    EventKind::FaultCleared,
                    cleared.0,
                    0,
                    "faults cleared".to_owned(),
                ));
                self.set_state(MachineState::Ready);
                "faults cleared".to_owned()
            }
            Command::SetLaw(law) => {
                self.law = law;
                format!("law {}", law.short_name())
            }
            Command::TrajectorySine {
                amplitude_m,
                omega_rad_s,
                offset_m,
            } => {
                self.trajectory = Trajectory::Sine {
                    amplitude_m,
                    omega_rad_s,
                    offset_m,
                    start_s: t,
                };
                format!("sine {amplitude_m} m at {omega_rad_s} rad/s around {offset_m} m")
            }
            Command::TrajectoryMove { to_m, time_s } => {
                let (from_m, _) = self.reference(t);
                self.trajectory = Trajectory::Move {
                    from_m,
                    to_m,
                    time_s,
                    start_s: t,
                };
                format!("move to {to_m} m in {time_s} s")
            }
            Command::SetGain { key, value } => {
                self.gains[key as usize - 1] = value;
                format!("{} = {value}", key.name())
            }
            Command::SetGains(set) => {
                for (key, value) in set.iter() {
                    self.gains[key as usize - 1] = value;
                }
                format!("{} gains (one set)", set.iter().count())
            }
            Command::Adaptation(mode) => {
                match mode {
                    AdaptationMode::On => self.adaptation_on = true,
                    AdaptationMode::Off => self.adaptation_on = false,
                    AdaptationMode::Reset => self.q_hat = Q_TRUE.map(|q| 0.5 * q),
                }
                format!("adaptation {}", mode.name())
            }
        };
        CommandResponse::accepted(0, self.machine_state, &text)
    }

    /// The events produced since the last call: (kind, code, detail, text).
    pub fn take_events(&mut self) -> Vec<(EventKind, u32, u32, String)> {
        std::mem::take(&mut self.pending_events)
    }

    /// A rejection helper for callers that add their own rules.
    pub fn reject(&self, rejection: &Rejection) -> CommandResponse {
        CommandResponse::rejected(0, self.machine_state, rejection)
    }
}

/// Options of [`run`].
#[derive(Debug, Clone)]
pub struct RunOptions {
    /// Axis to serve.
    pub axis: AxisName,
    /// Publishing rate [Hz].
    pub rate_hz: f64,
    /// Stop after this long (else run until `stop`).
    pub duration: Option<Duration>,
    /// Latch a fault at this cycle.
    pub fault_at_cycle: Option<u64>,
    /// Diagnostics interval [cycles].
    pub diagnostics_every: u64,
    /// Start in Running (as if armed) instead of Ready.
    pub start_armed: bool,
    /// Before the first cycle, wait until this many state subscribers are connected (so that a
    /// test's logger sees cycle 0).
    pub wait_for_subscribers: usize,
}

/// What [`run`] did, printed as JSON by the test-publisher binaries.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct RunSummary {
    /// State samples published (cycle numbers 0..cycles-1, consecutive).
    pub cycles: u64,
    /// Periods skipped because the publisher woke too late.
    pub overruns: u64,
    /// Deliveries discarded by full subscriber buffers.
    pub state_discarded: u64,
    /// Commands answered.
    pub commands_answered: u64,
    /// Events published.
    pub events_published: u64,
    /// Largest wake-up latency seen [ns].
    pub wake_latency_max_ns: u64,
}

pub use shm_schema::monotonic_now_ns;

fn sleep_until_ns(deadline_ns: u64) {
    let deadline = libc::timespec {
        tv_sec: (deadline_ns / 1_000_000_000) as libc::time_t,
        tv_nsec: (deadline_ns % 1_000_000_000) as libc::c_long,
    };
    // SAFETY: a valid timespec; EINTR just ends the sleep early, the caller re-checks.
    unsafe {
        libc::clock_nanosleep(
            libc::CLOCK_MONOTONIC,
            libc::TIMER_ABSTIME,
            &deadline,
            std::ptr::null_mut(),
        );
    }
}

/// Serves `options.axis` until `stop` is set or the duration is over. Each sample's
/// `monotonic_ns` is the time just before it is published, so a receiver can measure the
/// publish-to-receive latency.
pub fn run(options: &RunOptions, stop: &AtomicBool) -> Result<RunSummary, ShmError> {
    let mut shm = ShmNode::create(&options.axis, &ShmNodeOptions::default())?;
    let period_ns = (1.0e9 / options.rate_hz).round().max(1.0) as u64;
    let mut daemon = SyntheticDaemon::new(period_ns as f64 * 1e-9, options.fault_at_cycle);
    if options.start_armed {
        daemon.handle(Command::Arm);
        daemon.take_events();
    }
    while shm.state_subscriber_count() < options.wait_for_subscribers {
        if stop.load(Ordering::Relaxed) {
            return Ok(RunSummary::default());
        }
        std::thread::sleep(Duration::from_millis(5));
    }
    let mut diagnostics = Diagnostics {
        period_ns,
        ..Diagnostics::default()
    };
    let mut summary = RunSummary::default();
    shm.publish_event(EventKind::Info, 0, 0, "synthetic daemon started");
    let start_ns = monotonic_now_ns();
    let end_ns = options
        .duration
        .map(|duration| start_ns + duration.as_nanos() as u64);
    let mut deadline_ns = start_ns;
    while !stop.load(Ordering::Relaxed) && end_ns.is_none_or(|end| deadline_ns < end) {
        sleep_until_ns(deadline_ns);
        let woke_ns = monotonic_now_ns();
        let latency_ns = woke_ns.saturating_sub(deadline_ns);
        diagnostics.record_latency(latency_ns);
        summary.wake_latency_max_ns = summary.wake_latency_max_ns.max(latency_ns);

        let mut sample = daemon.step();
        sample.wake_latency_ns = latency_ns;
        sample.overruns = summary.overruns;
        sample.monotonic_ns = monotonic_now_ns();
        sample.exec_time_ns = sample.monotonic_ns.saturating_sub(woke_ns);
        shm.publish_state(&sample);
        shm.notify_state_ready();
        summary.cycles += 1;
        diagnostics.record_exec_time(sample.exec_time_ns);

        if sample.cycle.is_multiple_of(5) {
            shm.poll_commands(|command| daemon.handle(command))?;
        }
        for (kind, code, detail, text) in daemon.take_events() {
            shm.publish_event(kind, code, detail, &text);
        }
        if sample
            .cycle
            .is_multiple_of(options.diagnostics_every.max(1))
        {
            diagnostics.cycle = sample.cycle;
            diagnostics.monotonic_ns = sample.monotonic_ns;
            diagnostics.t_s = sample.t_s;
            diagnostics.overruns = summary.overruns;
            diagnostics.q_hat = sample.q_hat;
            diagnostics.adaptation_on = sample.adaptation_on;
            diagnostics.can_tx_frames = 2 * (sample.cycle + 1);
            diagnostics.can_rx_frames = 2 * (sample.cycle + 1);
            shm.publish_diagnostics(&diagnostics)?;
        }
        // A SIGKILLed subscriber's buffer fills up; cleaning up dead nodes every 250 cycles
        // removes it before it fills (the smallest buffer in use, the supervisor's, is 512).
        if sample.cycle.is_multiple_of(250) {
            shm.cleanup_dead_nodes();
        }

        // Next deadline; skip (and count) the periods already missed, as the daemon does.
        deadline_ns += period_ns;
        let now_ns = monotonic_now_ns();
        if now_ns > deadline_ns + period_ns {
            let missed = (now_ns - deadline_ns) / period_ns;
            summary.overruns += missed;
            deadline_ns += missed * period_ns;
        }
    }
    shm.publish_event(EventKind::Info, 0, 0, "synthetic daemon stopped");
    let stats = shm.stats();
    summary.state_discarded = stats.state_discarded;
    summary.commands_answered = stats.commands_answered;
    summary.events_published = stats.events_published;
    Ok(summary)
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::command::RejectReason;

    #[test]
    fn commands_change_the_synthetic_state() {
        let mut daemon = SyntheticDaemon::new(1e-3, None);
        assert!(daemon.handle(Command::Arm).is_accepted());
        assert_eq!(daemon.machine_state(), MachineState::Running);
        let first = daemon.step();
        assert_eq!(first.machine_state(), Some(MachineState::Running));
        let rejected = daemon.handle(Command::SetGain {
            key: GainKey::Kp,
            value: -3.0,
        });
        assert_eq!(
            rejected.reject_reason(),
            Some(RejectReason::NonPositiveGain)
        );
        assert_eq!(daemon.gain(GainKey::Kp), 100.0);
        assert!(daemon
            .handle(Command::SetGain {
                key: GainKey::Kp,
                value: 50.0
            })
            .is_accepted());
        assert_eq!(daemon.gain(GainKey::Kp), 50.0);
        let events = daemon.take_events();
        assert_eq!(events.len(), 1);
        assert_eq!(events[0].0, EventKind::StateChange);
    }

    #[test]
    fn a_latched_fault_refuses_arm_until_reset() {
        let mut daemon = SyntheticDaemon::new(1e-3, Some(2));
        for _ in 0..3 {
            daemon.step();
        }
        assert_eq!(daemon.machine_state(), MachineState::Fault);
        assert_eq!(
            daemon.handle(Command::Arm).reject_reason(),
            Some(RejectReason::ArmWhileFaulted)
        );
        assert!(daemon.handle(Command::Reset).is_accepted());
        assert!(daemon.handle(Command::Arm).is_accepted());
    }

    #[test]
    fn running_tracks_the_reference() {
        let mut daemon = SyntheticDaemon::new(1e-3, None);
        daemon.handle(Command::Arm);
        let mut last = StateSample::default();
        for _ in 0..2000 {
            last = daemon.step();
        }
        assert!(
            last.tracking_error.abs() < 0.01,
            "error {}",
            last.tracking_error
        );
        assert_eq!(last.cycle, 1999);
    }
}
