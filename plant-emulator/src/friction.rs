//! LuGre friction (Canudas de Wit, Olsson, Astrom and Lischinsky, 1995): the friction force `F`
//! of eq. (1), unmodelled by the controller.
//!
//! With `g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2)` (the Stribeck curve, N):
//! - bristle deflection rate `z_dot = v - sigma0 |v| z / g(v)` (m/s),
//! - friction force `F = sigma0 z + sigma1 z_dot + sigma2 v` (N, opposing positive motion).
//!
//! At a constant velocity `z` settles to `sign(v) g(v) / sigma0`, so the steady friction is
//! `F_ss(v) = sign(v) g(v) + sigma2 v`: the Stribeck curve.
//!
//! The bristle state is stiff at speed: its relaxation rate is `sigma0 |v| / g(v)`, up to
//! `sigma0 |v| / F_c` (about 9000 1/s at 0.9 m/s with the reference values). The plant's
//! integrators handle it explicitly (see `plant`): Dopri5's error control shortens its steps
//! where it matters, RK4 bounds `rate * step` by sub-stepping.

use pneumatics::model::{require_positive, InvalidParam};
use serde::{Deserialize, Serialize};

/// LuGre parameters (defaults: the reference plant of docs/model.md#reference-plant, a 25 mm
/// cylinder).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct FrictionConfig {
    /// Friction on (`false`: F = 0 and the bristle state stays put).
    pub enabled: bool,
    /// Bristle stiffness sigma0, N/m.
    pub sigma0_n_per_m: f64,
    /// Bristle damping sigma1, N s/m.
    pub sigma1_ns_per_m: f64,
    /// Viscous friction coefficient sigma2, N s/m.
    pub sigma2_ns_per_m: f64,
    /// Coulomb friction level F_c, N.
    pub coulomb_n: f64,
    /// Static (breakaway) friction level F_s, N (>= F_c).
    pub static_n: f64,
    /// Stribeck velocity v_s, m/s.
    pub stribeck_velocity_mps: f64,
}

impl Default for FrictionConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            sigma0_n_per_m: 1.0e5,
            sigma1_ns_per_m: 300.0,
            sigma2_ns_per_m: 28.0,
            coulomb_n: 10.0,
            static_n: 15.0,
            stribeck_velocity_mps: 0.01,
        }
    }
}

impl FrictionConfig {
    /// Every problem found, each naming its key relative to this section (e.g. `coulomb_n`).
    pub fn problems(&self) -> Vec<InvalidParam> {
        let mut out = Vec::new();
        for (name, value) in [
            ("sigma0_n_per_m", self.sigma0_n_per_m),
            ("coulomb_n", self.coulomb_n),
            ("static_n", self.static_n),
            ("stribeck_velocity_mps", self.stribeck_velocity_mps),
        ] {
            if let Err(e) = require_positive(name, value) {
                out.push(e);
            }
        }
        for (name, value) in [
            ("sigma1_ns_per_m", self.sigma1_ns_per_m),
            ("sigma2_ns_per_m", self.sigma2_ns_per_m),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                out.push(InvalidParam::new(
                    name,
                    format!("must be finite and >= 0, got {value}"),
                ));
            }
        }
        if self.static_n.is_finite() && self.coulomb_n.is_finite() && self.static_n < self.coulomb_n
        {
            out.push(InvalidParam::new(
                "static_n",
                format!(
                    "must be >= coulomb_n ({} N), got {} N",
                    self.coulomb_n, self.static_n
                ),
            ));
        }
        out
    }
}

/// The LuGre model with its parameters, ready to evaluate (pure functions of `v` and `z`).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct LuGre {
    config: FrictionConfig,
    /// 1 / v_s, s/m.
    inverse_stribeck_velocity: f64,
    /// 1 / F_c, 1/N.
    inverse_coulomb: f64,
    /// sigma1 + sigma2, N s/m.
    sigma1_plus_sigma2: f64,
}

/// Beyond this `(v/v_s)^2` the Stribeck term `exp(-(v/v_s)^2)` is below 1e-21: taken as 0
/// (saves an `exp` per evaluation at speed).
const STRIBECK_EXPONENT_CUTOFF: f64 = 48.0;

impl LuGre {
    /// The model for validated parameters (see [`FrictionConfig::problems`]).
    pub fn new(config: FrictionConfig) -> Self {
        Self {
            config,
            inverse_stribeck_velocity: 1.0 / config.stribeck_velocity_mps,
            inverse_coulomb: 1.0 / config.coulomb_n,
            sigma1_plus_sigma2: config.sigma1_ns_per_m + config.sigma2_ns_per_m,
        }
    }

    /// The parameters.
    pub fn config(&self) -> &FrictionConfig {
        &self.config
    }

    /// Stribeck level `g(v) = F_c + (F_s - F_c) exp(-(v/v_s)^2)`, N (always >= F_c > 0).
    #[inline]
    pub fn stribeck_level_n(&self, velocity_mps: f64) -> f64 {
        let w = velocity_mps * self.inverse_stribeck_velocity;
        let w2 = w * w;
        let c = &self.config;
        if w2 > STRIBECK_EXPONENT_CUTOFF {
            c.coulomb_n
        } else {
            c.coulomb_n + (c.static_n - c.coulomb_n) * (-w2).exp()
        }
    }

    /// Bristle deflection rate `z_dot = v - sigma0 |v| z / g(v)`, m/s (0 when disabled).
    #[inline]
    pub fn bristle_rate_mps(&self, velocity_mps: f64, bristle_z_m: f64) -> f64 {
        if !self.config.enabled {
            return 0.0;
        }
        velocity_mps
            - self.config.sigma0_n_per_m * velocity_mps.abs() * bristle_z_m
                / self.stribeck_level_n(velocity_mps)
    }

    /// Friction force `F = sigma0 z + sigma1 z_dot + sigma2 v`, N, given the bristle rate from
    /// [`Self::bristle_rate_mps`] (0 when disabled).
    #[inline]
    pub fn force_n(&self, velocity_mps: f64, bristle_z_m: f64, bristle_rate_mps: f64) -> f64 {
        if !self.config.enabled {
            return 0.0;
        }
        let c = &self.config;
        c.sigma0_n_per_m * bristle_z_m
            + c.sigma1_ns_per_m * bristle_rate_mps
            + c.sigma2_ns_per_m * velocity_mps
    }

    /// Bristle rate and friction force together, `(z_dot m/s, F N)`, as the integrator needs
    /// them (same values as [`Self::bristle_rate_mps`] and [`Self::force_n`]; at speed, where
    /// `g(v) = F_c`, it multiplies by a precomputed `1/F_c` instead of dividing).
    #[inline(always)]
    pub fn rates(&self, velocity_mps: f64, bristle_z_m: f64) -> (f64, f64) {
        let c = &self.config;
        if !c.enabled {
            return (0.0, 0.0);
        }
        let w = velocity_mps * self.inverse_stribeck_velocity;
        let w2 = w * w;
        let inverse_level = if w2 > STRIBECK_EXPONENT_CUTOFF {
            self.inverse_coulomb
        } else {
            1.0 / (c.coulomb_n + (c.static_n - c.coulomb_n) * (-w2).exp())
        };
        // regrouped for a short dependency chain from v (the terms in z and v alone are
        // formed in parallel): F = sigma0 z + (sigma1 + sigma2) v - sigma1 sigma0 |v| z / g
        let relaxation = c.sigma0_n_per_m * inverse_level * (velocity_mps.abs() * bristle_z_m);
        let bristle_rate = velocity_mps - relaxation;
        let force = (c.sigma0_n_per_m * bristle_z_m + self.sigma1_plus_sigma2 * velocity_mps)
            - c.sigma1_ns_per_m * relaxation;
        (bristle_rate, force)
    }

    /// Steady-state friction at a constant velocity: `sign(v) g(v) + sigma2 v`, N.
    pub fn steady_state_force_n(&self, velocity_mps: f64) -> f64 {
        if !self.config.enabled || velocity_mps == 0.0 {
            return 0.0;
        }
        velocity_mps.signum() * self.stribeck_level_n(velocity_mps)
            + self.config.sigma2_ns_per_m * velocity_mps
    }

    /// Upper bound of the bristle relaxation rate at `v`, 1/s: `sigma0 |v| / F_c`.
    #[inline]
    pub fn stiffness_bound_per_s(&self, velocity_mps: f64) -> f64 {
        if !self.config.enabled {
            return 0.0;
        }
        self.config.sigma0_n_per_m * velocity_mps.abs() / self.config.coulomb_n
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn reference_values_are_valid_and_bad_ones_are_named() {
        assert!(FrictionConfig::default().problems().is_empty());
        let bad = FrictionConfig {
            static_n: 5.0,
            ..Default::default()
        };
        assert_eq!(bad.problems()[0].field, "static_n");
        let bad = FrictionConfig {
            sigma1_ns_per_m: -1.0,
            ..Default::default()
        };
        assert_eq!(bad.problems()[0].field, "sigma1_ns_per_m");
        let bad = FrictionConfig {
            stribeck_velocity_mps: 0.0,
            ..Default::default()
        };
        assert_eq!(bad.problems()[0].field, "stribeck_velocity_mps");
    }

    /// Integrates the bristle state alone at a fixed velocity (RK4, step bounded so that
    /// rate * step <= 0.2) until it settles, and returns the friction force there.
    fn settled_friction(model: &LuGre, velocity_mps: f64) -> f64 {
        let rate = model.stiffness_bound_per_s(velocity_mps).max(1.0);
        let step = 0.2 / rate;
        let mut z = 0.0;
        // 60 time constants of the slowest (g = F_s) relaxation
        let steps = (60.0 * model.config().static_n / model.config().coulomb_n / 0.2) as usize;
        for _ in 0..steps {
            let k1 = model.bristle_rate_mps(velocity_mps, z);
            let k2 = model.bristle_rate_mps(velocity_mps, z + 0.5 * step * k1);
            let k3 = model.bristle_rate_mps(velocity_mps, z + 0.5 * step * k2);
            let k4 = model.bristle_rate_mps(velocity_mps, z + step * k3);
            z += step / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4);
        }
        model.force_n(velocity_mps, z, model.bristle_rate_mps(velocity_mps, z))
    }

    #[test]
    fn steady_friction_follows_the_stribeck_curve_within_one_percent() {
        let model = LuGre::new(FrictionConfig::default());
        let c = *model.config();
        for velocity in [
            1e-4, 3e-4, 1e-3, 3e-3, 0.01, 0.02, 0.05, 0.1, 0.3, 0.9, 2.0, -1e-3, -0.01, -0.5,
        ] {
            let simulated = settled_friction(&model, velocity);
            // docs/model.md#friction: F_c + (F_s - F_c) e^-(v/v_s)^2 + sigma2 v, odd in v
            let expected = velocity.signum()
                * (c.coulomb_n
                    + (c.static_n - c.coulomb_n)
                        * (-(velocity / c.stribeck_velocity_mps).powi(2)).exp())
                + c.sigma2_ns_per_m * velocity;
            let relative = (simulated - expected).abs() / expected.abs();
            assert!(
                relative < 0.01,
                "v = {velocity}: simulated {simulated} N, Stribeck {expected} N"
            );
        }
    }

    #[test]
    fn stribeck_curve_falls_from_static_to_coulomb_then_rises_viscously() {
        let model = LuGre::new(FrictionConfig::default());
        let at_rest = model.steady_state_force_n(1e-6);
        let at_minimum = model.steady_state_force_n(0.03);
        let at_speed = model.steady_state_force_n(0.9);
        assert!((at_rest - 15.0).abs() < 0.01, "{at_rest}");
        assert!(at_minimum < at_rest && at_minimum < at_speed);
        // docs/model.md#friction: about 35 N at 0.9 m/s
        assert!((at_speed - 35.2).abs() < 0.1, "{at_speed}");
    }

    #[test]
    fn combined_rates_agree_with_the_separate_functions() {
        let model = LuGre::new(FrictionConfig::default());
        for v in [0.0, 1e-3, -0.02, 0.5, -2.0] {
            for z in [0.0, 1e-4, -1.5e-4] {
                let (rate, force) = model.rates(v, z);
                let expected_rate = model.bristle_rate_mps(v, z);
                assert!((rate - expected_rate).abs() <= 1e-15 * expected_rate.abs().max(1e-3));
                let expected_force = model.force_n(v, z, expected_rate);
                assert!((force - expected_force).abs() <= 1e-12 * expected_force.abs().max(1.0));
            }
        }
    }

    #[test]
    fn disabled_friction_is_zero() {
        let model = LuGre::new(FrictionConfig {
            enabled: false,
            ..Default::default()
        });
        assert_eq!(model.bristle_rate_mps(0.5, 1e-4), 0.0);
        assert_eq!(model.force_n(0.5, 1e-4, 0.3), 0.0);
        assert_eq!(model.steady_state_force_n(0.5), 0.0);
        assert_eq!(model.rates(0.5, 1e-4), (0.0, 0.0));
    }
}
