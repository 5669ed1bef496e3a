//! What a valid plant config is: one [`Plant::new`] accepts. The config's own field checks
//! ([`PlantConfig::field_problems`], in `config.rs`) come first; when they all pass, the plant
//! built from it must be integrable at its step (the stiffness check, see [`super::stiffness`]).
//! `problems`, `validate` and `from_toml_str` answer for both, so they live here, above the
//! plant, and `config.rs` needs nothing from it.

use super::Plant;
use crate::config::{ConfigError, PlantConfig};
use pneumatics::model::InvalidParam;

impl PlantConfig {
    /// Every problem found, each naming its dotted key (`cylinder.mass_kg`, ...): the field
    /// checks, or, when they all pass, the plant's stiffness check (`friction.sigma1_ns_per_m`,
    /// ..., and `integrator.step_s`).
    pub fn problems(&self) -> Vec<InvalidParam> {
        match Plant::checked(*self) {
            Ok(_) => Vec::new(),
            Err(problems) => problems,
        }
    }

    /// `Ok` when valid ([`Plant::new`] accepts it), else every problem.
    pub fn validate(&self) -> Result<(), ConfigError> {
        Plant::checked(*self)
            .map(drop)
            .map_err(ConfigError::Invalid)
    }

    /// Parses and validates a TOML document (missing keys take their defaults).
    pub fn from_toml_str(text: &str) -> Result<Self, ConfigError> {
        let config = Self::parse_toml_str(text)?;
        config.validate()?;
        Ok(config)
    }
}
