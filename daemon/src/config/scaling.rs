//! `[scaling]`: raw counts to SI for the sensors ([`io_drivers::scaling::LinearScale`], the
//! defaults of pneuma-daq.dbc) and, for a CiA 401 module, the valve output's raw range
//! (`[scaling.valve]`, [`ValveScaling`]). The sensor part is the io-drivers
//! [`SensorScaling`], given out by [`ScalingConfig::sensors`].

use io_drivers::scaling::LinearScale;
use io_drivers::SensorScaling;
use serde::{Deserialize, Serialize};

pub use super::cia401::ValveScaling;

/// `[scaling]`. Every key optional (the defaults of pneuma-daq.dbc; the valve's those of the
/// CiA 401 emulator).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ScalingConfig {
    /// Piston position, m.
    pub position: LinearScale,
    /// Chamber 1 pressure, Pa absolute.
    pub p1: LinearScale,
    /// Chamber 2 pressure, Pa absolute.
    pub p2: LinearScale,
    /// Supply pressure, Pa absolute.
    pub supply: LinearScale,
    /// Air temperature, K (pneuma profile only).
    pub temperature: LinearScale,
    /// The valve output of a CiA 401 module (`bus.profile = "cia401"` only).
    pub valve: ValveScaling,
}

impl Default for ScalingConfig {
    fn default() -> Self {
        let s = SensorScaling::default();
        Self {
            position: s.position,
            p1: s.p1,
            p2: s.p2,
            supply: s.supply,
            temperature: s.temperature,
            valve: ValveScaling::default(),
        }
    }
}

impl ScalingConfig {
    /// The sensor channels.
    pub fn sensors(&self) -> SensorScaling {
        SensorScaling {
            position: self.position,
            p1: self.p1,
            p2: self.p2,
            supply: self.supply,
            temperature: self.temperature,
        }
    }
}
