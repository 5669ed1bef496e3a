//! The `state` service: one [`StateSample`] per control cycle, and the small enums it refers to.
//!
//! Enumerations are stored as plain integer codes (`u32`) so that a value written by a foreign
//! or newer process can never be an invalid Rust enum in shared memory; the typed views
//! ([`StateSample::machine_state`], ...) decode them.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::names::SCHEMA_VERSION;

/// Time after the arm from which the tracking figures count, s: one definition for the
/// daemon's `--stats-json` (`tracking_error_mm.max_after_2s`), `pneumad simulate`'s
/// `*_after_2s` figures, `pneumad replay --closed-loop` and the logger's plot.
pub const TRACKING_WINDOW_START_S: f64 = 2.0;

/// The daemon's safety state machine (docs/design.md#safety-state-machine).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum MachineState {
    /// Starting: configuration loaded, bus not yet up.
    Boot = 0,
    /// Bus up and DAQ heartbeat seen; sensors not yet valid.
    PreOperational = 1,
    /// Sensors valid, valve at the safe command; waiting for `arm`.
    Ready = 2,
    /// Control active.
    Running = 3,
    /// Latched fault; valve safe; needs `reset`.
    Fault = 4,
}

impl MachineState {
    /// Every state, in code order.
    pub const ALL: [Self; 5] = [
        Self::Boot,
        Self::PreOperational,
        Self::Ready,
        Self::Running,
        Self::Fault,
    ];

    /// The state with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        Self::ALL.into_iter().find(|state| *state as u32 == code)
    }

    /// Human-readable name, e.g. `Running`.
    pub fn name(self) -> &'static str {
        match self {
            Self::Boot => "Boot",
            Self::PreOperational => "PreOperational",
            Self::Ready => "Ready",
            Self::Running => "Running",
            Self::Fault => "Fault",
        }
    }
}

/// The pneumatic control law (docs/model.md#controller).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[repr(u32)]
pub enum ControlLaw {
    /// Proportional law with feedback linearization, paper eq. (14).
    Proportional = 1,
    /// Variable structure law with boundary layer, paper eqs. (15)-(16).
    VariableStructure = 2,
}

impl ControlLaw {
    /// The law with wire code `code`, if any.
    pub fn from_code(code: u32) -> Option<Self> {
        match code {
            1 => Some(Self::Proportional),
            2 => Some(Self::VariableStructure),
            _ => None,
        }
    }

    /// Short name as on the command line: `prop` or `vsc`.
    pub fn short_name(self) -> &'static str {
        match self {
            Self::Proportional => "prop",
            Self::VariableStructure => "vsc",
        }
    }

    /// Parses `prop` or `vsc` (case-insensitive; `proportional`, `vs` also accepted).
    pub fn from_short_name(name: &str) -> Option<Self> {
        match name.to_ascii_lowercase().as_str() {
            "prop" | "proportional" | "p" => Some(Self::Proportional),
            "vsc" | "vs" | "variable-structure" => Some(Self::VariableStructure),
            _ => None,
        }
    }
}

/// Bitmask of active (latched) faults.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, Default, Serialize, Deserialize)]
#[serde(transparent)]
pub struct FaultFlags(pub u32);

impl FaultFlags {
    /// No valid sensor TPDO for N consecutive cycles.
    pub const SENSOR_TIMEOUT: Self = Self(1 << 0);
    /// End-to-end protection errors (CRC, counter, length) beyond the limit.
    pub const E2E_ERROR: Self = Self(1 << 1);
    /// DAQ heartbeat not seen within its timeout.
    pub const HEARTBEAT_LOST: Self = Self(1 << 2);
    /// Position outside the allowed range.
    pub const POSITION_LIMIT: Self = Self(1 << 3);
    /// A pressure outside the allowed range.
    pub const PRESSURE_LIMIT: Self = Self(1 << 4);
    /// Tracking error beyond the following-error limit.
    pub const FOLLOWING_ERROR: Self = Self(1 << 5);
    /// Repeated loop overruns.
    pub const OVERRUNS: Self = Self(1 << 6);
    /// CAN controller bus-off.
    pub const BUS_OFF: Self = Self(1 << 7);
    /// DAQ reported an emergency (EMCY frame).
    pub const DAQ_EMERGENCY: Self = Self(1 << 8);
    /// Operator-requested stop or other internal fault.
    pub const INTERNAL: Self = Self(1 << 9);
    /// The DAQ's TPDO2 status says its output is not following the enabled RPDOs (safe state
    /// set or enable clear) for longer than one cycle while Running.
    pub const DAQ_NOT_FOLLOWING: Self = Self(1 << 10);
    /// An RPDO1 on the bus that this daemon did not send (another master).
    pub const SECOND_MASTER: Self = Self(1 << 11);
    /// The loop stalled past the DAQ's RPDO deadline (a late wake-up or skipped deadlines).
    pub const STALL: Self = Self(1 << 12);
    /// The measured supply pressure left its configured window while Running.
    pub const SUPPLY_PRESSURE: Self = Self(1 << 13);

    /// Every named flag with its name, in bit order.
    pub const NAMED: [(Self, &'static str); 14] = [
        (Self::SENSOR_TIMEOUT, "sensor_timeout"),
        (Self::E2E_ERROR, "e2e_error"),
        (Self::HEARTBEAT_LOST, "heartbeat_lost"),
        (Self::POSITION_LIMIT, "position_limit"),
        (Self::PRESSURE_LIMIT, "pressure_limit"),
        (Self::FOLLOWING_ERROR, "following_error"),
        (Self::OVERRUNS, "overruns"),
        (Self::BUS_OFF, "bus_off"),
        (Self::DAQ_EMERGENCY, "daq_emergency"),
        (Self::INTERNAL, "internal"),
        (Self::DAQ_NOT_FOLLOWING, "daq_not_following"),
        (Self::SECOND_MASTER, "second_master"),
        (Self::STALL, "stall"),
        (Self::SUPPLY_PRESSURE, "supply_pressure"),
    ];

    /// No fault.
    pub const NONE: Self = Self(0);

    /// Whether no bit is set.
    pub fn is_empty(self) -> bool {
        self.0 == 0
    }

    /// Whether every bit of `other` is set here.
    pub fn contains(self, other: Self) -> bool {
        self.0 & other.0 == other.0
    }

    /// Union of both masks.
    pub fn union(self, other: Self) -> Self {
        Self(self.0 | other.0)
    }

    /// The names of the set bits (unknown bits as `bit<N>`).
    pub fn names(self) -> Vec<String> {
        (0..32)
            .filter(|bit| self.0 & (1 << bit) != 0)
            .map(|bit| {
                Self::NAMED
                    .iter()
                    .find(|(flag, _)| flag.0 == 1 << bit)
                    .map(|(_, name)| (*name).to_owned())
                    .unwrap_or_else(|| format!("bit{bit}"))
            })
            .collect()
    }
}

/// One control cycle as the daemon saw it. SI units: m, m/s, m/s^2, Pa (absolute), kg/s, s, ns.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.StateSample.v1")]
pub struct StateSample {
    /// [`SCHEMA_VERSION`] of the writer; receivers refuse other values.
    pub schema_version: u32,
    /// [`MachineState`] code.
    pub machine_state: u32,
    /// Cycle number, +1 per executed control cycle since the daemon's start (consecutive: a gap
    /// seen by a subscriber means samples lost on the way; skipped periods count in `overruns`).
    pub cycle: u64,
    /// CLOCK_MONOTONIC at this cycle's wake-up deadline t_k [ns].
    pub monotonic_ns: u64,
    /// Controller time since the start of the run [s].
    pub t_s: f64,
    /// [`FaultFlags`] bitmask of the latched faults.
    pub fault_flags: u32,
    /// [`ControlLaw`] code of the active pneumatic law.
    pub law: u32,
    /// Desired position y_d [m].
    pub y_d: f64,
    /// Desired velocity dy_d/dt [m/s].
    pub y_d_dot: f64,
    /// Measured position y [m].
    pub y: f64,
    /// Estimated velocity [m/s].
    pub y_dot: f64,
    /// Estimated acceleration [m/s^2].
    pub y_ddot: f64,
    /// Chamber 1 pressure, absolute [Pa].
    pub p1: f64,
    /// Chamber 2 pressure, absolute [Pa].
    pub p2: f64,
    /// Supply pressure, absolute [Pa].
    pub p_supply: f64,
    /// Pressure difference p_Delta = p1 - p2 [Pa] (paper eq. 8).
    pub p_delta: f64,
    /// Desired pressure difference p_Delta_d = g_d / A [Pa] (paper eqs. 8, 12).
    pub p_delta_d: f64,
    /// Tracking error y - y_d [m] (paper eq. 13, y tilde).
    pub tracking_error: f64,
    /// Velocity tracking error measure s [m/s] (paper eq. 13).
    pub s: f64,
    /// Desired pneumatic control u_hat [Pa/s] (paper eqs. 14-15).
    pub u_hat: f64,
    /// Normalized valve command u in [-1, 1] after the inversion of eq. (6).
    pub u: f64,
    /// Estimated flow maxima Q_hat [Q1_fill, Q1_exh, Q2_fill, Q2_exh] [kg/s] (paper eq. 18).
    pub q_hat: [f64; 4],
    /// Wake-up latency now - t_k, measured as cyclictest does [ns].
    pub wake_latency_ns: u64,
    /// Execution time of this cycle's work, wake-up to publish [ns].
    pub exec_time_ns: u64,
    /// Cumulative cycles without a valid sensor sample.
    pub missed_samples: u64,
    /// Cumulative periods missed by overruns (skipped deadlines).
    pub overruns: u64,
    /// 1 when |u| was saturated at 1 by the inversion, else 0.
    pub saturated: u8,
    /// 1 when the flow-rate adaptation (eqs. 18-20) is on, else 0.
    pub adaptation_on: u8,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 6],
}

impl Default for StateSample {
    fn default() -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            machine_state: MachineState::Boot as u32,
            cycle: 0,
            monotonic_ns: 0,
            t_s: 0.0,
            fault_flags: 0,
            law: ControlLaw::Proportional as u32,
            y_d: 0.0,
            y_d_dot: 0.0,
            y: 0.0,
            y_dot: 0.0,
            y_ddot: 0.0,
            p1: 0.0,
            p2: 0.0,
            p_supply: 0.0,
            p_delta: 0.0,
            p_delta_d: 0.0,
            tracking_error: 0.0,
            s: 0.0,
            u_hat: 0.0,
            u: 0.0,
            q_hat: [0.0; 4],
            wake_latency_ns: 0,
            exec_time_ns: 0,
            missed_samples: 0,
            overruns: 0,
            saturated: 0,
            adaptation_on: 0,
            reserved: [0; 6],
        }
    }
}

impl StateSample {
    /// The decoded state machine state, `None` for an unknown code.
    pub fn machine_state(&self) -> Option<MachineState> {
        MachineState::from_code(self.machine_state)
    }

    /// The decoded control law, `None` for an unknown code.
    pub fn law(&self) -> Option<ControlLaw> {
        ControlLaw::from_code(self.law)
    }

    /// The fault bitmask.
    pub fn faults(&self) -> FaultFlags {
        FaultFlags(self.fault_flags)
    }

    /// Whether the inversion saturated u.
    pub fn is_saturated(&self) -> bool {
        self.saturated != 0
    }

    /// Whether the adaptation is on.
    pub fn is_adaptation_on(&self) -> bool {
        self.adaptation_on != 0
    }

    /// Names of the scalar fields in CSV column order (q_hat expanded to q_hat_0..3); the values
    /// are [`Self::csv_values`].
    pub const CSV_COLUMNS: [&'static str; 34] = [
        "cycle",
        "monotonic_ns",
        "t_s",
        "machine_state",
        "fault_flags",
        "law",
        "y_d",
        "y_d_dot",
        "y",
        "y_dot",
        "y_ddot",
        "p1",
        "p2",
        "p_supply",
        "p_delta",
        "p_delta_d",
        "tracking_error",
        "s",
        "u_hat",
        "u",
        "saturated",
        "q_hat_0",
        "q_hat_1",
        "q_hat_2",
        "q_hat_3",
        "adaptation_on",
        "wake_latency_ns",
        "exec_time_ns",
        "missed_samples",
        "overruns",
        "schema_version",
        "machine_state_name",
        "law_name",
        "faults",
    ];

    /// The values of [`Self::CSV_COLUMNS`] as text (full precision floats).
    pub fn csv_values(&self) -> Vec<String> {
        let f = |value: f64| format!("{value:?}");
        vec![
            self.cycle.to_string(),
            self.monotonic_ns.to_string(),
            f(self.t_s),
            self.machine_state.to_string(),
            self.fault_flags.to_string(),
            self.law.to_string(),
            f(self.y_d),
            f(self.y_d_dot),
            f(self.y),
            f(self.y_dot),
            f(self.y_ddot),
            f(self.p1),
            f(self.p2),
            f(self.p_supply),
            f(self.p_delta),
            f(self.p_delta_d),
            f(self.tracking_error),
            f(self.s),
            f(self.u_hat),
            f(self.u),
            self.saturated.to_string(),
            f(self.q_hat[0]),
            f(self.q_hat[1]),
            f(self.q_hat[2]),
            f(self.q_hat[3]),
            self.adaptation_on.to_string(),
            self.wake_latency_ns.to_string(),
            self.exec_time_ns.to_string(),
            self.missed_samples.to_string(),
            self.overruns.to_string(),
            self.schema_version.to_string(),
            self.machine_state()
                .map_or("unknown", MachineState::name)
                .to_owned(),
            self.law()
                .map_or("unknown", ControlLaw::short_name)
                .to_owned(),
            self.faults().names().join("|"),
        ]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn codes_round_trip() {
        for state in MachineState::ALL {
            assert_eq!(MachineState::from_code(state as u32), Some(state));
        }
        assert_eq!(MachineState::from_code(99), None);
        assert_eq!(
            ControlLaw::from_short_name("VSC"),
            Some(ControlLaw::VariableStructure)
        );
        assert_eq!(ControlLaw::from_short_name("pid"), None);
        assert_eq!(ControlLaw::from_code(0), None);
    }

    #[test]
    fn fault_names() {
        let faults = FaultFlags::SENSOR_TIMEOUT
            .union(FaultFlags::BUS_OFF)
            .union(FaultFlags(1 << 30));
        assert_eq!(faults.names(), vec!["sensor_timeout", "bus_off", "bit30"]);
        assert!(faults.contains(FaultFlags::BUS_OFF));
        assert!(!faults.contains(FaultFlags::OVERRUNS));
        assert!(FaultFlags::NONE.is_empty());
    }

    #[test]
    fn csv_row_matches_header() {
        let sample = StateSample::default();
        assert_eq!(sample.csv_values().len(), StateSample::CSV_COLUMNS.len());
    }

    #[test]
    fn layout_is_fixed() {
        // 40 bytes of header, 14 f64 signals, q_hat, 4 counters, 2 flags + 6 padding
        assert_eq!(std::mem::size_of::<StateSample>(), 224);
        assert_eq!(std::mem::align_of::<StateSample>(), 8);
    }
}
