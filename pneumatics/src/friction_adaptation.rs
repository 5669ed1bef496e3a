//! On-line friction compensation in the mechanical law (`[adaptation.friction]`; not in the
//! paper, docs/model.md#friction-adaptation): a Coulomb + viscous friction estimate
//! `F_hat = theta_c phi_c + theta_v phi_v` adapted by the Slotine-Li law with projection.
//!
//! The regressor is `phi = [tanh(v / v_eps), v]` (eq. (P20)), evaluated not on the measured
//! velocity but on one free of the velocity estimate's noise ([`FrictionRegressor`]; y_r' carries
//! lambda times the position noise):
//! the trajectory's `y_d'` (the default, a desired-compensation law: pure feedforward) or
//! Slotine and Li's reference velocity `y_r' = y_d' - lambda y~` of eq. (13), which at a
//! standstill short of the target still points towards it and pushes through the stiction
//! band instead of stopping `F / (K_D lambda)` short.
//!
//! The mechanical law becomes `g_d = M y_r'' - K_D s + F_hat` (eq. (P21), eq. (12) plus the
//! compensation) and the estimates follow (eq. (P22))
//! `theta' = -Gamma phi s`, projected onto `[0, theta_max]`, frozen while `|s| <= s_0`, while
//! the trajectory stands still, while the valve saturates and while the flow adaptation is off
//! (`[adaptation] enabled = false` or the operator's `adaptation off`; `adaptation reset`
//! resets theta too).
//! With `V = M s^2 / 2 + theta~^T Gamma^-1 theta~ / 2` (plus the pneumatic part of eq. (21)),
//! `M s' = -K_D s + phi^T theta~ + A p~_Delta - (F - phi^T theta)` gives
//! `V' = -K_D s^2 + s A p~_Delta - s (F - phi^T theta)`: the adaptation cancels the cross term
//! `s phi^T theta~`, and what remains is the paper's (cancelled by the pneumatic law's `A s`
//! term) and the part of the true LuGre force the regressor cannot express (the bristle
//! dynamics, the Stribeck bump, the difference between the friction at `y'` and the
//! regressor at `y_d'` or `y_r'`), a bounded disturbance. The projection keeps theta bounded
//! whatever that disturbance does.

use serde::{Deserialize, Serialize};

use crate::model::{CylinderParams, InvalidParam};

/// The velocity the friction regressor is evaluated on (`[adaptation.friction] regressor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum FrictionRegressor {
    /// The trajectory's velocity y_d' (a desired-compensation law): pure feedforward, no
    /// feedback through the estimates, robust with noisy states; no push at a standstill.
    #[default]
    Desired,
    /// Slotine and Li's reference velocity y_r' = y_d' - lambda y~: also pushes through the
    /// stiction band at a standstill, but its slope adds position stiffness
    /// theta_c lambda / v_eps, which with estimated (lagging) velocities can excite the
    /// bristles' presliding resonance (docs/model.md#friction-adaptation).
    Reference,
}

/// Configuration of the friction adaptation (`[adaptation.friction]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrictionAdaptationConfig {
    /// Compensate friction in the mechanical law and adapt its estimate (true), or not (false,
    /// the paper's eq. (12)). Default false.
    pub enabled: bool,
    /// The regressor's velocity: "desired" (y_d') or "reference" (y_r'). Default "desired".
    pub regressor: FrictionRegressor,
    /// Initial Coulomb estimate theta_c(0), N. Default 0.
    pub initial_coulomb_n: f64,
    /// Initial viscous estimate theta_v(0), N s/m. Default 0.
    pub initial_viscous_n_s_per_m: f64,
    /// Upper projection bound of the Coulomb estimate, N (lower bound 0). When enabled it must
    /// stay below the largest force the cylinder can make, A (p_s - p_atm). Default 60.
    pub max_coulomb_n: f64,
    /// Upper projection bound of the viscous estimate, N s/m (lower bound 0). Default 200.
    pub max_viscous_n_s_per_m: f64,
    /// Adaptation gain of the Coulomb estimate, N/m (theta_c' = -gain phi_c s). Default 250.
    pub coulomb_gain_n_per_m: f64,
    /// Adaptation gain of the viscous estimate, N s/m^3 (theta_v' = -gain phi_v s). Default 100.
    pub viscous_gain_n_s_per_m3: f64,
    /// Velocity scale v_eps of the Coulomb regressor tanh(v / v_eps), m/s. Default 0.03.
    pub velocity_scale_mps: f64,
    /// Dead zone s_0: no adaptation while |s| <= s_0, m/s (0 = none). Default 0.
    pub dead_zone_mps: f64,
    /// Adapt only while the trajectory moves, |y_d'| >= this, m/s: at a standstill the
    /// estimates are held (stuck in stiction, `s` would otherwise wind the Coulomb estimate up
    /// to its bound until the piston breaks away and overshoots). Default 0.001.
    pub min_trajectory_speed_mps: f64,
}

impl Default for FrictionAdaptationConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            regressor: FrictionRegressor::Desired,
            initial_coulomb_n: 0.0,
            initial_viscous_n_s_per_m: 0.0,
            max_coulomb_n: 60.0,
            max_viscous_n_s_per_m: 200.0,
            coulomb_gain_n_per_m: 250.0,
            viscous_gain_n_s_per_m3: 100.0,
            velocity_scale_mps: 0.03,
            dead_zone_mps: 0.0,
            min_trajectory_speed_mps: 0.001,
        }
    }
}

impl FrictionAdaptationConfig {
    /// Checks the config against the cylinder; errors name the key relative to
    /// `[adaptation.friction]`.
    pub fn validate(&self, cylinder: &CylinderParams) -> Result<(), InvalidParam> {
        use crate::model::require_positive;
        require_positive("max_coulomb_n", self.max_coulomb_n)?;
        require_positive("max_viscous_n_s_per_m", self.max_viscous_n_s_per_m)?;
        require_positive("coulomb_gain_n_per_m", self.coulomb_gain_n_per_m)?;
        require_positive("viscous_gain_n_s_per_m3", self.viscous_gain_n_s_per_m3)?;
        require_positive("velocity_scale_mps", self.velocity_scale_mps)?;
        // a compensation the cylinder cannot deliver would saturate the pressure loop (checked
        // only when the compensation acts: a low-supply cylinder without it stays valid)
        let max_force_n =
            cylinder.area_m2 * (cylinder.supply_pressure_pa - cylinder.atm_pressure_pa);
        if self.enabled && self.max_coulomb_n >= max_force_n {
            return Err(InvalidParam::new(
                "max_coulomb_n",
                format!(
                    "must be below the cylinder's largest force A (p_s - p_atm) = {max_force_n:.1} N, got {}",
                    self.max_coulomb_n
                ),
            ));
        }
        for (name, value, max) in [
            (
                "initial_coulomb_n",
                self.initial_coulomb_n,
                self.max_coulomb_n,
            ),
            (
                "initial_viscous_n_s_per_m",
                self.initial_viscous_n_s_per_m,
                self.max_viscous_n_s_per_m,
            ),
        ] {
            if !(value.is_finite() && (0.0..=max).contains(&value)) {
                return Err(InvalidParam::new(
                    name,
                    format!("must lie in [0, {max}] (the projection bounds), got {value}"),
                ));
            }
        }
        for (name, value) in [
            ("dead_zone_mps", self.dead_zone_mps),
            ("min_trajectory_speed_mps", self.min_trajectory_speed_mps),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                return Err(InvalidParam::new(
                    name,
                    format!("must be finite and >= 0, got {value}"),
                ));
            }
        }
        Ok(())
    }
}

/// The friction estimate and its adaptation; plain data, see the module docs. The default is
/// off.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FrictionAdaptation {
    config: FrictionAdaptationConfig,
    /// [theta_c N, theta_v N s/m]
    theta: [f64; 2],
}

/// One step's friction compensation.
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct FrictionEstimate {
    /// The compensation F_hat added to g_d, N (0 when off).
    pub force_n: f64,
    /// Coulomb estimate theta_c, N.
    pub coulomb_n: f64,
    /// Viscous estimate theta_v, N s/m.
    pub viscous_n_s_per_m: f64,
}

impl FrictionAdaptation {
    /// The estimate at its initial values.
    pub fn new(config: FrictionAdaptationConfig) -> Self {
        Self {
            config,
            theta: [config.initial_coulomb_n, config.initial_viscous_n_s_per_m],
        }
    }

    /// Whether the compensation acts.
    pub fn is_enabled(&self) -> bool {
        self.config.enabled
    }

    /// Back to the initial estimates.
    pub fn reset(&mut self) {
        self.theta = [
            self.config.initial_coulomb_n,
            self.config.initial_viscous_n_s_per_m,
        ];
    }

    /// The regressor phi = [tanh(v / v_eps), v] at the regressor velocity `v` (y_d' or y_r',
    /// [`FrictionRegressor`]; eq. (P20)).
    #[inline]
    pub fn regressor(&self, reference_velocity_mps: f64) -> [f64; 2] {
        // eq. (P20)
        [
            (reference_velocity_mps / self.config.velocity_scale_mps).tanh(),
            reference_velocity_mps,
        ]
    }

    /// The compensation F_hat = theta . phi at the regressor velocity, without adapting
    /// (eq. (P21)).
    #[inline]
    pub fn estimate(&self, reference_velocity_mps: f64) -> FrictionEstimate {
        if !self.config.enabled {
            return FrictionEstimate::default();
        }
        let phi = self.regressor(reference_velocity_mps);
        FrictionEstimate {
            force_n: self.theta[0] * phi[0] + self.theta[1] * phi[1],
            coulomb_n: self.theta[0],
            viscous_n_s_per_m: self.theta[1],
        }
    }

    /// The rate of the compensation along the reference, `d/dt F_hat` with theta held:
    /// `theta_c sech^2(y_r' / v_eps) y_r'' / v_eps + theta_v y_r''`, N/s (the feedforward
    /// p_Delta_d' of eq. (14) needs it, eq. (P21)).
    #[inline]
    pub fn estimate_rate(&self, reference_velocity_mps: f64, reference_accel_mps2: f64) -> f64 {
        if !self.config.enabled {
            return 0.0;
        }
        let t = (reference_velocity_mps / self.config.velocity_scale_mps).tanh();
        // eq. (P21): d/dt of theta . phi(y_r')
        self.theta[0] * (1.0 - t * t) * reference_accel_mps2 / self.config.velocity_scale_mps
            + self.theta[1] * reference_accel_mps2
    }

    /// One step of the adaptation law over `dt_s` with the sliding variable `s` (m/s), `y_r'`
    /// and the trajectory's own velocity `y_d'` (eq. (P22)); `adapt = false` holds the
    /// estimates (e.g. while the valve saturates or the flow adaptation is paused). Returns
    /// the compensation to use this step.
    pub fn update(
        &mut self,
        reference_velocity_mps: f64,
        desired_velocity_mps: f64,
        sliding_mps: f64,
        dt_s: f64,
        adapt: bool,
    ) -> FrictionEstimate {
        if !self.config.enabled {
            return FrictionEstimate::default();
        }
        let c = &self.config;
        let moving = desired_velocity_mps.abs() >= c.min_trajectory_speed_mps;
        if adapt && moving && sliding_mps.abs() > c.dead_zone_mps && sliding_mps.is_finite() {
            let phi = self.regressor(reference_velocity_mps);
            let gains = [c.coulomb_gain_n_per_m, c.viscous_gain_n_s_per_m3];
            let max = [c.max_coulomb_n, c.max_viscous_n_s_per_m];
            for i in 0..2 {
                // eq. (P22): theta' = -Gamma phi s, projected onto [0, theta_max]
                self.theta[i] =
                    (self.theta[i] - gains[i] * phi[i] * sliding_mps * dt_s).clamp(0.0, max[i]);
            }
        }
        self.estimate(reference_velocity_mps)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on() -> FrictionAdaptationConfig {
        FrictionAdaptationConfig {
            enabled: true,
            ..Default::default()
        }
    }

    #[test]
    fn off_it_compensates_nothing() {
        let mut f = FrictionAdaptation::new(FrictionAdaptationConfig::default());
        let e = f.update(0.5, 0.5, -0.1, 1e-3, true);
        assert_eq!(e, FrictionEstimate::default());
    }

    #[test]
    fn lagging_behind_the_coulomb_estimate_grows_in_the_direction_of_motion() {
        // inputs s = -0.1 m/s and v = 0.1 m/s (e.g. at rest on a 0.1 m/s trajectory with y~ = 0,
        // the desired regressor)
        let mut f = FrictionAdaptation::new(on());
        let mut e = FrictionEstimate::default();
        for _ in 0..100 {
            e = f.update(0.1, 0.1, -0.1, 1e-3, true);
        }
        // theta_c' = -250 tanh(0.1 / 0.03) (-0.1) N/s over 0.1 s; theta_v' = 100 * 0.01 N s/m/s
        let expected = 2.5 * (0.1f64 / 0.03).tanh();
        assert!((e.coulomb_n - expected).abs() < 1e-6, "{e:?}");
        assert!((e.viscous_n_s_per_m - 0.1).abs() < 1e-9, "{e:?}");
        assert!(e.force_n > 0.0, "pushes towards the target: {e:?}");
    }

    #[test]
    fn projection_and_dead_zone_bound_the_estimates() {
        let mut f = FrictionAdaptation::new(FrictionAdaptationConfig {
            dead_zone_mps: 0.01,
            ..on()
        });
        for _ in 0..100_000 {
            f.update(0.1, 0.1, -1.0, 1e-3, true);
        }
        let e = f.estimate(0.1);
        assert_eq!((e.coulomb_n, e.viscous_n_s_per_m), (60.0, 200.0));
        for _ in 0..100_000 {
            f.update(0.1, 0.1, 1.0, 1e-3, true);
        }
        assert_eq!(f.estimate(0.1).coulomb_n, 0.0, "never negative");
        let before = f.estimate(0.1);
        f.update(0.1, 0.1, -0.005, 1e-3, true);
        assert_eq!(f.estimate(0.1), before, "inside the dead zone");
        f.update(0.1, 0.1, -1.0, 1e-3, false);
        assert_eq!(f.estimate(0.1), before, "held");
        f.update(0.1, 0.0, -1.0, 1e-3, true);
        assert_eq!(f.estimate(0.1), before, "at a standstill of the trajectory");
    }

    #[test]
    fn validation_names_the_key_and_checks_the_cylinder_force() {
        let c = CylinderParams::default();
        let mut cfg = on();
        cfg.max_coulomb_n = 1e4;
        let e = cfg.validate(&c).unwrap_err();
        assert_eq!(e.field, "max_coulomb_n");
        assert!(e.reason.contains("largest force"), "{e}");
        // off, the bound is not checked against the cylinder (a low supply stays valid)
        cfg.enabled = false;
        assert!(cfg.validate(&c).is_ok());
        let mut cfg = on();
        cfg.initial_coulomb_n = 70.0;
        assert_eq!(cfg.validate(&c).unwrap_err().field, "initial_coulomb_n");
        let mut cfg = on();
        cfg.coulomb_gain_n_per_m = 0.0;
        assert_eq!(cfg.validate(&c).unwrap_err().field, "coulomb_gain_n_per_m");
        assert!(on().validate(&c).is_ok());
    }
}
