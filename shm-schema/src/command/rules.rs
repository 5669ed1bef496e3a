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
mod tests {
    use super::*;

    use crate::command::{GainKey, GainSet};

    /// The rules' boundaries: a value exactly at a limit is accepted, one past it refused (the
    /// window here is [0.25, 0.75] m, binary-exact).
    #[test]
    fn limits_are_inclusive_and_each_bound_is_checked_on_its_own() {
        let limits = CommandLimits {
            margin_m: 0.25,
            ..CommandLimits::default()
        };
        assert_eq!(limits.window(), (0.25, 0.75));
        let reason = |command: Command| command.validate(&limits).map_err(|r| r.reason);
        let sine = |amplitude_m, offset_m| Command::TrajectorySine {
            amplitude_m,
            omega_rad_s: 1.0,
            offset_m,
        };
        // a sine spanning the window exactly, and a hold (amplitude 0)
        assert_eq!(reason(sine(0.25, 0.5)), Ok(()));
        assert_eq!(reason(sine(0.0, 0.5)), Ok(()));
        // past the low end only, past the high end only
        assert_eq!(
            reason(sine(0.1, 0.3)),
            Err(RejectReason::TrajectoryOutsideStroke)
        );
        assert_eq!(
            reason(sine(0.1, 0.7)),
            Err(RejectReason::TrajectoryOutsideStroke)
        );
        let to = |to_m, time_s| Command::TrajectoryMove { to_m, time_s };
        assert_eq!(reason(to(0.25, 1.0)), Ok(()));
        assert_eq!(reason(to(0.75, 1.0)), Ok(()));
        assert_eq!(reason(to(0.5, limits.min_move_time_s)), Ok(()));
        assert_eq!(
            reason(to(0.5, limits.min_move_time_s * 0.99)),
            Err(RejectReason::InvalidTrajectory)
        );
        // one value not finite is enough
        assert_eq!(reason(to(0.5, f64::NAN)), Err(RejectReason::NotFinite));
        assert_eq!(reason(to(f64::INFINITY, 1.0)), Err(RejectReason::NotFinite));
    }

    /// Every wire code has its own snake_case name (the supervisor prints and the logger
    /// records them), and the code round-trips.
    #[test]
    fn each_reject_reason_has_its_own_snake_case_name() {
        let reasons: Vec<RejectReason> = (0..64).filter_map(RejectReason::from_code).collect();
        assert!(reasons.len() >= 20, "{reasons:?}");
        let mut names: Vec<&str> = reasons.iter().map(|r| r.name()).collect();
        for (reason, name) in reasons.iter().zip(&names) {
            assert_eq!(RejectReason::from_code(*reason as u32), Some(*reason));
            assert!(
                !name.is_empty() && name.chars().all(|c| c.is_ascii_lowercase() || c == '_'),
                "{reason:?}: {name:?}"
            );
        }
        assert_eq!(RejectReason::LimitExceeded.name(), "limit_exceeded");
        names.sort_unstable();
        names.dedup();
        assert_eq!(names.len(), reasons.len(), "names are not distinct");
    }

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
                value: 50.0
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
    fn sines_beyond_the_axis_are_rejected_naming_the_limit() {
        let limits = CommandLimits::default();
        let r = Command::TrajectorySine {
            amplitude_m: 0.45,
            omega_rad_s: 50.0,
            offset_m: 0.5,
        }
        .validate(&limits)
        .unwrap_err();
        assert_eq!(r.reason, RejectReason::LimitExceeded);
        assert_eq!(
            r.text,
            "peak speed 22.5 m/s exceeds limits.max_speed_mps = 2 m/s"
        );
        // 0.04 m at 30 rad/s: 1.2 m/s, 36 m/s^2; at 40 rad/s 1.6 m/s, 64 m/s^2 (> 50)
        let limits = CommandLimits {
            max_acceleration_mps2: 50.0,
            ..limits
        };
        let sine = |omega_rad_s| Command::TrajectorySine {
            amplitude_m: 0.04,
            omega_rad_s,
            offset_m: 0.5,
        };
        assert_eq!(sine(30.0).validate(&limits), Ok(()));
        let r = sine(40.0).validate(&limits).unwrap_err();
        assert!(
            r.text.contains("limits.max_acceleration_mps2 = 50"),
            "{}",
            r.text
        );
    }

    #[test]
    fn a_gain_set_is_checked_whole() {
        let limits = CommandLimits::default();
        let set = GainSet::default()
            .with(GainKey::Kp, 50.0)
            .with(GainKey::Phi, -1.0);
        let r = Command::SetGains(set).validate(&limits).unwrap_err();
        assert_eq!(r.reason, RejectReason::NonPositiveGain);
        assert!(r.text.contains("phi") && r.text.contains("nothing applied"));
        let r = Command::SetGain {
            key: GainKey::Kp,
            value: 1e9,
        }
        .validate(&limits)
        .unwrap_err();
        assert_eq!(r.reason, RejectReason::GainOutOfRange);
        assert_eq!(r.text, "kp 1000000000 exceeds limits.gains.kp = 400");
        assert_eq!(
            Command::SetGains(GainSet::default())
                .validate(&limits)
                .map_err(|r| r.reason),
            Err(RejectReason::UnknownGain)
        );
    }

    #[test]
    fn the_state_table() {
        use MachineState::*;
        let sine = Command::TrajectorySine {
            amplitude_m: 0.1,
            omega_rad_s: 1.0,
            offset_m: 0.5,
        };
        let gains = Command::SetGains(GainSet::default().with(GainKey::Kp, 50.0));
        let reason = |c: Command, s: MachineState| c.check_state(s).map_err(|r| r.reason);
        for state in [Boot, PreOperational, Ready, Running, Fault] {
            assert_eq!(reason(Command::Disarm, state), Ok(()));
            assert_eq!(reason(gains, state), Ok(()));
            assert_eq!(
                reason(Command::Adaptation(crate::AdaptationMode::Off), state),
                Ok(())
            );
            let trajectory_ok = matches!(state, Ready | Running);
            assert_eq!(
                reason(sine, state),
                if trajectory_ok {
                    Ok(())
                } else {
                    Err(RejectReason::WrongState)
                }
            );
        }
        let r = sine.check_state(Fault).unwrap_err();
        assert!(r.text.contains("state Fault"), "{}", r.text);
        // each refusal's text says why, naming the state where it matters
        let text = |c: Command, s: MachineState| c.check_state(s).unwrap_err().text;
        assert_eq!(text(Command::Reset, Ready), "nothing to reset in Ready");
        assert_eq!(
            text(Command::Arm, PreOperational),
            "cannot arm in PreOperational"
        );
        assert_eq!(
            text(Command::Arm, Fault),
            "cannot arm while faulted: reset first"
        );
        assert_eq!(text(Command::Arm, Running), "already running");
        assert_eq!(
            reason(Command::Arm, Running),
            Err(RejectReason::AlreadyRunning)
        );
        assert_eq!(
            reason(Command::Arm, PreOperational),
            Err(RejectReason::NotReady)
        );
    }

    #[test]
    fn reject_reason_codes() {
        for code in 0..20 {
            if let Some(reason) = RejectReason::from_code(code) {
                assert_eq!(reason as u32, code);
            }
        }
        assert_eq!(RejectReason::from_code(15), Some(RejectReason::Busy));
        assert_eq!(RejectReason::from_code(19), Some(RejectReason::Expired));
    }
}
