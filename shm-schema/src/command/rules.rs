//! The value and state rules a command must pass, the limits they need, and the rejection
//! (reason code and text) a command that fails them gets.

use serde::{Deserialize, Serialize};

use super::{Command, CommandLimits, GainSet, Violation};
use crate::state::MachineState;

impl Command {
    /// The value rules: every number finite; gains > 0 and inside their ranges
    /// (`limits.gains`), a gain set as a whole; trajectories inside the window
    /// ([`CommandLimits::window`]), omega and move time positive and bounded; a sine's peak
    /// speed amplitude*omega and acceleration amplitude*omega^2 within `limits.max_speed_mps`
    /// and `limits.max_acceleration_mps2`. (A move's peaks depend on where it starts: the
    /// daemon checks them against the present reference.)
    pub fn validate(&self, limits: &CommandLimits) -> Result<(), Rejection> {
        let (low, high) = limits.window();
        match *self {
            Self::Arm | Self::Disarm | Self::Reset | Self::SetLaw(_) | Self::Adaptation(_) => {
                Ok(())
            }
            Self::TrajectorySine {
                amplitude_m,
                omega_rad_s,
                offset_m,
            } => {
                if ![amplitude_m, omega_rad_s, offset_m]
                    .iter()
                    .all(|v| v.is_finite())
                {
                    return Err(Rejection::new(
                        RejectReason::NotFinite,
                        "trajectory value is not finite",
                    ));
                }
                if amplitude_m < 0.0 {
                    return Err(Rejection::new(
                        RejectReason::InvalidTrajectory,
                        "amplitude must be >= 0 m",
                    ));
                }
                if omega_rad_s <= 0.0 || omega_rad_s > limits.max_omega_rad_s {
                    return Err(Rejection::new(
                        RejectReason::InvalidTrajectory,
                        &format!("omega must be in (0, {}] rad/s", limits.max_omega_rad_s),
                    ));
                }
                limits
                    .check_speed_and_acceleration(
                        amplitude_m * omega_rad_s,
                        amplitude_m * omega_rad_s * omega_rad_s,
                    )
                    .map_err(|violation| Rejection::limit(&violation))?;
                if offset_m - amplitude_m < low || offset_m + amplitude_m > high {
                    return Err(Rejection::new(
                        RejectReason::TrajectoryOutsideStroke,
                        &format!(
                            "sine spans [{:.4}, {:.4}] m, allowed [{low:.4}, {high:.4}] m",
                            offset_m - amplitude_m,
                            offset_m + amplitude_m
                        ),
                    ));
                }
                Ok(())
            }
            Self::TrajectoryMove { to_m, time_s } => {
                if !(to_m.is_finite() && time_s.is_finite()) {
                    return Err(Rejection::new(
                        RejectReason::NotFinite,
                        "move value is not finite",
                    ));
                }
                if to_m < low || to_m > high {
                    return Err(Rejection::new(
                        RejectReason::TrajectoryOutsideStroke,
                        &format!("target {to_m:.4} m outside [{low:.4}, {high:.4}] m"),
                    ));
                }
                if time_s < limits.min_move_time_s {
                    return Err(Rejection::new(
                        RejectReason::InvalidTrajectory,
                        &format!("move time must be >= {} s", limits.min_move_time_s),
                    ));
                }
                Ok(())
            }
            Self::SetGain { .. } | Self::SetGains(_) => {
                validate_gains(&self.gain_set().unwrap_or_default(), limits)
            }
        }
    }

    /// The state rules (docs/design.md#commands-and-states):
    ///
    /// | command | Boot | PreOperational | Ready | Running | Fault |
    /// |---|---|---|---|---|---|
    /// | arm | not_ready | not_ready | yes | already_running | arm_while_faulted |
    /// | disarm | yes | yes | yes | yes | yes (a stop is never refused) |
    /// | reset | not_faulted | not_faulted | not_faulted | not_faulted | yes |
    /// | trajectory | wrong_state | wrong_state | yes (starts at the arm) | yes (bumpless) | wrong_state |
    /// | law, gains, adaptation | yes | yes | yes | yes (gains ramped) | yes |
    pub fn check_state(&self, state: MachineState) -> Result<(), Rejection> {
        self.state_reason(state)
            .map_err(|reason| self.state_rejection(reason, state))
    }

    /// [`Self::check_state`]'s reason only, allocation-free (for the RT thread).
    pub fn state_reason(&self, state: MachineState) -> Result<(), RejectReason> {
        use MachineState::{Fault, Ready, Running};
        match (self, state) {
            (Self::TrajectorySine { .. } | Self::TrajectoryMove { .. }, Ready | Running) => Ok(()),
            (Self::TrajectorySine { .. } | Self::TrajectoryMove { .. }, _) => {
                Err(RejectReason::WrongState)
            }
            (Self::Arm, Ready) => Ok(()),
            (Self::Arm, Fault) => Err(RejectReason::ArmWhileFaulted),
            (Self::Arm, Running) => Err(RejectReason::AlreadyRunning),
            (Self::Arm, _) => Err(RejectReason::NotReady),
            (Self::Reset, Fault) => Ok(()),
            (Self::Reset, _) => Err(RejectReason::NotFaulted),
            _ => Ok(()),
        }
    }

    /// The operator's text for a [`Self::state_reason`] refusal in `state`.
    fn state_rejection(&self, reason: RejectReason, state: MachineState) -> Rejection {
        let text = match reason {
            RejectReason::WrongState => format!(
                "rejected in state {}: a trajectory needs Ready or Running",
                state.name()
            ),
            RejectReason::ArmWhileFaulted => "cannot arm while faulted: reset first".to_owned(),
            RejectReason::AlreadyRunning => "already running".to_owned(),
            RejectReason::NotReady => format!("cannot arm in {}", state.name()),
            RejectReason::NotFaulted => format!("nothing to reset in {}", state.name()),
            other => other.name().to_owned(),
        };
        Rejection::new(reason, &text)
    }
}

/// Why a command was rejected (wire code in
/// [`CommandResponse::reason`](super::CommandResponse::reason)).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum RejectReason {
    /// Accepted: no reason.
    None = 0,
    /// The request bytes are malformed (wrong length).
    Malformed = 1,
    /// The request's schema version differs from the daemon's.
    SchemaMismatch = 2,
    /// Unknown command kind.
    UnknownCommand = 3,
    /// Unknown control law code.
    UnknownLaw = 4,
    /// Unknown gain key.
    UnknownGain = 5,
    /// Gain zero or negative.
    NonPositiveGain = 6,
    /// A number is NaN or infinite.
    NotFinite = 7,
    /// The trajectory leaves the stroke (minus the margin).
    TrajectoryOutsideStroke = 8,
    /// Trajectory parameters out of range (omega, duration, amplitude).
    InvalidTrajectory = 9,
    /// Arm requested while a fault is latched.
    ArmWhileFaulted = 10,
    /// Arm requested before the axis is Ready.
    NotReady = 11,
    /// Arm requested while already running.
    AlreadyRunning = 12,
    /// Reset requested without a latched fault.
    NotFaulted = 13,
    /// Unknown adaptation mode.
    UnknownAdaptationMode = 14,
    /// The daemon could not queue the command (its queue to the RT thread is full).
    Busy = 15,
    /// The command makes no sense in the present state (e.g. a trajectory in Fault).
    WrongState = 16,
    /// The trajectory's reference would exceed a speed or acceleration limit.
    LimitExceeded = 17,
    /// A gain outside its configured range (`limits.gains`).
    GainOutOfRange = 18,
    /// The client's deadline passed before the command could be applied: dropped, not applied.
    Expired = 19,
}

impl RejectReason {
    /// The reason with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        use RejectReason::*;
        [
            None,
            Malformed,
            SchemaMismatch,
            UnknownCommand,
            UnknownLaw,
            UnknownGain,
            NonPositiveGain,
            NotFinite,
            TrajectoryOutsideStroke,
            InvalidTrajectory,
            ArmWhileFaulted,
            NotReady,
            AlreadyRunning,
            NotFaulted,
            UnknownAdaptationMode,
            Busy,
            WrongState,
            LimitExceeded,
            GainOutOfRange,
            Expired,
        ]
        .into_iter()
        .find(|reason| *reason as u32 == code)
    }

    /// snake_case name, e.g. `non_positive_gain`.
    pub fn name(self) -> &'static str {
        use RejectReason::*;
        match self {
            None => "none",
            Malformed => "malformed",
            SchemaMismatch => "schema_mismatch",
            UnknownCommand => "unknown_command",
            UnknownLaw => "unknown_law",
            UnknownGain => "unknown_gain",
            NonPositiveGain => "non_positive_gain",
            NotFinite => "not_finite",
            TrajectoryOutsideStroke => "trajectory_outside_stroke",
            InvalidTrajectory => "invalid_trajectory",
            ArmWhileFaulted => "arm_while_faulted",
            NotReady => "not_ready",
            AlreadyRunning => "already_running",
            NotFaulted => "not_faulted",
            UnknownAdaptationMode => "unknown_adaptation_mode",
            Busy => "busy",
            WrongState => "wrong_state",
            LimitExceeded => "limit_exceeded",
            GainOutOfRange => "gain_out_of_range",
            Expired => "expired",
        }
    }
}

/// The gain rules: a non-empty set, every value finite, > 0 and inside its range; the first
/// bad key rejects the whole set.
fn validate_gains(set: &GainSet, limits: &CommandLimits) -> Result<(), Rejection> {
    if set.is_empty() {
        return Err(Rejection::new(RejectReason::UnknownGain, "empty gain set"));
    }
    for (key, value) in set.iter() {
        if !value.is_finite() {
            return Err(Rejection::new(
                RejectReason::NotFinite,
                &format!("gain {} is not finite: nothing applied", key.name()),
            ));
        }
        if value <= 0.0 {
            return Err(Rejection::new(
                RejectReason::NonPositiveGain,
                &format!(
                    "gain {} must be > 0, got {value}: nothing applied",
                    key.name()
                ),
            ));
        }
        if let Err(violation) = limits.gains.check(key, value) {
            return Err(Rejection::limit(&violation));
        }
    }
    Ok(())
}

/// A rejection: the reason code and a human-readable explanation.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{} ({})", .text, .reason.name())]
pub struct Rejection {
    /// Machine-readable reason.
    pub reason: RejectReason,
    /// Explanation for the operator (cut to the wire's text capacity).
    pub text: String,
}

impl Rejection {
    /// The rejection of a command whose reference would cross `violation`'s limit:
    /// `peak speed 22.5 m/s exceeds limits.max_speed_mps = 2 m/s` (the supervisor prints
    /// `rejected [limit_exceeded]: peak speed ...`).
    pub fn limit(violation: &Violation) -> Self {
        let reason = if violation.key.starts_with("limits.gains.") {
            RejectReason::GainOutOfRange
        } else {
            RejectReason::LimitExceeded
        };
        Self::new(reason, &violation.to_string())
    }

    /// A rejection for `reason` explained by `text`.
    pub fn new(reason: RejectReason, text: &str) -> Self {
        Self {
            reason,
            text: text.to_owned(),
        }
    }
}

#[cfg(test)]
mod tests;
