//! The loop's command application ([`ControlLoop::apply_command`]): the state table and the
//! axis limits checked again on the RT thread (the state may have changed since the service
//! thread checked), trajectories started bumplessly from the present reference
//! ([`crate::reference`]), gain sets applied whole and ramped while Running ([`GainRamp`]).
//! Allocation-free.

use pneumatics::{ControllerConfig, LawKind, Reference, Trajectory};
use shm_schema::{AdaptationMode, Command, ControlLaw, GainKey, GainSet, RejectReason};

use super::{CommandOutcome, ControlLoop, CycleClock, DaqPort};
use crate::reference::ReferencePlan;
use crate::state_machine::StateRequest;
use shm_schema::MachineState;

/// A gain set on its way in: linear from `from` to `to` over `cycles` from `start_cycle`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub(super) struct GainRamp {
    pub from: ControllerConfig,
    pub to: ControllerConfig,
    pub start_cycle: u64,
    pub cycles: u64,
}

impl GainRamp {
    /// The gains at `cycle` (`to` once the ramp is over).
    pub fn at(&self, cycle: u64) -> ControllerConfig {
        let f = (cycle.saturating_sub(self.start_cycle) as f64 / self.cycles.max(1) as f64)
            .clamp(0.0, 1.0);
        let lerp = |a: f64, b: f64| a + (b - a) * f;
        ControllerConfig {
            k_d_n_s_per_m: lerp(self.from.k_d_n_s_per_m, self.to.k_d_n_s_per_m),
            lambda_per_s: lerp(self.from.lambda_per_s, self.to.lambda_per_s),
            k_p_per_s: lerp(self.from.k_p_per_s, self.to.k_p_per_s),
            vs_gain_pa_per_s: lerp(self.from.vs_gain_pa_per_s, self.to.vs_gain_pa_per_s),
            vs_boundary_layer_pa: lerp(
                self.from.vs_boundary_layer_pa,
                self.to.vs_boundary_layer_pa,
            ),
            ..self.to
        }
    }

    /// Whether the ramp is over at `cycle`.
    pub fn done(&self, cycle: u64) -> bool {
        cycle >= self.start_cycle + self.cycles
    }
}

/// The run-time gains of `c` in [`GainKey`] code order: [kp, kd, lambda, k, phi].
pub fn gain_values(c: &ControllerConfig) -> [f64; 5] {
    [
        c.k_p_per_s,
        c.k_d_n_s_per_m,
        c.lambda_per_s,
        c.vs_gain_pa_per_s,
        c.vs_boundary_layer_pa,
    ]
}

fn with_set(mut gains: ControllerConfig, set: &GainSet) -> ControllerConfig {
    for (key, value) in set.iter() {
        match key {
            GainKey::Kp => gains.k_p_per_s = value,
            GainKey::Kd => gains.k_d_n_s_per_m = value,
            GainKey::Lambda => gains.lambda_per_s = value,
            GainKey::K => gains.vs_gain_pa_per_s = value,
            GainKey::Phi => gains.vs_boundary_layer_pa = value,
        }
    }
    gains
}

impl<D: DaqPort, C: CycleClock> ControlLoop<D, C> {
    /// Applies an operator command (already checked by the service thread with shm-schema's
    /// rules; the state table and the limits are checked again here, since the state and the
    /// reference may have changed since). Allocation-free.
    pub fn apply_command(&mut self, command: Command) -> CommandOutcome {
        command.state_reason(self.state.machine.state())?;
        match command {
            Command::Arm => self
                .request(StateRequest::Arm)
                .map_err(super::state_refusal),
            Command::Disarm => self
                .request(StateRequest::Disarm)
                .map_err(super::state_refusal),
            Command::Reset => self
                .request(StateRequest::Reset)
                .map_err(super::state_refusal),
            Command::SetLaw(law) => {
                self.state.controller.set_law(match law {
                    ControlLaw::Proportional => LawKind::Proportional,
                    ControlLaw::VariableStructure => LawKind::VariableStructure,
                });
                Ok(())
            }
            Command::TrajectorySine {
                amplitude_m,
                omega_rad_s,
                offset_m,
            } => {
                if !(amplitude_m.is_finite() && omega_rad_s.is_finite() && offset_m.is_finite())
                    || amplitude_m < 0.0
                    || omega_rad_s <= 0.0
                    || omega_rad_s > self.command_limits.max_omega_rad_s
                {
                    return Err(RejectReason::InvalidTrajectory);
                }
                let (low, high) = self.command_limits.window();
                if offset_m - amplitude_m < low || offset_m + amplitude_m > high {
                    return Err(RejectReason::TrajectoryOutsideStroke);
                }
                self.command_limits
                    .check_peaks(
                        offset_m,
                        offset_m - amplitude_m,
                        offset_m + amplitude_m,
                        amplitude_m * omega_rad_s,
                        amplitude_m * omega_rad_s * omega_rad_s,
                    )
                    .map_err(|_| RejectReason::LimitExceeded)?;
                let sine = Trajectory::Sine {
                    offset_m,
                    amplitude_m,
                    omega_rad_s,
                    phase_rad: 0.0,
                };
                let plan = if self.state.machine.control_active() {
                    ReferencePlan::for_sine(&self.present_reference(), sine, &self.command_limits)
                        .map_err(|_| RejectReason::LimitExceeded)?
                } else {
                    // Ready: the sine starts at the arm, as the configured trajectory does
                    ReferencePlan::of(sine)
                };
                self.replace_plan(plan);
                Ok(())
            }
            Command::TrajectoryMove { to_m, time_s } => {
                if !(to_m.is_finite() && time_s.is_finite())
                    || time_s < self.command_limits.min_move_time_s
                {
                    return Err(RejectReason::InvalidTrajectory);
                }
                let (low, high) = self.command_limits.window();
                if !(low..=high).contains(&to_m) {
                    return Err(RejectReason::TrajectoryOutsideStroke);
                }
                let present = if self.state.machine.control_active() {
                    self.present_reference()
                } else {
                    Reference::hold(self.state.last_measurement.position_m)
                };
                let plan = ReferencePlan::for_move(&present, to_m, time_s, &self.command_limits)
                    .map_err(|_| RejectReason::LimitExceeded)?;
                self.replace_plan(plan);
                Ok(())
            }
            Command::SetGain { .. } | Command::SetGains(_) => {
                let set = command.gain_set().unwrap_or_default();
                self.apply_gain_set(&set)
            }
            Command::Adaptation(mode) => {
                match mode {
                    AdaptationMode::On => self.state.controller.set_adaptation_enabled(true),
                    AdaptationMode::Off => self.state.controller.set_adaptation_enabled(false),
                    AdaptationMode::Reset => self.state.controller.reset_adaptation(),
                }
                Ok(())
            }
        }
    }

    /// The reference the next cycle would follow under the present plan.
    fn present_reference(&self) -> Reference {
        self.state
            .plan
            .sample(self.reference_time_s(self.state.next_cycle))
    }

    /// A new plan from the next cycle on; following-error supervision keeps its origin (the
    /// arm).
    fn replace_plan(&mut self, plan: ReferencePlan) {
        self.state.plan = plan;
        self.state.reference_origin_cycle = self.state.next_cycle;
    }

    /// The gains [kp, kd, lambda, k, phi] (GainKey order) the loop runs at, or a ramp's end.
    pub(super) fn gain_setting(&self) -> [f64; 5] {
        gain_values(
            &self
                .gain_target()
                .unwrap_or(self.state.controller.settings().controller),
        )
    }

    /// The gains a set ends at: the present target (a ramp's end) with the set's keys.
    fn apply_gain_set(&mut self, set: &GainSet) -> CommandOutcome {
        if set.is_empty() {
            return Err(RejectReason::UnknownGain);
        }
        for (key, value) in set.iter() {
            if !value.is_finite() {
                return Err(RejectReason::NotFinite);
            }
            if value <= 0.0 {
                return Err(RejectReason::NonPositiveGain);
            }
            self.command_limits
                .gains
                .check(key, value)
                .map_err(|_| RejectReason::GainOutOfRange)?;
        }
        let present = self.state.controller.settings().controller;
        let base = self.state.gain_ramp.map_or(present, |ramp| ramp.to);
        let target = with_set(base, set);
        if target.validate().is_err() {
            return Err(RejectReason::NonPositiveGain);
        }
        let ramp_cycles = (self.gain_ramp_s / self.period_s).round() as u64;
        if self.state.machine.state() == MachineState::Running && ramp_cycles > 0 {
            self.state.gain_ramp = Some(GainRamp {
                from: present,
                to: target,
                start_cycle: self.state.next_cycle,
                cycles: ramp_cycles,
            });
        } else {
            self.state.gain_ramp = None;
            self.state
                .controller
                .set_gains(target)
                .map_err(|_| RejectReason::NonPositiveGain)?;
        }
        Ok(())
    }

    /// One cycle of the gain ramp: in Running the gains of `cycle`, else the target at once.
    pub(super) fn step_gain_ramp(&mut self, cycle: u64) {
        let Some(ramp) = self.state.gain_ramp else {
            return;
        };
        let running = self.state.machine.state() == MachineState::Running;
        let gains = if running { ramp.at(cycle) } else { ramp.to };
        // inside [from, to] of two valid sets: valid
        let _ = self.state.controller.set_gains(gains);
        if !running || ramp.done(cycle) {
            self.state.gain_ramp = None;
        }
    }

    /// The target of a ramp in progress, if any.
    pub fn gain_target(&self) -> Option<ControllerConfig> {
        self.state.gain_ramp.map(|ramp| ramp.to)
    }
}
