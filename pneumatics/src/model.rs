//! The model of the pneumatic servo: the chamber equations (2)-(3), the pressure-difference
//! rate (5) with its two terms (6) and (7), and the reference valve flow model of eq. (17)
//! (docs/model.md#plant, docs/model.md#valve-flow-model). Newton's law (1)/(4) is integrated by
//! the plant emulator (`plant-emulator/src/plant/mod.rs`) and used by the motion observer
//! ([`crate::estimators::MotionObserver`]). Shared by the controller (which uses it with
//! *estimated* flow maxima) and the plant emulator (which uses it with the *true* ones).
//!
//! Conventions (docs/model.md#units-and-conventions): SI units, absolute pressures, `u` in
//! [-1, 1]; `u > 0` fills chamber 1 and exhausts chamber 2. `q_i` is the mass flow INTO chamber
//! `i`.
//! The flow-maxima vector is the paper's `Q = [Q1^1 Q1^2 Q2^1 Q2^2]` (chamber, process; process 1
//! is filling, process 2 exhausting), indexed by [`Q1_FILL`], [`Q1_EXH`], [`Q2_FILL`], [`Q2_EXH`].

use serde::{Deserialize, Serialize};

/// Index of `Q1^1` (chamber 1, filling) in a flow-maxima or regressor vector.
pub const Q1_FILL: usize = 0;
/// Index of `Q1^2` (chamber 1, exhausting).
pub const Q1_EXH: usize = 1;
/// Index of `Q2^1` (chamber 2, filling).
pub const Q2_FILL: usize = 2;
/// Index of `Q2^2` (chamber 2, exhausting).
pub const Q2_EXH: usize = 3;
/// Names of the four flow maxima, in vector order (for logs, CSV headers and config keys).
pub const FLOW_NAMES: [&str; 4] = ["q1_fill", "q1_exh", "q2_fill", "q2_exh"];

/// Maximum mass flow rates of the valve, `[Q1^1 Q1^2 Q2^1 Q2^2]` in kg/s (all positive).
pub type FlowMaxima = [f64; 4];

/// True flow maxima of the project's reference valve (docs/model.md#reference-plant), kg/s.
pub const REFERENCE_FLOW_MAXIMA: FlowMaxima = [0.0110, 0.0125, 0.0105, 0.0120];

/// Printed piston area of the paper, m^2 (Section 7).
pub const PAPER_AREA_M2: f64 = 4.19e-4;
/// Area of a 25 mm bore, m^2: what the dead volumes of the paper imply (the printed area may
/// have two digits swapped, docs/model.md#reference-plant). Selectable, not the default.
pub const BORE_25MM_AREA_M2: f64 = 4.909e-4;

/// Geometry, gas and supply of one cylinder + valve (the parameters eqs. (1)-(7) need;
/// docs/model.md#plant).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct CylinderParams {
    /// Piston area A, m^2 (same on both sides: a double-rod or equal-area model, as the paper).
    pub area_m2: f64,
    /// Stroke L, m.
    pub stroke_m: f64,
    /// Dead volume of chamber 1, V10, m^3.
    pub dead_volume_1_m3: f64,
    /// Dead volume of chamber 2, V20, m^3.
    pub dead_volume_2_m3: f64,
    /// Moving mass M (piston + load), kg.
    pub mass_kg: f64,
    /// Ratio of specific heats r (dimensionless).
    pub heat_ratio: f64,
    /// Gas constant of air R, J/(kg K).
    pub gas_constant: f64,
    /// Supply air temperature T, K.
    pub temperature_k: f64,
    /// Supply pressure p_s, Pa absolute.
    pub supply_pressure_pa: f64,
    /// Exhaust (atmospheric) pressure p_atm, Pa absolute.
    pub atm_pressure_pa: f64,
}

impl Default for CylinderParams {
    /// The paper's Section 7 values plus the project's supply (docs/model.md#reference-plant).
    fn default() -> Self {
        Self {
            area_m2: PAPER_AREA_M2,
            stroke_m: 1.0,
            dead_volume_1_m3: 1.96e-6,
            dead_volume_2_m3: 4.91e-6,
            mass_kg: 1.5,
            heat_ratio: 1.4,
            gas_constant: 286.9,
            temperature_k: 293.15,
            supply_pressure_pa: 7.0e5,
            atm_pressure_pa: 1.013e5,
        }
    }
}

/// A parameter that failed validation: the field's name and why.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("{field}: {reason}")]
pub struct InvalidParam {
    /// Config key of the bad field (dotted path relative to the struct).
    pub field: String,
    /// What is wrong with it.
    pub reason: String,
}

impl InvalidParam {
    /// A validation error for `field`.
    pub fn new(field: impl Into<String>, reason: impl Into<String>) -> Self {
        Self {
            field: field.into(),
            reason: reason.into(),
        }
    }
}

/// Checks that `value` is finite and strictly positive, naming `field` otherwise.
pub fn require_positive(field: &str, value: f64) -> Result<(), InvalidParam> {
    if !value.is_finite() {
        Err(InvalidParam::new(
            field,
            format!("must be finite, got {value}"),
        ))
    } else if value <= 0.0 {
        Err(InvalidParam::new(
            field,
            format!("must be > 0, got {value}"),
        ))
    } else {
        Ok(())
    }
}

impl CylinderParams {
    /// Every problem found, each naming its field (empty when valid).
    pub fn problems(&self) -> Vec<InvalidParam> {
        let mut out = Vec::new();
        for (name, value) in [
            ("area_m2", self.area_m2),
            ("stroke_m", self.stroke_m),
            ("dead_volume_1_m3", self.dead_volume_1_m3),
            ("dead_volume_2_m3", self.dead_volume_2_m3),
            ("mass_kg", self.mass_kg),
            ("gas_constant", self.gas_constant),
            ("temperature_k", self.temperature_k),
            ("supply_pressure_pa", self.supply_pressure_pa),
            ("atm_pressure_pa", self.atm_pressure_pa),
        ] {
            if let Err(e) = require_positive(name, value) {
                out.push(e);
            }
        }
        // r of a real gas: 1 (isothermal) to 5/3 (monatomic); air 1.4. An unphysical r (85.9)
        // made the plant NaN within a few steps: test `heat_ratio_must_be_physical` below and
        // `an_unphysical_heat_ratio_or_initial_speed_is_rejected_naming_the_key` in
        // plant-emulator/tests/fuzz_regressions.rs (docs/fuzzing.md).
        if !(self.heat_ratio.is_finite() && (1.0..=5.0 / 3.0).contains(&self.heat_ratio)) {
            out.push(InvalidParam::new(
                "heat_ratio",
                format!("must be in [1, 5/3] (air: 1.4), got {}", self.heat_ratio),
            ));
        }
        if self.supply_pressure_pa.is_finite()
            && self.atm_pressure_pa.is_finite()
            && self.supply_pressure_pa <= self.atm_pressure_pa
        {
            out.push(InvalidParam::new(
                "supply_pressure_pa",
                format!(
                    "must exceed atm_pressure_pa ({} Pa), got {} Pa",
                    self.atm_pressure_pa, self.supply_pressure_pa
                ),
            ));
        }
        out
    }

    /// `Ok` when valid, else the first problem.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        match self.problems().into_iter().next() {
            Some(e) => Err(e),
            None => Ok(()),
        }
    }

    /// Chamber volumes `(V1, V2)` at position `y`, m^3: V1 = A y + V10, V2 = A (L - y) + V20.
    #[inline]
    pub fn volumes(&self, position_m: f64) -> (f64, f64) {
        // the denominators of eqs. (2), (3), (6) and (7)
        (
            self.area_m2 * position_m + self.dead_volume_1_m3,
            self.area_m2 * (self.stroke_m - position_m) + self.dead_volume_2_m3,
        )
    }

    /// `r R T`, J/kg: the gain from mass flow over volume to pressure rate.
    #[inline]
    pub fn rrt(&self) -> f64 {
        self.heat_ratio * self.gas_constant * self.temperature_k
    }

    /// Chamber pressure rates `(p1_dot, p2_dot)`, Pa/s, eqs. (2)-(3).
    ///
    /// Their difference is eq. (5), `p_Delta' = p1_dot - p2_dot = h_hat + u_hat`, split into
    /// [`Self::h_hat`] (eq. (7)) and [`Self::u_hat_of_flows`] (eq. (6)); the property test
    /// `eq_5_is_eq_2_minus_eq_3` (tests/properties.rs) checks the identity.
    #[inline]
    pub fn pressure_rates(
        &self,
        position_m: f64,
        velocity_mps: f64,
        p1_pa: f64,
        p2_pa: f64,
        q1_kgps: f64,
        q2_kgps: f64,
    ) -> (f64, f64) {
        let (v1, v2) = self.volumes(position_m);
        let r = self.heat_ratio;
        let a = self.area_m2;
        let rrt = self.rrt();
        // eq. (2)
        let p1_dot = (-a * r * velocity_mps * p1_pa + rrt * q1_kgps) / v1;
        // eq. (3)
        let p2_dot = (a * r * velocity_mps * p2_pa + rrt * q2_kgps) / v2;
        (p1_dot, p2_dot)
    }

    /// The state-dependent part of the pressure-difference rate, eq. (7), Pa/s:
    /// `h = -r A y_dot (p1/V1 + p2/V2)`; the first term of eq. (5) (and of eq. (10)).
    #[inline]
    pub fn h_hat(&self, position_m: f64, velocity_mps: f64, p1_pa: f64, p2_pa: f64) -> f64 {
        let (v1, v2) = self.volumes(position_m);
        // eq. (7)
        -self.heat_ratio * self.area_m2 * velocity_mps * (p1_pa / v1 + p2_pa / v2)
    }

    /// The input-dependent part of the pressure-difference rate, eq. (6), Pa/s:
    /// `u_hat = r R T (q1/V1 - q2/V2)`; the second term of eq. (5) (and of eq. (10)).
    #[inline]
    pub fn u_hat_of_flows(&self, position_m: f64, q1_kgps: f64, q2_kgps: f64) -> f64 {
        let (v1, v2) = self.volumes(position_m);
        // eq. (6)
        self.rrt() * (q1_kgps / v1 - q2_kgps / v2)
    }

    /// Mass of air in chamber `i` from its pressure and volume (ideal gas at T), kg.
    #[inline]
    pub fn air_mass(&self, pressure_pa: f64, volume_m3: f64) -> f64 {
        // eq. (P5): m = p V / (R T)
        pressure_pa * volume_m3 / (self.gas_constant * self.temperature_k)
    }

    /// Normalized chamber pressure `x = clamp((p - p_atm)/(p_s - p_atm), 0, 1)`, the argument of
    /// the pressure functions of eq. (17) (docs/model.md#valve-flow-model).
    #[inline]
    pub fn normalized_pressure(&self, pressure_pa: f64) -> f64 {
        // eq. (P1)
        ((pressure_pa - self.atm_pressure_pa) / (self.supply_pressure_pa - self.atm_pressure_pa))
            .clamp(0.0, 1.0)
    }

    /// The regressors `f_i^j` of eq. (17) at pressures `p1, p2` and command `u`
    /// (`[f1^1 f1^2 f2^1 f2^2]`, each in [0, 1]; only the active process's two are non-zero).
    #[inline]
    pub fn flow_regressors(&self, p1_pa: f64, p2_pa: f64, command: f64) -> [f64; 4] {
        flow_regressors(
            self.normalized_pressure(p1_pa),
            self.normalized_pressure(p2_pa),
            command,
        )
    }
}

/// Pressure function of filling, `f_p_fill(x) = 1 - x^3`, x normalized pressure: the
/// project's `f_pi^fill` of eq. (17) (docs/model.md#valve-flow-model).
#[inline]
pub fn f_p_fill(x: f64) -> f64 {
    // eq. (P2)
    1.0 - x * x * x
}

/// Pressure function of exhausting, `f_p_exh(x) = 1.7792 x - 1.6427 x^2 + 0.8635 x^3`: the
/// project's `f_pi^exh` of eq. (17) (docs/model.md#valve-flow-model).
#[inline]
pub fn f_p_exh(x: f64) -> f64 {
    // eq. (P2)
    x * (1.7792 + x * (-1.6427 + x * 0.8635))
}

/// Command function `f_u(v) = 0.6 v + 0.4 v^3`, v = |u| in [0, 1]: the project's `f_ui` of
/// eq. (17), the same for all chambers and processes (docs/model.md#valve-flow-model).
#[inline]
pub fn f_u(v: f64) -> f64 {
    // eq. (P2)
    v * (0.6 + 0.4 * v * v)
}

/// Inverse of [`f_u`] on [0, 1]: the v in [0, 1] with `f_u(v) = c` (c clamped to [0, 1]).
/// Closed form (Cardano; the cubic 0.4 v^3 + 0.6 v - c has one real root since it is monotone).
#[inline]
pub fn f_u_inverse(c: f64) -> f64 {
    // eq. (P3)
    let c = c.clamp(0.0, 1.0);
    // v^3 + p v + q = 0 with p = 1.5, q = -2.5 c
    let p = 1.5_f64;
    let q = -2.5 * c;
    let disc = (q * 0.5) * (q * 0.5) + (p / 3.0) * (p / 3.0) * (p / 3.0);
    let s = disc.sqrt();
    let v = (-q * 0.5 + s).cbrt() + (-q * 0.5 - s).cbrt();
    v.clamp(0.0, 1.0)
}

/// The regressors `f_i^j` from normalized pressures `x1, x2` and command `u` (eq. (17) with the
/// reference polynomials): `q1 = Q1^1 f1^1 - Q1^2 f1^2`, `q2 = Q2^1 f2^1 - Q2^2 f2^2`.
#[inline]
pub fn flow_regressors(x1: f64, x2: f64, command: f64) -> [f64; 4] {
    let u = command.clamp(-1.0, 1.0);
    let mut f = [0.0; 4];
    // eq. (17): f_i^j = f_pi^j(x_i) f_ui^j(|u|), only the active process's two non-zero
    if u > 0.0 {
        let fu = f_u(u);
        f[Q1_FILL] = f_p_fill(x1) * fu;
        f[Q2_EXH] = f_p_exh(x2) * fu;
    } else if u < 0.0 {
        let fu = f_u(-u);
        f[Q1_EXH] = f_p_exh(x1) * fu;
        f[Q2_FILL] = f_p_fill(x2) * fu;
    }
    f
}

/// Signed mass flows `(q1, q2)` into the chambers, kg/s, from regressors and maxima: eq. (17)
/// with the true maxima `Q`, eq. (18) with the estimates `Q_hat`.
#[inline]
pub fn mass_flows(regressors: &[f64; 4], maxima: &FlowMaxima) -> (f64, f64) {
    // eqs. (17), (18): q_i = Q_i^1 f_i^1 - Q_i^2 f_i^2 (filling in, exhausting out)
    (
        maxima[Q1_FILL] * regressors[Q1_FILL] - maxima[Q1_EXH] * regressors[Q1_EXH],
        maxima[Q2_FILL] * regressors[Q2_FILL] - maxima[Q2_EXH] * regressors[Q2_EXH],
    )
}

/// The "per-process" flows `q_i^j = Q_i^j f_i^j` (all >= 0), as the adaptation needs.
#[inline]
pub fn process_flows(regressors: &[f64; 4], maxima: &FlowMaxima) -> [f64; 4] {
    // eqs. (17), (18): q = f Q (true maxima) or q_hat = f Q_hat (estimates)
    [
        maxima[0] * regressors[0],
        maxima[1] * regressors[1],
        maxima[2] * regressors[2],
        maxima[3] * regressors[3],
    ]
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_named_errors() {
        assert!(CylinderParams::default().validate().is_ok());
        let bad = CylinderParams {
            mass_kg: -1.0,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "mass_kg");
        let bad = CylinderParams {
            supply_pressure_pa: 1.0e5,
            ..Default::default()
        };
        assert_eq!(bad.validate().unwrap_err().field, "supply_pressure_pa");
    }

    #[test]
    fn heat_ratio_must_be_physical() {
        // r = 85.9 (once accepted) made the plant NaN; r in [1, 5/3] is what a gas can have
        for r in [0.99, 1.7, 85.9, f64::NAN] {
            let bad = CylinderParams {
                heat_ratio: r,
                ..Default::default()
            };
            assert_eq!(bad.validate().unwrap_err().field, "heat_ratio", "r = {r}");
        }
        for r in [1.0, 1.4, 5.0 / 3.0] {
            let ok = CylinderParams {
                heat_ratio: r,
                ..Default::default()
            };
            assert!(ok.validate().is_ok(), "r = {r}");
        }
    }

    #[test]
    fn f_u_inverse_round_trips() {
        for i in 0..=1000 {
            let v = i as f64 / 1000.0;
            assert!((f_u_inverse(f_u(v)) - v).abs() < 1e-12, "v = {v}");
        }
    }

    #[test]
    fn polynomials_stay_in_unit_range() {
        for i in 0..=1000 {
            let x = i as f64 / 1000.0;
            for f in [f_p_fill(x), f_p_exh(x), f_u(x)] {
                assert!((-1e-12..=1.0 + 1e-12).contains(&f), "x = {x}: {f}");
            }
        }
    }

    #[test]
    fn regressors_follow_the_sign_of_u() {
        let f = flow_regressors(0.5, 0.5, 0.3);
        assert!(f[Q1_FILL] > 0.0 && f[Q2_EXH] > 0.0 && f[Q1_EXH] == 0.0 && f[Q2_FILL] == 0.0);
        let f = flow_regressors(0.5, 0.5, -0.3);
        assert!(f[Q1_EXH] > 0.0 && f[Q2_FILL] > 0.0 && f[Q1_FILL] == 0.0 && f[Q2_EXH] == 0.0);
        assert_eq!(flow_regressors(0.5, 0.5, 0.0), [0.0; 4]);
    }
}
