//! On-line estimate of the moving mass (`[adaptation.mass]`; not in the paper,
//! docs/model.md#mass-adaptation): the load the cylinder moves is rarely the one configured.
//!
//! The mechanical law's `g_d = M_hat y_r'' - K_D s (+ F_hat)` (eq. (12), (P21)) and the motion
//! observer's model `y'' = (A p_Delta - F_hat) / M_hat` (eq. (4)) use the estimate `M_hat`,
//! adapted by the desired-compensation form of the Slotine-Li law (eq. (P23))
//! `M_hat' = -gamma y_d'' s`, projected onto `[min_kg, max_kg]`, and frozen while the valve
//! saturates and while the flow adaptation is off, as the friction estimate (at a standstill
//! the default regressor `y_d'' = 0` holds it; the `reference` one can still move on noise).
//! The regressor is the trajectory's own acceleration `y_d''`, not
//! `y_r'' = y_d'' - lambda y~'` of eq. (13): `y_r''` and `s` share the velocity estimate's
//! noise, so their product has a mean `-lambda E[v~^2]` that drives `M_hat` up whatever the load
//! (docs/model.md#mass-adaptation has the figures). `gamma` is per pneumatic law: the
//! proportional law follows g_d without lag and takes a fast estimate; the variable-structure
//! law's robust term lags g_d, and a fast estimate excites light loads.

use serde::{Deserialize, Serialize};

use crate::laws::LawKind;
use crate::model::{CylinderParams, InvalidParam};

/// The acceleration the mass regressor is (`[adaptation.mass] regressor`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum MassRegressor {
    /// The trajectory's y_d'' (desired compensation): free of the estimates' noise.
    #[default]
    Desired,
    /// Slotine and Li's y_r'' = y_d'' - lambda y~': exact cancellation in the Lyapunov
    /// argument, but biased upwards by the velocity estimate's noise.
    Reference,
}

/// Configuration of the mass adaptation (`[adaptation.mass]`).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct MassAdaptationConfig {
    /// Adapt the moving mass (true), or use `[cylinder] mass_kg` (false, the paper). The
    /// estimate starts at `[cylinder] mass_kg`. Default false.
    pub enabled: bool,
    /// The regressor: "desired" (y_d'') or "reference" (y_r''). Default "desired".
    pub regressor: MassRegressor,
    /// Adaptation gain gamma under the proportional law, kg s/m^2. Default 5.
    pub gain_proportional_kg_s_per_m2: f64,
    /// Adaptation gain gamma under the variable-structure law, kg s/m^2. Default 1.
    pub gain_variable_structure_kg_s_per_m2: f64,
    /// Lower projection bound, kg (> 0; when enabled at most `[cylinder] mass_kg`). Default 0.5.
    pub min_kg: f64,
    /// Upper projection bound, kg (when enabled at least `[cylinder] mass_kg`). Default 30.
    pub max_kg: f64,
}

impl Default for MassAdaptationConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            regressor: MassRegressor::Desired,
            gain_proportional_kg_s_per_m2: 5.0,
            gain_variable_structure_kg_s_per_m2: 1.0,
            min_kg: 0.5,
            max_kg: 30.0,
        }
    }
}

impl MassAdaptationConfig {
    /// Checks the config against the cylinder; errors name the key relative to
    /// `[adaptation.mass]`.
    pub fn validate(&self, cylinder: &CylinderParams) -> Result<(), InvalidParam> {
        use crate::model::require_positive;
        require_positive(
            "gain_proportional_kg_s_per_m2",
            self.gain_proportional_kg_s_per_m2,
        )?;
        require_positive(
            "gain_variable_structure_kg_s_per_m2",
            self.gain_variable_structure_kg_s_per_m2,
        )?;
        require_positive("min_kg", self.min_kg)?;
        if !(self.max_kg.is_finite() && self.max_kg > self.min_kg) {
            return Err(InvalidParam::new(
                "max_kg",
                format!(
                    "must be finite and above min_kg = {}, got {}",
                    self.min_kg, self.max_kg
                ),
            ));
        }
        // the estimate starts at the configured mass: it must lie inside the projection (checked
        // only when the adaptation acts: a heavy cylinder without it stays valid)
        if self.enabled && !(self.min_kg..=self.max_kg).contains(&cylinder.mass_kg) {
            return Err(InvalidParam::new(
                if cylinder.mass_kg < self.min_kg {
                    "min_kg"
                } else {
                    "max_kg"
                },
                format!(
                    "[{}, {}] must contain the starting estimate, cylinder.mass_kg = {}",
                    self.min_kg, self.max_kg, cylinder.mass_kg
                ),
            ));
        }
        Ok(())
    }

    /// The adaptation gain gamma under `law`, kg s/m^2.
    pub fn gain(&self, law: LawKind) -> f64 {
        match law {
            LawKind::Proportional => self.gain_proportional_kg_s_per_m2,
            LawKind::VariableStructure => self.gain_variable_structure_kg_s_per_m2,
        }
    }
}

/// The mass estimate and its adaptation; plain data. The default is off (with no mass: the
/// controller then uses the configured one).
#[derive(Debug, Clone, Copy, PartialEq, Default, Serialize, Deserialize)]
pub struct MassAdaptation {
    config: MassAdaptationConfig,
    /// The configured mass, kg (the initial estimate).
    initial_kg: f64,
    /// M_hat, kg.
    mass_kg: f64,
}

impl MassAdaptation {
    /// The estimate at the configured mass `initial_kg`.
    pub fn new(config: MassAdaptationConfig, initial_kg: f64) -> Self {
        Self {
            config,
            initial_kg,
            mass_kg: initial_kg,
        }
    }

    /// Whether the mass is adapted.
    pub fn is_enabled(&self) -> bool {
        self.config.enabled
    }

    /// The mass the laws use, kg: M_hat when enabled, else `configured_kg`.
    #[inline]
    pub fn mass_kg(&self, configured_kg: f64) -> f64 {
        if self.config.enabled {
            self.mass_kg
        } else {
            configured_kg
        }
    }

    /// Back to the configured mass.
    pub fn reset(&mut self) {
        self.mass_kg = self.initial_kg;
    }

    /// One step of eq. (P23) over `dt_s` under `law`, with the trajectory's acceleration
    /// `y_d''`, the reference acceleration `y_r''` (m/s^2) and the sliding variable `s` (m/s);
    /// `adapt = false` holds the estimate.
    #[inline]
    pub fn update(
        &mut self,
        law: LawKind,
        [desired_accel_mps2, reference_accel_mps2]: [f64; 2],
        sliding_mps: f64,
        dt_s: f64,
        adapt: bool,
    ) {
        if !(self.config.enabled && adapt && sliding_mps.is_finite()) {
            return;
        }
        let c = &self.config;
        let regressor = match c.regressor {
            MassRegressor::Desired => desired_accel_mps2,
            MassRegressor::Reference => reference_accel_mps2,
        };
        // eq. (P23): M_hat' = -gamma y_d'' s, projected onto [min_kg, max_kg]
        self.mass_kg =
            (self.mass_kg - c.gain(law) * regressor * sliding_mps * dt_s).clamp(c.min_kg, c.max_kg);
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on() -> MassAdaptationConfig {
        MassAdaptationConfig {
            enabled: true,
            ..Default::default()
        }
    }

    #[test]
    fn off_uses_the_configured_mass_and_never_moves() {
        let mut m = MassAdaptation::new(MassAdaptationConfig::default(), 1.5);
        m.update(LawKind::Proportional, [10.0; 2], 1.0, 0.001, true);
        assert_eq!(m.mass_kg(2.0), 2.0);
    }

    #[test]
    fn a_heavier_load_raises_the_estimate() {
        // accelerating (y_d'' > 0) and lagging behind (s < 0): the load is heavier than thought
        let mut m = MassAdaptation::new(on(), 1.5);
        m.update(LawKind::Proportional, [2.0, 0.0], -0.1, 0.01, true);
        assert!((m.mass_kg(1.5) - (1.5 + 5.0 * 2.0 * 0.1 * 0.01)).abs() < 1e-12);
        // the variable-structure law's own gain
        let mut v = MassAdaptation::new(on(), 1.5);
        v.update(LawKind::VariableStructure, [2.0, 0.0], -0.1, 0.01, true);
        // Slotine and Li's regressor y_r''
        let mut r = MassAdaptation::new(
            MassAdaptationConfig {
                regressor: MassRegressor::Reference,
                ..on()
            },
            1.5,
        );
        r.update(LawKind::Proportional, [0.0, 2.0], -0.1, 0.01, true);
        assert!((r.mass_kg(1.5) - (1.5 + 5.0 * 2.0 * 0.1 * 0.01)).abs() < 1e-12);
        assert!((v.mass_kg(1.5) - (1.5 + 1.0 * 2.0 * 0.1 * 0.01)).abs() < 1e-12);
    }

    #[test]
    fn projection_freeze_and_reset() {
        let mut m = MassAdaptation::new(on(), 1.5);
        m.update(LawKind::Proportional, [1e6; 2], 1.0, 1.0, true);
        assert_eq!(m.mass_kg(1.5), 0.5);
        m.update(LawKind::Proportional, [-1e6; 2], 1.0, 1.0, true);
        assert_eq!(m.mass_kg(1.5), 30.0);
        m.update(LawKind::Proportional, [1e6; 2], 1.0, 1.0, false);
        m.update(LawKind::Proportional, [1e6; 2], f64::NAN, 1.0, true);
        assert_eq!(m.mass_kg(1.5), 30.0);
        m.reset();
        assert_eq!(m.mass_kg(1.5), 1.5);
    }

    #[test]
    fn validation_names_the_field() {
        let cylinder = CylinderParams::default();
        assert!(on().validate(&cylinder).is_ok());
        let bad = MassAdaptationConfig {
            min_kg: 2.0,
            ..on()
        };
        assert_eq!(bad.validate(&cylinder).unwrap_err().field, "min_kg");
        let bad = MassAdaptationConfig {
            max_kg: 1.0,
            min_kg: 0.5,
            ..on()
        };
        assert_eq!(bad.validate(&cylinder).unwrap_err().field, "max_kg");
        let bad = MassAdaptationConfig {
            gain_variable_structure_kg_s_per_m2: 0.0,
            ..on()
        };
        assert_eq!(
            bad.validate(&cylinder).unwrap_err().field,
            "gain_variable_structure_kg_s_per_m2"
        );
    }
}
