//! The plant's plain data: the state it integrates ([`PlantState`]), the end stop it rests
//! against ([`EndStop`]) and the true signals at one instant ([`PlantSignals`]).

use pneumatics::model::FlowMaxima;
use serde::{Deserialize, Serialize};

/// The plant's state: plain data, `Copy`, everything SI.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct PlantState {
    /// Simulated time, s.
    pub time_s: f64,
    /// Piston position y, m, in [0, L].
    pub position_m: f64,
    /// Piston velocity, m/s.
    pub velocity_mps: f64,
    /// Chamber 1 pressure, Pa absolute.
    pub p1_pa: f64,
    /// Chamber 2 pressure, Pa absolute.
    pub p2_pa: f64,
    /// LuGre bristle deflection z, m.
    pub bristle_z_m: f64,
    /// Spool position (normalized opening, 1 = fully open towards chamber 1); equals the
    /// command after each step when the spool dynamics are off.
    pub spool_position: f64,
    /// Spool velocity, 1/s.
    pub spool_velocity_per_s: f64,
}

/// Which end stop the piston rests against, if any.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum EndStop {
    /// Not at a stop (or leaving one).
    None,
    /// At y = 0, moving or pushed towards it.
    Lower,
    /// At y = L, moving or pushed towards it.
    Upper,
}

/// True values of the plant at one instant, for logs and the controller's "exact" mode.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct PlantSignals {
    /// Piston acceleration y_dd, m/s^2 (eq. 1, 0 into an end stop).
    pub acceleration_mps2: f64,
    /// LuGre friction force, N (positive opposes positive motion).
    pub friction_n: f64,
    /// Mass flow into chamber 1, kg/s.
    pub q1_kgps: f64,
    /// Mass flow into chamber 2, kg/s.
    pub q2_kgps: f64,
    /// Chamber 1 pressure rate, Pa/s (eq. 2).
    pub p1_rate_pa_per_s: f64,
    /// Chamber 2 pressure rate, Pa/s (eq. 3).
    pub p2_rate_pa_per_s: f64,
    /// Bristle deflection rate z_dot, m/s.
    pub bristle_rate_mps: f64,
    /// Valve opening in [-1, 1] that produced the flows (command, or spool position).
    pub valve_opening: f64,
    /// Regressors `[f1^1 f1^2 f2^1 f2^2]` with `q_i^j = Q_i^j f_i^j` (eq. 17; for the ISO valve
    /// the effective ones, see [`crate::valve`]).
    pub regressors: [f64; 4],
    /// Flow maxima `[Q1^1 Q1^2 Q2^1 Q2^2]`, kg/s (true ones; effective for the ISO valve).
    pub flow_maxima: FlowMaxima,
    /// End stop the piston rests against.
    pub end_stop: EndStop,
}
