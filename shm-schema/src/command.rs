//! The `command` service: requests from the supervisor, answers from the daemon, and the one set
//! of validation rules that the daemon, the supervisor and the tests share.
//!
//! On the wire a request is a fixed [`CommandRequest`] (a kind code, an argument code and three
//! numbers). [`CommandRequest::decode`] turns it into a typed [`Command`] or a [`DecodeError`];
//! [`Command::validate`] applies the value rules (positive gains, trajectories inside the
//! stroke); [`Command::check_state`] the state rules (arm only from Ready, reset only from
//! Fault). [`CommandRequest::from_bytes`] decodes raw bytes and never panics (a fuzz target).

mod response;
mod rules;
mod wire;

pub use response::CommandResponse;
pub use rules::{CommandLimits, RejectReason, Rejection};
pub use wire::{CommandKind, CommandRequest, DecodeError, COMMAND_REQUEST_SIZE};

use serde::{Deserialize, Serialize};

use crate::state::ControlLaw;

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

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_of_names() {
        for key in GainKey::ALL {
            assert_eq!(GainKey::from_name(key.name()), Some(key));
            assert_eq!(GainKey::from_code(key as u32), Some(key));
        }
    }
}
