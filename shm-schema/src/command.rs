//! The `command` service: requests from the supervisor, answers from the daemon, and the one set
//! of validation rules that the daemon, the supervisor and the tests share.
//!
//! On the wire a request is a fixed [`CommandRequest`] (a kind code, an argument code and three
//! numbers). [`CommandRequest::decode`] turns it into a typed [`Command`] or a [`DecodeError`];
//! [`Command::validate`] applies the value rules (positive gains, trajectories inside the
//! stroke); [`Command::check_state`] the state rules (arm only from Ready, reset only from
//! Fault). [`CommandRequest::from_bytes`] decodes raw bytes and never panics (a fuzz target).

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::names::SCHEMA_VERSION;
use crate::state::{ControlLaw, MachineState};
use crate::text::FixedText;

/// Wire code of a command.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum CommandKind {
    /// Start control (Ready -> Running).
    Arm = 1,
    /// Stop control, valve to the safe command (Running -> Ready).
    Disarm = 2,
    /// Clear latched faults (Fault -> Ready).
    Reset = 3,
    /// Select the pneumatic law; `arg_code` = [`ControlLaw`] code.
    SetLaw = 4,
    /// y_d = offset + amplitude*sin(omega*t); `values` = [amplitude m, omega rad/s, offset m].
    TrajectorySine = 5,
    /// Smooth point-to-point move; `values` = [target m, duration s, unused].
    TrajectoryMove = 6,
    /// Set one controller gain; `arg_code` = [`GainKey`] code, `values[0]` = value.
    SetGain = 7,
    /// Adaptation on/off/reset; `arg_code` = [`AdaptationMode`] code.
    Adaptation = 8,
}

impl CommandKind {
    /// The kind with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        [
            Self::Arm,
            Self::Disarm,
            Self::Reset,
            Self::SetLaw,
            Self::TrajectorySine,
            Self::TrajectoryMove,
            Self::SetGain,
            Self::Adaptation,
        ]
        .into_iter()
        .find(|kind| *kind as u32 == code)
    }

    /// Short name, e.g. `arm`, `set_gain`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Arm => "arm",
            Self::Disarm => "disarm",
            Self::Reset => "reset",
            Self::SetLaw => "set_law",
            Self::TrajectorySine => "trajectory_sine",
            Self::TrajectoryMove => "trajectory_move",
            Self::SetGain => "set_gain",
            Self::Adaptation => "adaptation",
        }
    }
}

/// The controller gains that can be set at run time (paper Table 2). Units as in the daemon's
/// configuration (SI; see docs/model.md#gains-and-their-units on the paper's units).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum GainKey {
    /// K_p, proportional pressure gain of eq. (14) [1/s].
    Kp = 1,
    /// K_D, mechanical damping gain of eq. (12) [N s/m].
    Kd = 2,
    /// lambda, of eq. (13) [1/s].
    Lambda = 3,
    /// k, robust gain of the variable structure law eq. (15) [Pa/s].
    K = 4,
    /// Phi, boundary layer of eq. (16) [Pa].
    Phi = 5,
}

impl GainKey {
    /// Every key, in code order.
    pub const ALL: [Self; 5] = [Self::Kp, Self::Kd, Self::Lambda, Self::K, Self::Phi];

    /// The key with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|key| *key as u32 == code)
    }

    /// Name as on the command line: `kp`, `kd`, `lambda`, `k`, `phi`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Kp => "kp",
            Self::Kd => "kd",
            Self::Lambda => "lambda",
            Self::K => "k",
            Self::Phi => "phi",
        }
    }

    /// Parses a name as printed by [`Self::name`] (case-insensitive).
    pub fn from_name(name: &str) -> Option<Self> {
        let name = name.to_ascii_lowercase();
        Self::ALL.into_iter().find(|key| key.name() == name)
    }
}

/// What an adaptation command does.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum AdaptationMode {
    /// Turn the Q_hat update (eq. 20) on.
    On = 1,
    /// Freeze Q_hat.
    Off = 2,
    /// Q_hat back to its initial value, P back to P(0).
    Reset = 3,
}

impl AdaptationMode {
    /// The mode with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::On),
            2 => Some(Self::Off),
            3 => Some(Self::Reset),
            _ => None,
        }
    }

    /// `on`, `off` or `reset`.
    pub fn name(self) -> &'static str {
        match self {
            Self::On => "on",
            Self::Off => "off",
            Self::Reset => "reset",
        }
    }
}

/// A decoded, typed command. SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub enum Command {
    /// Start control.
    Arm,
    /// Stop control.
    Disarm,
    /// Clear latched faults.
    Reset,
    /// Select the pneumatic law (bumpless switch is the daemon's job).
    SetLaw(ControlLaw),
    /// y_d(t) = offset + amplitude*sin(omega*t).
    TrajectorySine {
        /// Amplitude [m].
        amplitude_m: f64,
        /// Angular frequency [rad/s].
        omega_rad_s: f64,
        /// Centre position [m].
        offset_m: f64,
    },
    /// Smooth move from the current position to `to_m` in `time_s`.
    TrajectoryMove {
        /// Target position [m].
        to_m: f64,
        /// Duration of the move [s].
        time_s: f64,
    },
    /// Set one gain.
    SetGain {
        /// Which gain.
        key: GainKey,
        /// New value (units of the key).
        value: f64,
    },
    /// Adaptation on/off/reset.
    Adaptation(AdaptationMode),
}

impl Command {
    /// The wire kind.
    pub fn kind(&self) -> CommandKind {
        match self {
            Self::Arm => CommandKind::Arm,
            Self::Disarm => CommandKind::Disarm,
            Self::Reset => CommandKind::Reset,
            Self::SetLaw(_) => CommandKind::SetLaw,
            Self::TrajectorySine { .. } => CommandKind::TrajectorySine,
            Self::TrajectoryMove { .. } => CommandKind::TrajectoryMove,
            Self::SetGain { .. } => CommandKind::SetGain,
            Self::Adaptation(_) => CommandKind::Adaptation,
        }
    }

    /// The wire form of this command with `request_id`.
    pub fn to_request(&self, request_id: u64) -> CommandRequest {
        let (arg_code, values) = match *self {
            Self::Arm | Self::Disarm | Self::Reset => (0, [0.0; 3]),
            Self::SetLaw(law) => (law as u32, [0.0; 3]),
            Self::TrajectorySine {
                amplitude_m,
                omega_rad_s,
                offset_m,
            } => (0, [amplitude_m, omega_rad_s, offset_m]),
            Self::TrajectoryMove { to_m, time_s } => (0, [to_m, time_s, 0.0]),
            Self::SetGain { key, value } => (key as u32, [value, 0.0, 0.0]),
            Self::Adaptation(mode) => (mode as u32, [0.0; 3]),
        };
        CommandRequest {
            schema_version: SCHEMA_VERSION,
            kind: self.kind() as u32,
            request_id,
            arg_code,
            reserved: 0,
            values,
        }
    }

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

/// Why a command was rejected (wire code in [`CommandResponse::reason`]).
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

/// Why a [`CommandRequest`] could not be decoded.
#[derive(Debug, Clone, Copy, PartialEq, Eq, thiserror::Error)]
pub enum DecodeError {
    #[error("request is {got} bytes, expected {expected}")]
    WrongLength { got: usize, expected: usize },
    #[error("request has schema version {got}, this daemon speaks {expected}")]
    SchemaMismatch { got: u32, expected: u32 },
    #[error("unknown command kind {0}")]
    UnknownCommand(u32),
    #[error("unknown control law code {0}")]
    UnknownLaw(u32),
    #[error("unknown gain key code {0}")]
    UnknownGain(u32),
    #[error("unknown adaptation mode code {0}")]
    UnknownAdaptationMode(u32),
}

impl DecodeError {
    /// The matching rejection, to answer the client with.
    pub fn rejection(&self) -> Rejection {
        let reason = match self {
            Self::WrongLength { .. } => RejectReason::Malformed,
            Self::SchemaMismatch { .. } => RejectReason::SchemaMismatch,
            Self::UnknownCommand(_) => RejectReason::UnknownCommand,
            Self::UnknownLaw(_) => RejectReason::UnknownLaw,
            Self::UnknownGain(_) => RejectReason::UnknownGain,
            Self::UnknownAdaptationMode(_) => RejectReason::UnknownAdaptationMode,
        };
        Rejection::new(reason, &self.to_string())
    }
}

/// A command request on the wire (48 bytes, native byte order as everything in shared memory).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.CommandRequest.v1")]
pub struct CommandRequest {
    /// [`SCHEMA_VERSION`] of the client.
    pub schema_version: u32,
    /// [`CommandKind`] code.
    pub kind: u32,
    /// Client-chosen id, echoed in the response.
    pub request_id: u64,
    /// Kind-specific code: [`ControlLaw`], [`GainKey`] or [`AdaptationMode`] (else 0).
    pub arg_code: u32,
    /// Always 0.
    pub reserved: u32,
    /// Kind-specific numbers in SI units (see [`CommandKind`]).
    pub values: [f64; 3],
}

/// Size of a [`CommandRequest`] on the wire [bytes].
pub const COMMAND_REQUEST_SIZE: usize = std::mem::size_of::<CommandRequest>();

impl CommandRequest {
    /// Reads a request from `bytes` laid out as the `#[repr(C)]` struct in native byte order.
    /// Never panics; only the length is checked here, the content by [`Self::decode`].
    pub fn from_bytes(bytes: &[u8]) -> Result<Self, DecodeError> {
        if bytes.len() != COMMAND_REQUEST_SIZE {
            return Err(DecodeError::WrongLength {
                got: bytes.len(),
                expected: COMMAND_REQUEST_SIZE,
            });
        }
        let u32_at = |at: usize| {
            let mut word = [0u8; 4];
            word.copy_from_slice(&bytes[at..at + 4]);
            u32::from_ne_bytes(word)
        };
        let u64_at = |at: usize| {
            let mut word = [0u8; 8];
            word.copy_from_slice(&bytes[at..at + 8]);
            u64::from_ne_bytes(word)
        };
        Ok(Self {
            schema_version: u32_at(0),
            kind: u32_at(4),
            request_id: u64_at(8),
            arg_code: u32_at(16),
            reserved: u32_at(20),
            values: [
                f64::from_bits(u64_at(24)),
                f64::from_bits(u64_at(32)),
                f64::from_bits(u64_at(40)),
            ],
        })
    }

    /// The bytes [`Self::from_bytes`] reads.
    pub fn to_bytes(&self) -> [u8; COMMAND_REQUEST_SIZE] {
        let mut bytes = [0u8; COMMAND_REQUEST_SIZE];
        bytes[0..4].copy_from_slice(&self.schema_version.to_ne_bytes());
        bytes[4..8].copy_from_slice(&self.kind.to_ne_bytes());
        bytes[8..16].copy_from_slice(&self.request_id.to_ne_bytes());
        bytes[16..20].copy_from_slice(&self.arg_code.to_ne_bytes());
        bytes[20..24].copy_from_slice(&self.reserved.to_ne_bytes());
        for (index, value) in self.values.iter().enumerate() {
            let at = 24 + 8 * index;
            bytes[at..at + 8].copy_from_slice(&value.to_bits().to_ne_bytes());
        }
        bytes
    }

    /// The typed command, after checking the schema version and every code.
    pub fn decode(&self) -> Result<Command, DecodeError> {
        if self.schema_version != SCHEMA_VERSION {
            return Err(DecodeError::SchemaMismatch {
                got: self.schema_version,
                expected: SCHEMA_VERSION,
            });
        }
        let kind =
            CommandKind::from_code(self.kind).ok_or(DecodeError::UnknownCommand(self.kind))?;
        let [a, b, c] = self.values;
        Ok(match kind {
            CommandKind::Arm => Command::Arm,
            CommandKind::Disarm => Command::Disarm,
            CommandKind::Reset => Command::Reset,
            CommandKind::SetLaw => Command::SetLaw(
                ControlLaw::from_code(self.arg_code)
                    .ok_or(DecodeError::UnknownLaw(self.arg_code))?,
            ),
            CommandKind::TrajectorySine => Command::TrajectorySine {
                amplitude_m: a,
                omega_rad_s: b,
                offset_m: c,
            },
            CommandKind::TrajectoryMove => Command::TrajectoryMove { to_m: a, time_s: b },
            CommandKind::SetGain => Command::SetGain {
                key: GainKey::from_code(self.arg_code)
                    .ok_or(DecodeError::UnknownGain(self.arg_code))?,
                value: a,
            },
            CommandKind::Adaptation => Command::Adaptation(
                AdaptationMode::from_code(self.arg_code)
                    .ok_or(DecodeError::UnknownAdaptationMode(self.arg_code))?,
            ),
        })
    }
}

/// The daemon's answer to one request.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.CommandResponse.v1")]
pub struct CommandResponse {
    /// [`SCHEMA_VERSION`] of the daemon.
    pub schema_version: u32,
    /// 1 accepted, 0 rejected.
    pub accepted: u32,
    /// The request's `request_id`.
    pub request_id: u64,
    /// [`RejectReason`] code (0 when accepted).
    pub reason: u32,
    /// [`crate::MachineState`] code after handling the request.
    pub machine_state: u32,
    /// Explanation (rejections) or confirmation (accepts).
    pub text: FixedText,
}

impl CommandResponse {
    /// An acceptance of request `request_id`.
    pub fn accepted(request_id: u64, state: MachineState, text: &str) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            accepted: 1,
            request_id,
            reason: RejectReason::None as u32,
            machine_state: state as u32,
            text: FixedText::new(text),
        }
    }

    /// A rejection of request `request_id`.
    pub fn rejected(request_id: u64, state: MachineState, rejection: &Rejection) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            accepted: 0,
            request_id,
            reason: rejection.reason as u32,
            machine_state: state as u32,
            text: FixedText::new(&rejection.text),
        }
    }

    /// Whether the command was accepted.
    pub fn is_accepted(&self) -> bool {
        self.accepted == 1
    }

    /// The decoded reason (`None` for an unknown code).
    pub fn reject_reason(&self) -> Option<RejectReason> {
        RejectReason::from_code(self.reason)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn every_command() -> Vec<Command> {
        vec![
            Command::Arm,
            Command::Disarm,
            Command::Reset,
            Command::SetLaw(ControlLaw::VariableStructure),
            Command::TrajectorySine {
                amplitude_m: 0.45,
                omega_rad_s: 2.0,
                offset_m: 0.5,
            },
            Command::TrajectoryMove {
                to_m: 0.3,
                time_s: 1.5,
            },
            Command::SetGain {
                key: GainKey::Lambda,
                value: 30.0,
            },
            Command::Adaptation(AdaptationMode::Reset),
        ]
    }

    #[test]
    fn every_command_round_trips_through_bytes() {
        for (id, command) in every_command().into_iter().enumerate() {
            let request = command.to_request(id as u64);
            let back = CommandRequest::from_bytes(&request.to_bytes()).unwrap();
            assert_eq!(back, request);
            assert_eq!(back.decode(), Ok(command));
        }
    }

    #[test]
    fn wire_size_is_fixed() {
        assert_eq!(COMMAND_REQUEST_SIZE, 48);
        assert_eq!(
            CommandRequest::from_bytes(&[0; 47]),
            Err(DecodeError::WrongLength {
                got: 47,
                expected: 48
            })
        );
    }

    #[test]
    fn unknown_codes_are_refused() {
        let mut request = Command::SetLaw(ControlLaw::Proportional).to_request(1);
        request.arg_code = 9;
        assert_eq!(request.decode(), Err(DecodeError::UnknownLaw(9)));
        assert_eq!(
            request.decode().unwrap_err().rejection().reason,
            RejectReason::UnknownLaw
        );
        request.kind = 42;
        assert_eq!(request.decode(), Err(DecodeError::UnknownCommand(42)));
        request.schema_version = SCHEMA_VERSION + 1;
        assert!(matches!(
            request.decode(),
            Err(DecodeError::SchemaMismatch { .. })
        ));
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
    fn codes_of_names() {
        for key in GainKey::ALL {
            assert_eq!(GainKey::from_name(key.name()), Some(key));
            assert_eq!(GainKey::from_code(key as u32), Some(key));
        }
        for code in 0..20 {
            if let Some(reason) = RejectReason::from_code(code) {
                assert_eq!(reason as u32, code);
            }
        }
        assert_eq!(RejectReason::from_code(15), Some(RejectReason::Busy));
    }
}
