//! The proportional 5/3 valve: mass flows into the two chambers from the chamber pressures and
//! the valve opening, by one of two laws, plus the optional spool dynamics.
//!
//! - `polynomial` (default): the project's reference model of eq. (17) (docs/model.md#valve-flow-model), with the
//!   TRUE flow maxima `Q`: `q = Q f_p(x) f_u(|u|)` via `pneumatics::model::flow_regressors` and
//!   `mass_flows`. This is exactly the model the controller inverts (with its estimates of Q).
//! - `iso6358`: the ISO 6358 law that the polynomials approximate, so that the controller's
//!   model no longer matches the plant exactly. Mass flow from an upstream pressure `p_up` to a
//!   downstream `p_down` through a restriction of sonic conductance `C` (m^3/(s Pa)):
//!   `q = C rho0 p_up sqrt(T0/T) phi(p_down/p_up)` with `rho0 = 1.185 kg/m^3`, `T0 = 293.15 K`
//!   (ISO 8778 reference air) and, for the pressure ratio `pr` and critical ratio `b`,
//!   `phi = 1` when choked (`pr <= b`), else `phi = sqrt(1 - ((pr - b)/(1 - b))^2)` (subsonic).
//!   The subsonic curve has an infinite slope at `pr -> 1`, which no fixed-step explicit
//!   integrator can follow; above `laminar_pressure_ratio` (default 0.995) `phi` goes linearly
//!   to 0 at `pr = 1` (a laminar region, as system simulators do), which keeps the law
//!   Lipschitz. Flow reverses when `p_down > p_up` (e.g. a chamber compressed above supply).
//!   The opening scales the conductance: `C_eff = C f_u(|u|)` (`iso_opening = "f_u"`, default,
//!   the same command curve as the polynomial model, so the two laws differ only in their
//!   pressure dependence), or `C_eff = C |u|` (`"linear"`).
//!   The default conductances are chosen so that the choked maximum `C rho0 p_s` matches the
//!   reference `Q` of each chamber and process at p_s = 7 bar (e.g. Q1_fill = 0.0110 kg/s gives
//!   C = 1.326e-8 m^3/(s Pa) = 1.326 dm^3/(s bar)).
//!
//! For the controller's "exact" measurement mode, [`Valve::flow_detail`] also reports the
//! regressors and flow maxima such that `q_i^j = Q_i^j f_i^j` holds exactly: for the polynomial
//! valve they are eq. (17)'s; for the ISO valve `Q_i^j = C_i^j rho0 p_s sqrt(T0/T)` (the choked
//! flow at full opening from supply) and `f_i^j = q_i^j / Q_i^j` (the effective regressor, in
//! [0, 1] except under reverse flow, where it turns slightly negative).

use pneumatics::model::{
    f_p_exh, f_p_fill, f_u, flow_regressors, require_positive, CylinderParams, FlowMaxima,
    InvalidParam, Q1_EXH, Q1_FILL, Q2_EXH, Q2_FILL, REFERENCE_FLOW_MAXIMA,
};
use serde::{Deserialize, Serialize};

/// Density of ISO 8778 reference air (20 degC, 100 kPa, 65 % RH), kg/m^3.
pub const ISO_REFERENCE_DENSITY_KG_PER_M3: f64 = 1.185;
/// Temperature of ISO 8778 reference air, K.
pub const ISO_REFERENCE_TEMPERATURE_K: f64 = 293.15;

/// Which flow law the valve follows.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum ValveKind {
    /// Eq. (17) with the reference polynomials and true maxima (what the controller assumes).
    #[default]
    Polynomial,
    /// ISO 6358 choked/subsonic flow through sonic conductances.
    Iso6358,
}

/// How the ISO 6358 valve's opening scales with the command `u`.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
pub enum IsoOpening {
    /// `C_eff = C f_u(|u|)`, f_u of docs/model.md#valve-flow-model.
    #[default]
    #[serde(rename = "f_u")]
    CommandCurve,
    /// `C_eff = C |u|`.
    #[serde(rename = "linear")]
    Linear,
}

/// The valve section of the plant config.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValveConfig {
    /// Flow law: `"polynomial"` or `"iso6358"`.
    pub kind: ValveKind,
    /// Polynomial valve: Q1^1, max mass flow filling chamber 1, kg/s.
    pub q1_fill_kgps: f64,
    /// Polynomial valve: Q1^2, max mass flow exhausting chamber 1, kg/s.
    pub q1_exh_kgps: f64,
    /// Polynomial valve: Q2^1, max mass flow filling chamber 2, kg/s.
    pub q2_fill_kgps: f64,
    /// Polynomial valve: Q2^2, max mass flow exhausting chamber 2, kg/s.
    pub q2_exh_kgps: f64,
    /// ISO valve: sonic conductance supply -> chamber 1, m^3/(s Pa).
    pub c1_fill_m3_per_s_pa: f64,
    /// ISO valve: sonic conductance chamber 1 -> exhaust, m^3/(s Pa).
    pub c1_exh_m3_per_s_pa: f64,
    /// ISO valve: sonic conductance supply -> chamber 2, m^3/(s Pa).
    pub c2_fill_m3_per_s_pa: f64,
    /// ISO valve: sonic conductance chamber 2 -> exhaust, m^3/(s Pa).
    pub c2_exh_m3_per_s_pa: f64,
    /// ISO valve: critical pressure ratio b (dimensionless, 0 < b < 1).
    pub critical_pressure_ratio: f64,
    /// ISO valve: pressure ratio above which the flow function is linear to 0 at ratio 1
    /// (dimensionless, b < value < 1).
    pub laminar_pressure_ratio: f64,
    /// ISO valve: opening law, `"f_u"` or `"linear"`.
    pub iso_opening: IsoOpening,
}

impl Default for ValveConfig {
    fn default() -> Self {
        let q = REFERENCE_FLOW_MAXIMA;
        Self {
            kind: ValveKind::Polynomial,
            q1_fill_kgps: q[Q1_FILL],
            q1_exh_kgps: q[Q1_EXH],
            q2_fill_kgps: q[Q2_FILL],
            q2_exh_kgps: q[Q2_EXH],
            // Q / (rho0 p_s) at p_s = 7e5 Pa, rounded to 4 digits.
            c1_fill_m3_per_s_pa: 1.326e-8,
            c1_exh_m3_per_s_pa: 1.507e-8,
            c2_fill_m3_per_s_pa: 1.266e-8,
            c2_exh_m3_per_s_pa: 1.447e-8,
            critical_pressure_ratio: 0.3,
            laminar_pressure_ratio: 0.995,
            iso_opening: IsoOpening::CommandCurve,
        }
    }
}

impl ValveConfig {
    /// The polynomial valve's true flow maxima `[Q1^1 Q1^2 Q2^1 Q2^2]`, kg/s.
    pub fn flow_maxima(&self) -> FlowMaxima {
        let mut q = [0.0; 4];
        q[Q1_FILL] = self.q1_fill_kgps;
        q[Q1_EXH] = self.q1_exh_kgps;
        q[Q2_FILL] = self.q2_fill_kgps;
        q[Q2_EXH] = self.q2_exh_kgps;
        q
    }

    /// The ISO valve's sonic conductances in flow-vector order, m^3/(s Pa).
    pub fn sonic_conductances(&self) -> [f64; 4] {
        let mut c = [0.0; 4];
        c[Q1_FILL] = self.c1_fill_m3_per_s_pa;
        c[Q1_EXH] = self.c1_exh_m3_per_s_pa;
        c[Q2_FILL] = self.c2_fill_m3_per_s_pa;
        c[Q2_EXH] = self.c2_exh_m3_per_s_pa;
        c
    }

    /// Every problem found, each naming its key relative to this section.
    pub fn problems(&self) -> Vec<InvalidParam> {
        let mut out = Vec::new();
        for (name, value) in [
            ("q1_fill_kgps", self.q1_fill_kgps),
            ("q1_exh_kgps", self.q1_exh_kgps),
            ("q2_fill_kgps", self.q2_fill_kgps),
            ("q2_exh_kgps", self.q2_exh_kgps),
            ("c1_fill_m3_per_s_pa", self.c1_fill_m3_per_s_pa),
            ("c1_exh_m3_per_s_pa", self.c1_exh_m3_per_s_pa),
            ("c2_fill_m3_per_s_pa", self.c2_fill_m3_per_s_pa),
            ("c2_exh_m3_per_s_pa", self.c2_exh_m3_per_s_pa),
        ] {
            if let Err(e) = require_positive(name, value) {
                out.push(e);
            }
        }
        let b = self.critical_pressure_ratio;
        if !(b.is_finite() && b > 0.0 && b < 1.0) {
            out.push(InvalidParam::new(
                "critical_pressure_ratio",
                format!("must be in (0, 1), got {b}"),
            ));
        }
        let lam = self.laminar_pressure_ratio;
        if !(lam.is_finite() && lam < 1.0 && (!b.is_finite() || lam > b)) {
            out.push(InvalidParam::new(
                "laminar_pressure_ratio",
                format!("must be in (critical_pressure_ratio, 1), got {lam}"),
            ));
        }
        out
    }
}

/// ISO 6358 flow function `phi(pr)` for a pressure ratio `pr = p_down / p_up` in [0, 1], with
/// the linear laminar end above `laminar_ratio` (see the module docs).
#[inline]
fn iso_flow_function(pr: f64, b: f64, laminar_ratio: f64, phi_at_laminar: f64) -> f64 {
    if pr <= b {
        1.0
    } else if pr < laminar_ratio {
        let s = (pr - b) / (1.0 - b);
        (1.0 - s * s).sqrt()
    } else {
        phi_at_laminar * (1.0 - pr) / (1.0 - laminar_ratio)
    }
}

/// The valve, ready to evaluate: a pure function of pressures and opening.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Valve {
    kind: ValveKind,
    iso_opening: IsoOpening,
    /// Polynomial valve: true Q, kg/s.
    flow_maxima: FlowMaxima,
    /// ISO valve: `C rho0 sqrt(T0/T)` per chamber/process, kg/(s Pa).
    iso_gain: [f64; 4],
    /// ISO valve: effective maxima `C rho0 sqrt(T0/T) p_s`, kg/s.
    iso_flow_maxima: FlowMaxima,
    critical_ratio: f64,
    laminar_ratio: f64,
    phi_at_laminar: f64,
    supply_pa: f64,
    atm_pa: f64,
    /// `1 / (p_s - p_atm)`, 1/Pa.
    inverse_pressure_span: f64,
}

/// The opening-dependent gains of the four process flows, in flow-vector order: polynomial
/// valve `Q_i^j f_u(|u|)` (kg/s), ISO valve `C_i^j rho0 sqrt(T0/T)` times `f_u(|u|)` or `|u|`
/// (kg/(s Pa)); zero for the two processes not active at the sign of the opening.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct OpeningGains([f64; 4]);

/// Everything about the valve's flows at one instant (for [`crate::PlantSignals`]).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ValveFlows {
    /// Mass flow into chamber 1, kg/s.
    pub q1_kgps: f64,
    /// Mass flow into chamber 2, kg/s.
    pub q2_kgps: f64,
    /// Regressors `[f1^1 f1^2 f2^1 f2^2]` with `q_i^j = Q_i^j f_i^j` (see the module docs).
    pub regressors: [f64; 4],
    /// Flow maxima `[Q1^1 Q1^2 Q2^1 Q2^2]`, kg/s (true for polynomial, effective for ISO).
    pub flow_maxima: FlowMaxima,
}

impl Valve {
    /// The valve of a validated config on the given cylinder (supply, exhaust, temperature).
    pub fn new(config: &ValveConfig, cylinder: &CylinderParams) -> Self {
        let b = config.critical_pressure_ratio;
        let lam = config.laminar_pressure_ratio;
        let s = (lam - b) / (1.0 - b);
        let temperature_factor = (ISO_REFERENCE_TEMPERATURE_K / cylinder.temperature_k).sqrt();
        let conductances = config.sonic_conductances();
        let iso_gain =
            conductances.map(|c| c * ISO_REFERENCE_DENSITY_KG_PER_M3 * temperature_factor);
        Self {
            kind: config.kind,
            iso_opening: config.iso_opening,
            flow_maxima: config.flow_maxima(),
            iso_gain,
            iso_flow_maxima: iso_gain.map(|g| g * cylinder.supply_pressure_pa),
            critical_ratio: b,
            laminar_ratio: lam,
            phi_at_laminar: (1.0 - s * s).sqrt(),
            supply_pa: cylinder.supply_pressure_pa,
            atm_pa: cylinder.atm_pressure_pa,
            inverse_pressure_span: 1.0 / (cylinder.supply_pressure_pa - cylinder.atm_pressure_pa),
        }
    }

    /// The flow law in use.
    pub fn kind(&self) -> ValveKind {
        self.kind
    }

    /// Signed ISO flow from `from_pa` to `to_pa` for the gain `C_eff rho0 sqrt(T0/T)`, kg/s
    /// (negative when `to_pa > from_pa`: reverse flow).
    #[inline(always)]
    fn iso_flow(&self, gain: f64, from_pa: f64, to_pa: f64) -> f64 {
        let (upstream, downstream, sign) = if from_pa >= to_pa {
            (from_pa, to_pa, 1.0)
        } else {
            (to_pa, from_pa, -1.0)
        };
        if upstream <= 0.0 {
            return 0.0;
        }
        sign * gain
            * upstream
            * iso_flow_function(
                downstream / upstream,
                self.critical_ratio,
                self.laminar_ratio,
                self.phi_at_laminar,
            )
    }

    /// The opening-dependent gains of the four process flows for an opening in [-1, 1]
    /// (constant while the opening is, so the integrator computes them once per step).
    #[inline(always)]
    pub fn opening_gains(&self, opening: f64) -> OpeningGains {
        let open = match (self.kind, self.iso_opening) {
            (ValveKind::Iso6358, IsoOpening::Linear) => opening.abs().min(1.0),
            _ => f_u(opening.abs().min(1.0)),
        };
        let base = match self.kind {
            ValveKind::Polynomial => &self.flow_maxima,
            ValveKind::Iso6358 => &self.iso_gain,
        };
        let mut gains = [0.0; 4];
        if opening > 0.0 {
            gains[Q1_FILL] = base[Q1_FILL] * open;
            gains[Q2_EXH] = base[Q2_EXH] * open;
        } else if opening < 0.0 {
            gains[Q1_EXH] = base[Q1_EXH] * open;
            gains[Q2_FILL] = base[Q2_FILL] * open;
        }
        OpeningGains(gains)
    }

    /// The per-process flows `[q1^1 q1^2 q2^1 q2^2]`, kg/s, each along its process direction
    /// (fill: supply -> chamber, exhaust: chamber -> atmosphere; >= 0 except under reverse
    /// flow through the ISO valve).
    #[inline(always)]
    fn process_flows(&self, gains: &OpeningGains, p1_pa: f64, p2_pa: f64) -> [f64; 4] {
        let g = &gains.0;
        match self.kind {
            ValveKind::Polynomial => {
                // eq. (17) with the reference polynomials; x_i normalized pressures
                let x1 = ((p1_pa - self.atm_pa) * self.inverse_pressure_span).clamp(0.0, 1.0);
                let x2 = ((p2_pa - self.atm_pa) * self.inverse_pressure_span).clamp(0.0, 1.0);
                // the sign of the opening selects the process (a well-predicted branch)
                let mut q = [0.0; 4];
                if g[Q1_FILL] != 0.0 || g[Q2_EXH] != 0.0 {
                    q[Q1_FILL] = g[Q1_FILL] * f_p_fill(x1);
                    q[Q2_EXH] = g[Q2_EXH] * f_p_exh(x2);
                } else if g[Q1_EXH] != 0.0 || g[Q2_FILL] != 0.0 {
                    q[Q1_EXH] = g[Q1_EXH] * f_p_exh(x1);
                    q[Q2_FILL] = g[Q2_FILL] * f_p_fill(x2);
                }
                q
            }
            ValveKind::Iso6358 => {
                let mut q = [0.0; 4];
                // only the active process's two gains are non-zero: skip the others' divisions
                if g[Q1_FILL] != 0.0 {
                    q[Q1_FILL] = self.iso_flow(g[Q1_FILL], self.supply_pa, p1_pa);
                }
                if g[Q1_EXH] != 0.0 {
                    q[Q1_EXH] = self.iso_flow(g[Q1_EXH], p1_pa, self.atm_pa);
                }
                if g[Q2_FILL] != 0.0 {
                    q[Q2_FILL] = self.iso_flow(g[Q2_FILL], self.supply_pa, p2_pa);
                }
                if g[Q2_EXH] != 0.0 {
                    q[Q2_EXH] = self.iso_flow(g[Q2_EXH], p2_pa, self.atm_pa);
                }
                q
            }
        }
    }

    /// Mass flows `(q1, q2)` INTO the chambers, kg/s, at chamber pressures `p1, p2` (Pa abs)
    /// for precomputed [`Self::opening_gains`].
    #[inline(always)]
    pub fn mass_flows_with(&self, gains: &OpeningGains, p1_pa: f64, p2_pa: f64) -> (f64, f64) {
        let q = self.process_flows(gains, p1_pa, p2_pa);
        (q[Q1_FILL] - q[Q1_EXH], q[Q2_FILL] - q[Q2_EXH])
    }

    /// Mass flows `(q1, q2)` INTO the chambers, kg/s, at chamber pressures `p1, p2` (Pa abs)
    /// and valve opening in [-1, 1] (the command, or the spool position with spool dynamics).
    #[inline]
    pub fn mass_flows(&self, p1_pa: f64, p2_pa: f64, opening: f64) -> (f64, f64) {
        self.mass_flows_with(&self.opening_gains(opening), p1_pa, p2_pa)
    }

    /// Flows plus the regressors and maxima that reproduce them (see the module docs).
    pub fn flow_detail(&self, p1_pa: f64, p2_pa: f64, opening: f64) -> ValveFlows {
        let q = self.process_flows(&self.opening_gains(opening), p1_pa, p2_pa);
        let (regressors, flow_maxima) = match self.kind {
            ValveKind::Polynomial => {
                let x1 = ((p1_pa - self.atm_pa) * self.inverse_pressure_span).clamp(0.0, 1.0);
                let x2 = ((p2_pa - self.atm_pa) * self.inverse_pressure_span).clamp(0.0, 1.0);
                (flow_regressors(x1, x2, opening), self.flow_maxima)
            }
            ValveKind::Iso6358 => {
                let mut regressors = [0.0; 4];
                for (i, f) in regressors.iter_mut().enumerate() {
                    *f = q[i] / self.iso_flow_maxima[i];
                }
                (regressors, self.iso_flow_maxima)
            }
        };
        ValveFlows {
            q1_kgps: q[Q1_FILL] - q[Q1_EXH],
            q2_kgps: q[Q2_FILL] - q[Q2_EXH],
            regressors,
            flow_maxima,
        }
    }

    /// Upper bound of `|d q_i / d p_i|`, kg/(s Pa), at full opening: the pneumatic stiffness
    /// the integrator's sub-stepping guards against (divided by the volume and times r R T it
    /// is a rate, 1/s).
    pub fn flow_pressure_slope_bound(&self) -> f64 {
        match self.kind {
            // |f_p_fill'| <= 3 and |f_p_exh'| <= 1.78 on [0, 1]; f_u <= 1.
            ValveKind::Polynomial => {
                3.0 * self.flow_maxima.iter().fold(0.0_f64, |a, &q| a.max(q))
                    * self.inverse_pressure_span
            }
            // The steepest part of phi is its linear laminar end, slope phi_lam / (1 - lam) per
            // unit ratio; d q / d p_up adds at most phi <= 1 more.
            ValveKind::Iso6358 => {
                let slope = self.phi_at_laminar / (1.0 - self.laminar_ratio);
                (1.0 + slope) * self.iso_gain.iter().fold(0.0_f64, |a, &g| a.max(g))
            }
        }
    }
}

/// Optional second-order spool dynamics between the command and the opening:
/// `x_ddot = omega^2 (u - x) - 2 zeta omega x_dot` (x, u normalized; opening = clamp(x, -1, 1)).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SpoolConfig {
    /// Spool dynamics on (`false`: the opening follows the command instantly).
    pub enabled: bool,
    /// Natural frequency, Hz.
    pub natural_frequency_hz: f64,
    /// Damping ratio zeta (dimensionless).
    pub damping_ratio: f64,
}

impl Default for SpoolConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            natural_frequency_hz: 100.0,
            damping_ratio: 0.7,
        }
    }
}

impl SpoolConfig {
    /// Every problem found, each naming its key relative to this section.
    pub fn problems(&self) -> Vec<InvalidParam> {
        let mut out = Vec::new();
        if let Err(e) = require_positive("natural_frequency_hz", self.natural_frequency_hz) {
            out.push(e);
        }
        if let Err(e) = require_positive("damping_ratio", self.damping_ratio) {
            out.push(e);
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use pneumatics::model::mass_flows;

    fn iso_valve() -> Valve {
        Valve::new(
            &ValveConfig {
                kind: ValveKind::Iso6358,
                ..Default::default()
            },
            &CylinderParams::default(),
        )
    }

    #[test]
    fn iso_default_conductances_reproduce_the_reference_maxima_within_a_tenth_percent() {
        let valve = iso_valve();
        let cyl = CylinderParams::default();
        // full opening, chamber 1 at atmosphere (choked fill), chamber 2 at supply (choked exh)
        let (q1, q2) = valve.mass_flows(cyl.atm_pressure_pa, cyl.supply_pressure_pa, 1.0);
        assert!(
            (q1 / REFERENCE_FLOW_MAXIMA[Q1_FILL] - 1.0).abs() < 1e-3,
            "q1 {q1}"
        );
        assert!(
            (-q2 / REFERENCE_FLOW_MAXIMA[Q2_EXH] - 1.0).abs() < 1e-3,
            "q2 {q2}"
        );
        let (q1, q2) = valve.mass_flows(cyl.supply_pressure_pa, cyl.atm_pressure_pa, -1.0);
        assert!(
            (-q1 / REFERENCE_FLOW_MAXIMA[Q1_EXH] - 1.0).abs() < 1e-3,
            "q1 {q1}"
        );
        assert!(
            (q2 / REFERENCE_FLOW_MAXIMA[Q2_FILL] - 1.0).abs() < 1e-3,
            "q2 {q2}"
        );
    }

    #[test]
    fn iso_flow_is_choked_below_b_continuous_and_zero_at_equal_pressures() {
        let valve = iso_valve();
        let gain = 1e-8;
        let up = 6e5;
        let choked = valve.iso_flow(gain, up, 0.2 * up);
        assert_eq!(choked, gain * up);
        assert_eq!(valve.iso_flow(gain, up, 0.3 * up), gain * up);
        assert_eq!(valve.iso_flow(gain, up, up), 0.0);
        // continuous across the laminar boundary and monotone in the downstream pressure
        let mut previous = f64::INFINITY;
        for i in 0..=10_000 {
            let down = up * i as f64 / 10_000.0;
            let q = valve.iso_flow(gain, up, down);
            assert!(q <= previous + 1e-18, "not monotone at {down}");
            assert!(previous == f64::INFINITY || previous - q < 0.01 * gain * up);
            previous = q;
        }
        // reverse flow is the mirror image
        assert_eq!(
            valve.iso_flow(gain, 4e5, 5e5),
            -valve.iso_flow(gain, 5e5, 4e5)
        );
    }

    #[test]
    fn polynomial_and_iso_agree_within_the_fit_error() {
        // docs/model.md#valve-flow-model: the polynomials fit the ISO curves within 0.05 (exhaust) and 0.21 (fill)
        // of the maximum flow.
        let poly = Valve::new(&ValveConfig::default(), &CylinderParams::default());
        let iso = iso_valve();
        let cyl = CylinderParams::default();
        for i in 0..=100 {
            let p = cyl.atm_pressure_pa
                + (cyl.supply_pressure_pa - cyl.atm_pressure_pa) * i as f64 / 100.0;
            let (pq1, pq2) = poly.mass_flows(p, p, 1.0);
            let (iq1, iq2) = iso.mass_flows(p, p, 1.0);
            assert!(
                (pq1 - iq1).abs() < 0.22 * REFERENCE_FLOW_MAXIMA[Q1_FILL],
                "fill at {p}"
            );
            assert!(
                (pq2 - iq2).abs() < 0.06 * REFERENCE_FLOW_MAXIMA[Q2_EXH],
                "exh at {p}"
            );
        }
    }

    #[test]
    fn flow_detail_regressors_reproduce_the_flows() {
        for kind in [ValveKind::Polynomial, ValveKind::Iso6358] {
            let valve = Valve::new(
                &ValveConfig {
                    kind,
                    ..Default::default()
                },
                &CylinderParams::default(),
            );
            for (p1, p2, u) in [(2e5, 5e5, 0.4), (6.5e5, 1.5e5, -0.8), (4e5, 4e5, 0.0)] {
                let d = valve.flow_detail(p1, p2, u);
                let (q1, q2) = mass_flows(&d.regressors, &d.flow_maxima);
                assert!((q1 - d.q1_kgps).abs() < 1e-15 && (q2 - d.q2_kgps).abs() < 1e-15);
                assert_eq!(valve.mass_flows(p1, p2, u), (d.q1_kgps, d.q2_kgps));
                for f in d.regressors {
                    assert!((0.0..=1.0).contains(&f), "{kind:?}: {f}");
                }
            }
        }
    }

    #[test]
    fn bad_valve_keys_are_named() {
        let bad = ValveConfig {
            critical_pressure_ratio: 1.2,
            ..Default::default()
        };
        assert_eq!(bad.problems()[0].field, "critical_pressure_ratio");
        let bad = ValveConfig {
            q2_exh_kgps: -0.01,
            ..Default::default()
        };
        assert_eq!(bad.problems()[0].field, "q2_exh_kgps");
        let bad = SpoolConfig {
            natural_frequency_hz: 0.0,
            ..Default::default()
        };
        assert_eq!(bad.problems()[0].field, "natural_frequency_hz");
    }
}
