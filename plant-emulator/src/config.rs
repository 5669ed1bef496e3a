//! All plant parameters in one serde/TOML struct whose defaults are the reference plant
//! (docs/model.md#reference-plant), and the checks of what the config alone can judge
//! ([`PlantConfig::field_problems`]). `plant-emulator/plant.example.toml` lists every key with
//! its default (a test keeps the two in step). Problems name the bad key by its dotted path,
//! e.g. `cylinder.mass_kg`. Whether the plant a config builds can be integrated is
//! `Plant::new`'s check; `PlantConfig::{problems, validate, from_toml_str}`, which answer for
//! both, are in `plant::validate`, so this module needs nothing from the plant.

use crate::friction::FrictionConfig;
use crate::sensors::SensorConfig;
use crate::valve::{SpoolConfig, ValveConfig};
use pneumatics::model::{require_positive, CylinderParams, InvalidParam};
use serde::{Deserialize, Serialize};

/// How [`crate::Plant::advance`] integrates (docs/model.md#plant).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize, Default)]
#[serde(rename_all = "lowercase")]
pub enum IntegratorMethod {
    /// Classical RK4 at the fixed `step_s` (sub-stepped where stiff): the reference method.
    Rk4,
    /// Dormand-Prince 5(4) with error control: one adaptive sequence of steps per call of
    /// `Plant::advance` (one control period), restarted at each call since the held command
    /// changes there (the default: >= 10x faster than `rk4` at 10 us, equally accurate).
    #[default]
    Dopri5,
}

impl IntegratorMethod {
    /// The name used in TOML and on the command line (`rk4`, `dopri5`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Rk4 => "rk4",
            Self::Dopri5 => "dopri5",
        }
    }
}

/// The integrator: its method and that method's step or tolerances.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct IntegratorConfig {
    /// `"rk4"` (the reference) or `"dopri5"` (the default).
    pub method: IntegratorMethod,
    /// RK4 step, s (default 10 us): the step of `method = "rk4"` (and of `Plant::step`), and
    /// the step the stiffness check of `Plant::new` is made at. The plant splits a step into
    /// equal sub-steps where the dynamics are stiffer than the step allows.
    pub step_s: f64,
    /// Dopri5 local error allowed per step, as a fraction of each variable's scale (stroke,
    /// 1 m/s, p_s - p_atm, F_s / sigma0, 1, spool omega): default 1e-8, in (0, 1e-2].
    pub tolerance: f64,
    /// Dopri5 smallest step, s (default 1e-7): a step this short is accepted whatever its
    /// error (an end-stop contact is a discontinuity no step resolves), in (0, 1e-4].
    pub min_step_s: f64,
}

/// Default [`IntegratorConfig::tolerance`].
pub const DEFAULT_TOLERANCE: f64 = 1.0e-8;

impl Default for IntegratorConfig {
    fn default() -> Self {
        Self {
            method: IntegratorMethod::default(),
            step_s: 1.0e-5,
            tolerance: DEFAULT_TOLERANCE,
            min_step_s: 1.0e-7,
        }
    }
}

impl IntegratorConfig {
    /// Every problem found, each naming its key relative to this section (e.g. `tolerance`).
    pub fn problems(&self) -> Vec<InvalidParam> {
        let mut out = Vec::new();
        for (name, value, max) in [
            ("step_s", self.step_s, 1e-3),
            ("tolerance", self.tolerance, 1e-2),
            ("min_step_s", self.min_step_s, 1e-4),
        ] {
            if let Err(e) = require_positive(name, value) {
                out.push(e);
            } else if value > max {
                out.push(InvalidParam::new(
                    name,
                    format!("must be <= {max:e}, got {value}"),
                ));
            }
        }
        out
    }
}

/// The state the plant starts from.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct InitialConfig {
    /// Piston position y, m (in [0, L]).
    pub position_m: f64,
    /// Piston velocity, m/s.
    pub velocity_mps: f64,
    /// Chamber 1 pressure, Pa absolute (default (p_s + p_atm)/2).
    pub p1_pa: f64,
    /// Chamber 2 pressure, Pa absolute (default (p_s + p_atm)/2).
    pub p2_pa: f64,
    /// LuGre bristle deflection z, m.
    pub bristle_z_m: f64,
}

impl Default for InitialConfig {
    fn default() -> Self {
        let mid = 0.5 * (7.0e5 + 1.013e5);
        Self {
            position_m: 0.5,
            velocity_mps: 0.0,
            p1_pa: mid,
            p2_pa: mid,
            bristle_z_m: 0.0,
        }
    }
}

/// Every parameter of the plant. Sections mirror the TOML tables.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
#[serde(default, deny_unknown_fields)]
pub struct PlantConfig {
    /// Constant external force on the piston, N, acting like friction (against positive y):
    /// `M y_dd = A (p1 - p2) - F_friction - external_force_n`, eq. (1).
    pub external_force_n: f64,
    /// Geometry, gas and supply (the paper's Section 7 and docs/model.md#reference-plant).
    pub cylinder: CylinderParams,
    /// Valve flow law and its parameters.
    pub valve: ValveConfig,
    /// LuGre friction.
    pub friction: FrictionConfig,
    /// Optional spool dynamics.
    pub spool: SpoolConfig,
    /// Sensor ranges and noise.
    pub sensors: SensorConfig,
    /// Integrator method and step or tolerances.
    pub integrator: IntegratorConfig,
    /// Initial state.
    pub initial: InitialConfig,
}

/// Largest initial piston speed accepted, m/s.
pub const MAX_INITIAL_SPEED_MPS: f64 = 20.0;
/// Initial chamber pressures may be at most this many times the supply pressure.
pub const INITIAL_PRESSURE_SUPPLY_FACTOR: f64 = 10.0;

/// A config that cannot be used.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum ConfigError {
    /// Not valid TOML, or a key that does not exist, or a value of the wrong type.
    #[error("plant config: {0}")]
    Parse(String),
    /// Parsed, but values out of range (each names its dotted key).
    #[error("plant config: {}", join_problems(.0))]
    Invalid(Vec<InvalidParam>),
}

fn join_problems(problems: &[InvalidParam]) -> String {
    problems
        .iter()
        .map(ToString::to_string)
        .collect::<Vec<_>>()
        .join("; ")
}

fn prefixed(section: &str, problems: Vec<InvalidParam>) -> impl Iterator<Item = InvalidParam> + '_ {
    problems
        .into_iter()
        .map(move |p| InvalidParam::new(format!("{section}.{}", p.field), p.reason))
}

impl PlantConfig {
    /// Every problem the config alone shows, each naming its dotted key (`cylinder.mass_kg`,
    /// ...). Whether the plant it builds can be integrated is `Plant::new`'s check;
    /// `PlantConfig::problems` (in `plant::validate`) runs both.
    pub fn field_problems(&self) -> Vec<InvalidParam> {
        let mut out = Vec::new();
        // A bound on |F| keeps the fixed-step integration meaningful (docs/fuzzing.md finding 1: 1e9 N
        // is finite but turns the state into NaN within two steps): ten times the cylinder's
        // stall force A (p_s - p_atm) is far beyond any load the axis can hold.
        let cyl = &self.cylinder;
        let force_bound_n = 10.0 * cyl.area_m2 * (cyl.supply_pressure_pa - cyl.atm_pressure_pa);
        if !self.external_force_n.is_finite() {
            out.push(InvalidParam::new(
                "external_force_n",
                format!("must be finite, got {}", self.external_force_n),
            ));
        } else if force_bound_n.is_finite()
            && force_bound_n > 0.0
            && self.external_force_n.abs() > force_bound_n
        {
            out.push(InvalidParam::new(
                "external_force_n",
                format!(
                    "|{}| N exceeds 10x the stall force A (p_s - p_atm) = {force_bound_n:.0} N",
                    self.external_force_n
                ),
            ));
        }
        out.extend(prefixed("cylinder", self.cylinder.problems()));
        out.extend(prefixed("valve", self.valve.problems()));
        out.extend(prefixed("friction", self.friction.problems()));
        out.extend(prefixed("spool", self.spool.problems()));
        out.extend(prefixed("sensors", self.sensors.problems()));
        out.extend(prefixed("integrator", self.integrator.problems()));
        let init = &self.initial;
        let stroke = self.cylinder.stroke_m;
        if !(init.position_m.is_finite() && init.position_m >= 0.0 && init.position_m <= stroke) {
            out.push(InvalidParam::new(
                "initial.position_m",
                format!(
                    "must be in [0, cylinder.stroke_m = {stroke}], got {}",
                    init.position_m
                ),
            ));
        }
        // a pneumatic piston moves a few m/s (docs/fuzzing.md findings 4 and 6: 1.6e3 and 4.0e5 m/s)
        if init.velocity_mps.is_finite() && init.velocity_mps.abs() > MAX_INITIAL_SPEED_MPS {
            out.push(InvalidParam::new(
                "initial.velocity_mps",
                format!(
                    "|{}| m/s exceeds {MAX_INITIAL_SPEED_MPS} m/s",
                    init.velocity_mps
                ),
            ));
        }
        for (name, value) in [
            ("initial.velocity_mps", init.velocity_mps),
            ("initial.bristle_z_m", init.bristle_z_m),
        ] {
            if !value.is_finite() {
                out.push(InvalidParam::new(
                    name,
                    format!("must be finite, got {value}"),
                ));
            }
        }
        // The LuGre bristles never deflect beyond F_s / sigma0 in steady state; a start far
        // beyond it is not a physical state and makes the z equation stiff (docs/fuzzing.md finding 2).
        let friction = &self.friction;
        let max_bristle_m = friction.static_n / friction.sigma0_n_per_m;
        if init.bristle_z_m.is_finite()
            && max_bristle_m.is_finite()
            && init.bristle_z_m.abs() > max_bristle_m
        {
            out.push(InvalidParam::new(
                "initial.bristle_z_m",
                format!(
                    "|{}| m exceeds friction.static_n / friction.sigma0_n_per_m = {max_bristle_m:e} m",
                    init.bristle_z_m
                ),
            ));
        }
        // a chamber starts at most at a few times the supply: far above it the gas spring is
        // too stiff for the integrator (docs/fuzzing.md finding 5: p1 = 3.2e118 Pa gave NaN at once)
        let max_initial_pa = INITIAL_PRESSURE_SUPPLY_FACTOR * self.cylinder.supply_pressure_pa;
        for (name, value) in [("initial.p1_pa", init.p1_pa), ("initial.p2_pa", init.p2_pa)] {
            if let Err(e) = require_positive(name, value) {
                out.push(e);
            } else if max_initial_pa.is_finite() && value > max_initial_pa {
                out.push(InvalidParam::new(
                    name,
                    format!(
                        "{value} Pa exceeds {INITIAL_PRESSURE_SUPPLY_FACTOR} x \
                         cylinder.supply_pressure_pa = {max_initial_pa} Pa"
                    ),
                ));
            }
        }
        out
    }

    /// Parses a TOML document (missing keys take their defaults) without validating it
    /// (`PlantConfig::from_toml_str` parses and validates).
    pub(crate) fn parse_toml_str(text: &str) -> Result<Self, ConfigError> {
        toml::from_str(text).map_err(|e| ConfigError::Parse(e.to_string()))
    }

    /// The config as a TOML document.
    pub fn to_toml_string(&self) -> String {
        // Serializing plain numbers, bools and unit enums into TOML cannot fail.
        toml::to_string(self).unwrap_or_default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const EXAMPLE: &str = include_str!("../plant.example.toml");

    #[test]
    fn example_file_parses_and_equals_the_defaults() {
        let parsed = PlantConfig::from_toml_str(EXAMPLE).unwrap();
        assert_eq!(parsed, PlantConfig::default());
    }

    /// The dotted keys of a TOML document.
    fn keys(value: &toml::Value, prefix: &str, out: &mut Vec<String>) {
        if let toml::Value::Table(table) = value {
            for (key, v) in table {
                let dotted = if prefix.is_empty() {
                    key.clone()
                } else {
                    format!("{prefix}.{key}")
                };
                if v.is_table() {
                    keys(v, &dotted, out);
                } else {
                    out.push(dotted);
                }
            }
        }
    }

    #[test]
    fn example_file_lists_every_key() {
        let mut expected = Vec::new();
        let default: toml::Value =
            toml::from_str(&PlantConfig::default().to_toml_string()).unwrap();
        keys(&default, "", &mut expected);
        let mut listed = Vec::new();
        keys(&toml::from_str(EXAMPLE).unwrap(), "", &mut listed);
        expected.sort();
        listed.sort();
        assert_eq!(listed, expected);
        assert!(expected.len() > 40, "{expected:?}");
    }

    #[test]
    fn defaults_are_valid_and_round_trip_through_toml() {
        let config = PlantConfig::default();
        assert!(config.problems().is_empty(), "{:?}", config.problems());
        assert_eq!(
            PlantConfig::from_toml_str(&config.to_toml_string()).unwrap(),
            config
        );
        assert_eq!(PlantConfig::from_toml_str("").unwrap(), config);
    }

    #[test]
    fn invalid_values_name_their_dotted_key() {
        for (toml_text, key) in [
            ("[cylinder]\nmass_kg = -1.0", "cylinder.mass_kg"),
            ("[cylinder]\nstroke_m = 0.0", "cylinder.stroke_m"),
            (
                "[cylinder]\nsupply_pressure_pa = 1.0e5",
                "cylinder.supply_pressure_pa",
            ),
            ("[valve]\nq1_fill_kgps = 0.0", "valve.q1_fill_kgps"),
            ("[friction]\ncoulomb_n = -2.0", "friction.coulomb_n"),
            ("[spool]\ndamping_ratio = -0.1", "spool.damping_ratio"),
            (
                "[sensors]\npressure_max_pa = 0.0",
                "sensors.pressure_max_pa",
            ),
            ("[integrator]\nstep_s = 0.0", "integrator.step_s"),
            ("[integrator]\nstep_s = 0.01", "integrator.step_s"),
            ("[integrator]\ntolerance = 0.0", "integrator.tolerance"),
            ("[integrator]\ntolerance = 0.5", "integrator.tolerance"),
            ("[integrator]\nmin_step_s = -1.0", "integrator.min_step_s"),
            ("[initial]\nposition_m = 1.5", "initial.position_m"),
            ("[initial]\np2_pa = -3.0", "initial.p2_pa"),
            ("external_force_n = nan", "external_force_n"),
        ] {
            match PlantConfig::from_toml_str(toml_text) {
                Err(ConfigError::Invalid(problems)) => {
                    assert_eq!(problems[0].field, key, "{toml_text}");
                    assert!(ConfigError::Invalid(problems).to_string().contains(key));
                }
                other => panic!("{toml_text}: expected Invalid, got {other:?}"),
            }
        }
    }

    #[test]
    fn unknown_keys_and_bad_kinds_are_parse_errors_naming_them() {
        let err = PlantConfig::from_toml_str("[cylinder]\nmas_kg = 1.0").unwrap_err();
        assert!(matches!(err, ConfigError::Parse(_)));
        assert!(err.to_string().contains("mas_kg"), "{err}");
        let err = PlantConfig::from_toml_str("[integrator]\nmethod = \"euler\"").unwrap_err();
        assert!(err.to_string().contains("euler"), "{err}");
        let parsed = PlantConfig::from_toml_str("[integrator]\nmethod = \"rk4\"").unwrap();
        assert_eq!(parsed.integrator.method, IntegratorMethod::Rk4);
        let err = PlantConfig::from_toml_str("[valve]\nkind = \"magic\"").unwrap_err();
        assert!(err.to_string().contains("magic"), "{err}");
        let parsed = PlantConfig::from_toml_str("[valve]\nkind = \"iso6358\"").unwrap();
        assert_eq!(parsed.valve.kind, crate::valve::ValveKind::Iso6358);
    }
}
