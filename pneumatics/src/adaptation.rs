//! Adaptation of the maximum mass flow rates Q_hat (Section 4 of the paper, eqs. (18)-(20);
//! docs/model.md#adaptation).
//!
//! The paper's rule, with `f = diag(f1^1, f1^2, f2^1, f2^2)`, `e = q_hat - q`:
//! `P = (integral f^2)^-1` (19), `Q_hat' = -P f e` (20), so `d/dt(P^-1) = f^2` (22) and
//! `d/dt(P^-1 Q~) = 0` (23): least squares with the information `P^-1` growing with excitation.
//! (The paper prints the left side of eq. (20) as `q_hat'`; the text and the proof of eq. (23)
//! make it the rate of the estimates `Q_hat'`, which is what is implemented.)
//!
//! **P is kept as its inverse.** The state is the information matrix `R = P^-1`
//! ([`FlowAdaptation::information`]), never P: eq. (19), `P = (integral_0^t f^2)^-1`, is the
//! same as `R(t) = integral_0^t f^2`, i.e. `R' = f^2`, eq. (22), which a step adds to exactly;
//! P itself is formed only as the 2x2 inverse `R_k^-1` that eq. (20) uses in the same step
//! (and on demand by [`FlowAdaptation::covariance`]).
//!
//! **Per-chamber form.** Each chamber's signed flow is `q_i = Q_i^1 f_i^1 - Q_i^2 f_i^2`, a
//! regression `q_i = phi_i . theta_i` with `theta_i = [Q_i^1, Q_i^2]`, `phi_i = [f_i^1, -f_i^2]`.
//! This class keeps a 2x2 information matrix `R_i = P_i^-1` per chamber. With the exact,
//! instantaneous regressors of the paper only one process is active at a time, `phi` has one
//! non-zero entry, `R_i` stays diagonal, and the rule *is* the paper's diagonal eqs. (19)-(20).
//! With filtered regressors (estimated mode, where `q` itself is only known through a low-pass
//! filter, see [`crate::estimators::FlowEstimator`]) both entries can be non-zero around a sign
//! change of u, and the 2x2 form stays correct there.
//!
//! **Discretization** (step dt, `f` and `q` held over the step): `R_k = R_{k-1} + phi phi^T dt`,
//! `theta_k = theta_{k-1} + R_k^-1 phi (q - phi . theta_{k-1}) dt`. Without forgetting and
//! projection this integrates (22)-(23) exactly: `R_k theta_k = R_{k-1} theta_{k-1} + phi q dt`,
//! so `Q~_k = P_k P_0^-1 Q~_0` as the paper's eq. (24), at any dt.
//!
//! **P(0)** (eq. (P6)). The paper's `P(0) = (integral over an empty interval)^-1` is infinite;
//! it must be finite. `P(0)^-1 = r0 I` where `r0` (`initial_information_s`, in s since `f` is
//! dimensionless) is "the information of r0 seconds of full excitation (f = 1)". By (24) the
//! relative error of an estimate falls to `r0 / (r0 + integral f^2)` of its initial value:
//! the default r0 = 1e-9 s lets the prior fade within a sample or two of even modest
//! excitation (f = 0.05 over 1 ms gives integral f^2 = 2.5e-6 s, 2500 r0), as the paper's
//! 2 ms. (With r0 = 1e-7 a process first excited weakly took 6 ms to reach 1 %.) Noise is not
//! amplified by a small r0: after the first samples the estimate is the least-squares fit of
//! all data weighted by f^2, whatever r0 was.
//!
//! **What a rig needs besides.** (a) projection (eq. (P7)): each estimate is kept inside
//! `[min_q_hat_kgps, max_q_hat_kgps]`; (b) optional forgetting (eq. (P6)) at
//! `forgetting_rate_per_s` (beta): the information above the prior decays as `exp(-beta t)`,
//! `R_k = R_0 + e^{-beta dt} (R_{k-1} - R_0) + phi phi^T dt`, so a slowly changing valve stays
//! trackable while P stays bounded by P(0) even without excitation; (c) a covariance reset
//! ([`FlowAdaptation::reset_covariance`]) back to P(0), e.g. on an operator command.
//!
//! Invariants (property-tested): every `P_i` symmetric positive definite with
//! `P_i <= P(0)` (eigenvalues in (0, 1/r0]); every estimate inside its bounds.

use serde::{Deserialize, Serialize};

use crate::friction_adaptation::FrictionAdaptationConfig;
use crate::mass_adaptation::MassAdaptationConfig;
use crate::model::{FlowMaxima, InvalidParam, FLOW_NAMES, REFERENCE_FLOW_MAXIMA};
use crate::model::{Q1_EXH, Q1_FILL, Q2_EXH, Q2_FILL};

/// Configuration of the flow adaptation (`[adaptation]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct AdaptationConfig {
    /// Adapt Q_hat (true) or keep it at its initial value (false). Default true.
    pub enabled: bool,
    /// Initial estimates `[Q1^1 Q1^2 Q2^1 Q2^2]`, kg/s. Default: the reference valve
    /// (docs/model.md#reference-plant).
    pub initial_q_hat_kgps: FlowMaxima,
    /// P(0)^-1 = r0 I, s (information of r0 seconds of full excitation). Default 1e-9.
    pub initial_information_s: f64,
    /// Lower projection bound of each estimate, kg/s. Default 1e-4 each.
    pub min_q_hat_kgps: FlowMaxima,
    /// Upper projection bound of each estimate, kg/s. Default 0.1 each.
    pub max_q_hat_kgps: FlowMaxima,
    /// Forgetting rate beta, 1/s (0 = off, the paper's rule). Default 0.
    pub forgetting_rate_per_s: f64,
    /// Friction compensation and its adaptation (`[adaptation.friction]`, not in the paper;
    /// [`crate::friction_adaptation`]). Off by default.
    pub friction: FrictionAdaptationConfig,
    /// The moving mass's adaptation (`[adaptation.mass]`, not in the paper;
    /// [`crate::mass_adaptation`]). Off by default.
    pub mass: MassAdaptationConfig,
}

impl Default for AdaptationConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            initial_q_hat_kgps: REFERENCE_FLOW_MAXIMA,
            initial_information_s: 1e-9,
            min_q_hat_kgps: [1e-4; 4],
            max_q_hat_kgps: [0.1; 4],
            forgetting_rate_per_s: 0.0,
            friction: FrictionAdaptationConfig::default(),
            mass: MassAdaptationConfig::default(),
        }
    }
}

impl AdaptationConfig {
    /// Checks the config; errors name the key relative to `[adaptation]`.
    pub fn validate(&self) -> Result<(), InvalidParam> {
        crate::model::require_positive("initial_information_s", self.initial_information_s)?;
        if !(self.forgetting_rate_per_s.is_finite() && self.forgetting_rate_per_s >= 0.0) {
            return Err(InvalidParam::new(
                "forgetting_rate_per_s",
                format!(
                    "must be finite and >= 0, got {}",
                    self.forgetting_rate_per_s
                ),
            ));
        }
        for i in 0..4 {
            let name = FLOW_NAMES[i];
            let (lo, hi, q0) = (
                self.min_q_hat_kgps[i],
                self.max_q_hat_kgps[i],
                self.initial_q_hat_kgps[i],
            );
            crate::model::require_positive(&format!("min_q_hat_kgps[{i}] ({name})"), lo)?;
            crate::model::require_positive(&format!("max_q_hat_kgps[{i}] ({name})"), hi)?;
            if lo > hi {
                return Err(InvalidParam::new(
                    format!("min_q_hat_kgps[{i}] ({name})"),
                    format!("must not exceed max_q_hat_kgps[{i}] = {hi}, got {lo}"),
                ));
            }
            if !(q0.is_finite() && (lo..=hi).contains(&q0)) {
                return Err(InvalidParam::new(
                    format!("initial_q_hat_kgps[{i}] ({name})"),
                    format!("must lie in [{lo}, {hi}] (the projection bounds), got {q0}"),
                ));
            }
        }
        Ok(())
    }
}

/// Symmetric 2x2 matrix `[[a, b], [b, c]]`.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct Sym2 {
    /// Entry (0, 0).
    pub a: f64,
    /// Entries (0, 1) = (1, 0).
    pub b: f64,
    /// Entry (1, 1).
    pub c: f64,
}

impl Sym2 {
    /// `r I`.
    pub fn scalar(r: f64) -> Self {
        Self { a: r, b: 0.0, c: r }
    }
    /// Determinant.
    pub fn det(&self) -> f64 {
        self.a * self.c - self.b * self.b
    }
    /// Inverse (caller guarantees positive definiteness).
    pub fn inverse(&self) -> Self {
        let d = self.det();
        Self {
            a: self.c / d,
            b: -self.b / d,
            c: self.a / d,
        }
    }
    /// The two eigenvalues, smaller first.
    pub fn eigenvalues(&self) -> (f64, f64) {
        let mean = 0.5 * (self.a + self.c);
        let half_diff = 0.5 * (self.a - self.c);
        let radius = (half_diff * half_diff + self.b * self.b).sqrt();
        (mean - radius, mean + radius)
    }
}

/// Indices of the two parameters of chamber `i` in the Q vector: (fill, exhaust).
const CHAMBER_PARAMS: [(usize, usize); 2] = [(Q1_FILL, Q1_EXH), (Q2_FILL, Q2_EXH)];

/// The adaptation state: Q_hat and the per-chamber information matrices `R_i = P_i^-1`.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct FlowAdaptation {
    config: AdaptationConfig,
    q_hat: FlowMaxima,
    /// `R_i = P_i^-1` per chamber: P of eq. (19) is kept as its inverse (see the module docs).
    information: [Sym2; 2],
}

impl FlowAdaptation {
    /// A fresh estimator at `initial_q_hat_kgps` with `P = P(0)`. The config must be valid
    /// ([`AdaptationConfig::validate`]); out-of-range initial values are projected.
    pub fn new(config: AdaptationConfig) -> Self {
        let mut q_hat = config.initial_q_hat_kgps;
        for (i, q) in q_hat.iter_mut().enumerate() {
            *q = q.clamp(config.min_q_hat_kgps[i], config.max_q_hat_kgps[i]);
        }
        Self {
            config,
            q_hat,
            information: [Sym2::scalar(config.initial_information_s); 2],
        }
    }

    /// Current estimates Q_hat `[Q1^1 Q1^2 Q2^1 Q2^2]`, kg/s.
    pub fn q_hat(&self) -> &FlowMaxima {
        &self.q_hat
    }

    /// The configuration in use.
    pub fn config(&self) -> &AdaptationConfig {
        &self.config
    }

    /// Turns adaptation on or off (the estimates are kept).
    pub fn set_enabled(&mut self, enabled: bool) {
        self.config.enabled = enabled;
    }

    /// Information matrix `P_i^-1` of chamber `i` (0 or 1), s: the inverse of P of eq. (19),
    /// which is what the adaptation stores.
    pub fn information(&self, chamber: usize) -> Sym2 {
        self.information[chamber]
    }

    /// Covariance `P_i` of chamber `i` (0 or 1), 1/s: P of eq. (19), formed on demand.
    pub fn covariance(&self, chamber: usize) -> Sym2 {
        self.information[chamber].inverse()
    }

    /// Resets P to P(0) (keeps Q_hat): the next excitation re-learns quickly.
    pub fn reset_covariance(&mut self) {
        self.information = [Sym2::scalar(self.config.initial_information_s); 2];
    }

    /// Resets Q_hat to its initial value and P to P(0).
    pub fn reset(&mut self) {
        *self = Self::new(self.config);
    }

    /// One update over a step of `dt_s` with regressors `f = [f1^1 f1^2 f2^1 f2^2]` (>= 0) and the
    /// measured signed flows into the chambers `(q1, q2)` (kg/s) over the same step.
    /// Returns whether anything was updated (false when disabled, dt <= 0 or inputs non-finite).
    pub fn update(&mut self, regressors: &[f64; 4], flows_kgps: (f64, f64), dt_s: f64) -> bool {
        if !self.config.enabled || !dt_s.is_finite() || dt_s <= 0.0 {
            return false;
        }
        if !regressors.iter().all(|f| f.is_finite())
            || !flows_kgps.0.is_finite()
            || !flows_kgps.1.is_finite()
        {
            return false;
        }
        let r0 = self.config.initial_information_s;
        let decay = (-self.config.forgetting_rate_per_s * dt_s).exp();
        for (chamber, &(fill, exh)) in CHAMBER_PARAMS.iter().enumerate() {
            let phi = [regressors[fill], -regressors[exh]];
            let q = if chamber == 0 {
                flows_kgps.0
            } else {
                flows_kgps.1
            };
            let r = &mut self.information[chamber];
            // eq. (19), kept as its inverse R = P^-1: P = (integral_0^t f^2)^-1 is
            // R(t) = integral_0^t f^2, i.e. R' = f^2 (eq. (22)), added exactly over the step with
            // f held: R_k = R_{k-1} + phi phi^T dt. With eq. (P6), the finite prior
            // R_0 = P(0)^-1 = r0 I and the forgetting decay = exp(-beta dt) (beta = 0 is the
            // paper's rule): R_k = R_0 + decay (R_{k-1} - R_0) + phi phi^T dt
            r.a = r0 + decay * (r.a - r0) + phi[0] * phi[0] * dt_s;
            r.b = decay * r.b + phi[0] * phi[1] * dt_s;
            r.c = r0 + decay * (r.c - r0) + phi[1] * phi[1] * dt_s;
            // eq. (19): P_k = R_k^-1, the only place the update forms P itself
            let p = r.inverse();
            // eq. (18): q_hat = phi . theta_{k-1} (Q_hat f); innovation = q - q_hat = -e
            let innovation = q - (phi[0] * self.q_hat[fill] + phi[1] * self.q_hat[exh]);
            // eq. (20): Q_hat' = -P f e, discretized:
            // theta_k = theta_{k-1} + P_k phi (q - phi . theta_{k-1}) dt
            let g0 = (p.a * phi[0] + p.b * phi[1]) * dt_s;
            let g1 = (p.b * phi[0] + p.c * phi[1]) * dt_s;
            self.q_hat[fill] += g0 * innovation;
            self.q_hat[exh] += g1 * innovation;
        }
        // eq. (P7): projection onto the bounds
        for i in 0..4 {
            self.q_hat[i] =
                self.q_hat[i].clamp(self.config.min_q_hat_kgps[i], self.config.max_q_hat_kgps[i]);
        }
        true
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config(initial_scale: f64) -> AdaptationConfig {
        let mut cfg = AdaptationConfig::default();
        for i in 0..4 {
            cfg.initial_q_hat_kgps[i] = initial_scale * REFERENCE_FLOW_MAXIMA[i];
        }
        cfg
    }

    #[test]
    fn exact_regressors_follow_eq_24() {
        // one process active (u > 0): f1^1 and f2^2; Q~(t) = P(t) P(0)^-1 Q~(0)
        let mut ad = FlowAdaptation::new(config(0.5));
        let q = REFERENCE_FLOW_MAXIMA;
        let f = [0.3, 0.0, 0.0, 0.2];
        let dt = 1e-3;
        let flows = (q[Q1_FILL] * f[0], -q[Q2_EXH] * f[3]);
        for _ in 0..3 {
            assert!(ad.update(&f, flows, dt));
        }
        let r0 = 1e-9;
        let expect = |fi: f64, qi: f64| qi - 0.5 * qi * r0 / (r0 + 3.0 * fi * fi * dt);
        assert!((ad.q_hat()[Q1_FILL] - expect(0.3, q[Q1_FILL])).abs() < 1e-15);
        assert!((ad.q_hat()[Q2_EXH] - expect(0.2, q[Q2_EXH])).abs() < 1e-15);
        // the inactive process is untouched
        assert_eq!(ad.q_hat()[Q1_EXH], 0.5 * q[Q1_EXH]);
        assert_eq!(ad.information(0).b, 0.0);
    }

    #[test]
    fn disabled_does_nothing_and_validation_names_keys() {
        let mut cfg = config(0.5);
        cfg.enabled = false;
        let mut ad = FlowAdaptation::new(cfg);
        assert!(!ad.update(&[0.5, 0.0, 0.0, 0.5], (0.005, -0.006), 1e-3));
        assert_eq!(ad.q_hat()[0], 0.5 * REFERENCE_FLOW_MAXIMA[0]);
        cfg.initial_q_hat_kgps[2] = 1.0;
        let err = cfg.validate().unwrap_err();
        assert!(err.field.starts_with("initial_q_hat_kgps[2]"), "{err}");
    }

    #[test]
    fn forgetting_keeps_information_bounded_and_reset_restores_p0() {
        let mut cfg = config(1.0);
        cfg.forgetting_rate_per_s = 10.0;
        let mut ad = FlowAdaptation::new(cfg);
        for _ in 0..20_000 {
            ad.update(&[1.0, 0.0, 0.0, 1.0], (0.011, -0.012), 1e-3);
        }
        // steady state of R = r0 + (R - r0) e^{-beta dt} + dt: about r0 + 1/beta
        assert!(ad.information(0).a < 1e-9 + 0.11);
        ad.reset_covariance();
        assert_eq!(ad.information(1), Sym2::scalar(1e-9));
    }
}
