//! The value and state rules a command must pass, the limits they need, and the rejection
//! (reason code and text) a command that fails them gets.

use serde::{Deserialize, Serialize};

use super::Command;
use crate::state::MachineState;

impl Command {
    /// The value rules: every number finite, gains > 0, trajectories inside the stroke with
    /// `limits.margin_m` to spare at both ends, omega and move time positive and bounded.
    pub fn validate(&self, limits: &CommandLimits) -> Result<(), Rejection> {
        let low = limits.margin_m;
        let high = limits.stroke_m - limits.margin_m;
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
            Self::SetGain { key, value } => {
                if !value.is_finite() {
                    return Err(Rejection::new(
                        RejectReason::NotFinite,
                        "gain is not finite",
                    ));
                }
                if value <= 0.0 {
                    return Err(Rejection::new(
                        RejectReason::NonPositiveGain,
                        &format!("gain {} must be > 0, got {value}", key.name()),
                    ));
                }
                Ok(())
            }
        }
    }

    /// The state rules: `arm` only from Ready (never while faulted), `reset` only from Fault.
    /// Everything else is allowed in every state.
    pub fn check_state(&self, state: MachineState) -> Result<(), Rejection> {
        match (self, state) {
            (Self::Arm, MachineState::Ready) => Ok(()),
            (Self::Arm, MachineState::Fault) => Err(Rejection::new(
                RejectReason::ArmWhileFaulted,
                "cannot arm while faulted: reset first",
            )),
            (Self::Arm, MachineState::Running) => Err(Rejection::new(
                RejectReason::AlreadyRunning,
                "already running",
            )),
            (Self::Arm, other) => Err(Rejection::new(
                RejectReason::NotReady,
                &format!("cannot arm in {}", other.name()),
            )),
            (Self::Reset, MachineState::Fault) => Ok(()),
            (Self::Reset, other) => Err(Rejection::new(
                RejectReason::NotFaulted,
                &format!("nothing to reset in {}", other.name()),
            )),
            _ => Ok(()),
        }
    }
}

/// The limits the value rules need, from the daemon's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandLimits {
    /// Cylinder stroke L [m].
    pub stroke_m: f64,
    /// Distance a trajectory must keep from both end stops [m].
    pub margin_m: f64,
    /// Largest accepted sine frequency [rad/s].
    pub max_omega_rad_s: f64,
    /// Shortest accepted move duration [s].
    pub min_move_time_s: f64,
}

impl Default for CommandLimits {
    /// The paper's 1 m stroke, 10 mm margin, omega up to 50 rad/s, moves of at least 0.05 s.
    fn default() -> Self {
        Self {
            stroke_m: 1.0,
            margin_m: 0.01,
            max_omega_rad_s: 50.0,
            min_move_time_s: 0.05,
        }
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
        }
    }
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
    /// A rejection for `reason` explained by `text`.
    pub fn new(reason: RejectReason, text: &str) -> Self {
        Self {
            reason,
            text: text.to_owned(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    use crate::command::GainKey;

    #[test]
    fn value_rules() {
        let limits = CommandLimits::default();
        let reason = |command: Command| command.validate(&limits).map_err(|r| r.reason);
        assert_eq!(
            reason(Command::SetGain {
                key: GainKey::Kd,
                value: -1.0
            }),
            Err(RejectReason::NonPositiveGain)
        );
        assert_eq!(
            reason(Command::SetGain {
                key: GainKey::Kd,
                value: f64::NAN
            }),
            Err(RejectReason::NotFinite)
        );
        assert_eq!(
            reason(Command::SetGain {
                key: GainKey::Kd,
                value: 5.0
            }),
            Ok(())
        );
        let sine = |amplitude_m, offset_m| Command::TrajectorySine {
            amplitude_m,
            omega_rad_s: 2.0,
            offset_m,
        };
        assert_eq!(reason(sine(0.45, 0.5)), Ok(()));
        assert_eq!(
            reason(sine(0.6, 0.5)),
            Err(RejectReason::TrajectoryOutsideStroke)
        );
        assert_eq!(
            reason(sine(0.1, 0.95)),
            Err(RejectReason::TrajectoryOutsideStroke)
        );
        assert_eq!(
            reason(sine(-0.1, 0.5)),
            Err(RejectReason::InvalidTrajectory)
        );
        assert_eq!(
            reason(Command::TrajectorySine {
                amplitude_m: 0.1,
                omega_rad_s: 0.0,
                offset_m: 0.5
            }),
            Err(RejectReason::InvalidTrajectory)
        );
        assert_eq!(
            reason(Command::TrajectoryMove {
                to_m: 1.2,
                time_s: 1.0
            }),
            Err(RejectReason::TrajectoryOutsideStroke)
        );
        assert_eq!(
            reason(Command::TrajectoryMove {
                to_m: 0.2,
                time_s: 0.0
            }),
            Err(RejectReason::InvalidTrajectory)
        );
        assert_eq!(
            reason(Command::TrajectoryMove {
                to_m: 0.2,
                time_s: 1.0
            }),
            Ok(())
        );
        let short = CommandLimits {
            stroke_m: 0.2,
            ..limits
        };
        assert_eq!(
            Command::TrajectoryMove {
                to_m: 0.5,
                time_s: 1.0
            }
            .validate(&short)
            .map_err(|r| r.reason),
            Err(RejectReason::TrajectoryOutsideStroke)
        );
    }

    #[test]
    fn state_rules() {
        assert_eq!(Command::Arm.check_state(MachineState::Ready), Ok(()));
        assert_eq!(
            Command::Arm
                .check_state(MachineState::Fault)
                .unwrap_err()
                .reason,
            RejectReason::ArmWhileFaulted
        );
        assert_eq!(
            Command::Arm
                .check_state(MachineState::Boot)
                .unwrap_err()
                .reason,
            RejectReason::NotReady
        );
        assert_eq!(Command::Reset.check_state(MachineState::Fault), Ok(()));
        assert_eq!(
            Command::Reset
                .check_state(MachineState::Ready)
                .unwrap_err()
                .reason,
            RejectReason::NotFaulted
        );
        assert_eq!(Command::Disarm.check_state(MachineState::Fault), Ok(()));
    }

    #[test]
    fn reject_reason_codes() {
        for code in 0..20 {
            if let Some(reason) = RejectReason::from_code(code) {
                assert_eq!(reason as u32, code);
            }
        }
        assert_eq!(RejectReason::from_code(15), Some(RejectReason::Busy));
    }
}
