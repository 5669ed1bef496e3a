//! The `command` service: requests from the supervisor, answers from the daemon, and the one set
//! of validation rules that the daemon, the supervisor and the tests share.
//!
//! On the wire a request is a fixed [`CommandRequest`] (a kind code, an argument code and three
//! numbers). [`CommandRequest::decode`] turns it into a typed [`Command`] or a [`DecodeError`];
//! [`Command::validate`] applies the value rules (positive gains, trajectories inside the
//! stroke); [`Command::check_state`] the state rules (arm only from Ready, reset only from
//! Fault). [`CommandRequest::from_bytes`] decodes raw bytes and never panics (a fuzz target).

mod limits;
mod response;
mod rules;
mod wire;

pub use limits::{CommandLimits, GainRanges, Violation};
pub use response::CommandResponse;
pub use rules::{RejectReason, Rejection};
pub use wire::{CommandKind, CommandRequest, DecodeError, COMMAND_REQUEST_SIZE, REQUEST_VALUES};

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

/// A set of gains applied together, all or nothing ([`Command::SetGains`]): a value per
/// [`GainKey`], `None` for the keys the set leaves as they are.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct GainSet {
    values: [Option<f64>; 5],
}

impl GainSet {
    /// This set with `key` = `value` (replacing an earlier value of `key`).
    pub fn with(mut self, key: GainKey, value: f64) -> Self {
        self.values[key as usize - 1] = Some(value);
        self
    }

    /// The value of `key` in the set, if any.
    pub fn get(&self, key: GainKey) -> Option<f64> {
        self.values[key as usize - 1]
    }

    /// The keys and values of the set, in code order.
    pub fn iter(&self) -> impl Iterator<Item = (GainKey, f64)> + '_ {
        GainKey::ALL
            .into_iter()
            .filter_map(|key| self.get(key).map(|value| (key, value)))
    }

    /// No key set.
    pub fn is_empty(&self) -> bool {
        self.values.iter().all(Option::is_none)
    }

    /// Wire form of the keys: bit `code - 1` per key in the set.
    pub fn mask(&self) -> u32 {
        self.iter()
            .fold(0, |mask, (key, _)| mask | 1 << (key as u32 - 1))
    }

    /// Wire form of the values: `values[code - 1]` (0 for keys not in the set).
    pub fn wire_values(&self) -> [f64; wire::REQUEST_VALUES] {
        std::array::from_fn(|index| self.values[index].unwrap_or(0.0))
    }

    /// The set of a wire mask and values; `None` when the mask is empty or has unknown bits.
    pub fn from_wire(mask: u32, values: &[f64; wire::REQUEST_VALUES]) -> Option<Self> {
        if mask == 0 || mask >> GainKey::ALL.len() != 0 {
            return None;
        }
        let mut set = Self::default();
        for key in GainKey::ALL {
            if mask & 1 << (key as u32 - 1) != 0 {
                set = set.with(key, values[key as usize - 1]);
            }
        }
        Some(set)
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
    /// Set several gains, all or nothing (ramped while Running, at once otherwise).
    SetGains(GainSet),
}

impl Command {
    /// The gains this command sets: `SetGain` as a set of one, `SetGains` as is.
    pub fn gain_set(&self) -> Option<GainSet> {
        match *self {
            Self::SetGain { key, value } => Some(GainSet::default().with(key, value)),
            Self::SetGains(set) => Some(set),
            _ => None,
        }
    }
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
