//! `[limits]`: the safety limits checked every cycle and the limits commands are checked
//! against, with their defaults and the per-key validation ([`LimitsConfig::validate`]); the
//! physical ranges that keep each protection real are in `protection.rs`.

use pneumatics::model::InvalidParam;
use serde::{Deserialize, Serialize};

use super::{GainRangesConfig, Protections};

/// Safety limits checked every cycle (`[limits]`); crossing one latches a fault and puts the
/// valve to its safe command.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LimitsConfig {
    /// Lowest allowed measured position, m. Default -0.01 (a margin below the end stop).
    pub position_min_m: f64,
    /// Highest allowed measured position, m. Default 1.01.
    pub position_max_m: f64,
    /// Largest allowed |y - y_d|, m, checked after `following_error_grace_s`. Default 0.1.
    pub max_following_error_m: f64,
    /// Time after start during which the following error is not checked, s. Default 0.5.
    pub following_error_grace_s: f64,
    /// Highest allowed chamber pressure, Pa absolute. Default 9.5e5.
    pub max_pressure_pa: f64,
    /// Lowest allowed chamber pressure, Pa absolute (below atmosphere: a broken sensor or wire).
    /// Default 5e4; in [1e4, 1.013e5].
    pub min_pressure_pa: f64,
    /// Lowest allowed measured supply pressure while Running, Pa absolute (`supply_pressure`).
    /// Default 5e5 (the reference plant's supply is 7e5).
    pub min_supply_pa: f64,
    /// Highest allowed measured supply pressure while Running, Pa absolute. Default 9e5.
    pub max_supply_pa: f64,
    /// Largest reference speed |y_d'| a trajectory command may ask, m/s; (0, 10]. Default 2.0:
    /// the reference plant's valve passes at most Q R T / p_s = 0.012 kg/s x 287 J/(kg K) x
    /// 293 K / 7e5 Pa = 1.44e-3 m^3/s out of the exhausting chamber (choked flow scales with
    /// its pressure), i.e. 3.4 m/s over the 4.19e-4 m^2 piston, unloaded; the emulated axis
    /// reaches about 2 m/s at full command (docs/model.md#reference-plant).
    pub max_speed_mps: f64,
    /// Largest reference acceleration |y_d''| a trajectory command may ask, m/s^2;
    /// (0, 1000]. Default 100: the supply's largest force (p_s - p_atm) A = 5.99e5 Pa x
    /// 4.19e-4 m^2 = 251 N on the 1.5 kg moving mass is 167 m/s^2, less 40 % for friction and
    /// the pressure law's headroom (docs/model.md#reference-plant).
    pub max_acceleration_mps2: f64,
    /// A gain set applied while Running is ramped linearly from the old gains over this long,
    /// s; [0, 10], 0 = at once. Default 0.5. Outside Running a set applies at once.
    pub gain_ramp_s: f64,
    /// `[limits.gains]`: the range of each run-time gain.
    pub gains: GainRangesConfig,
    /// Protections switched off on purpose: any of "following_error", "min_pressure",
    /// "overruns". Default [] (every protection on). Each one listed is logged at warn on every
    /// start and its limit is not range-checked.
    pub allow_disabled: Protections,
}

impl Default for LimitsConfig {
    fn default() -> Self {
        Self {
            position_min_m: -0.01,
            position_max_m: 1.01,
            max_following_error_m: 0.1,
            following_error_grace_s: 0.5,
            max_pressure_pa: 9.5e5,
            min_pressure_pa: 5e4,
            min_supply_pa: 5e5,
            max_supply_pa: 9e5,
            max_speed_mps: 2.0,
            max_acceleration_mps2: 100.0,
            gain_ramp_s: 0.5,
            gains: GainRangesConfig::default(),
            allow_disabled: Protections::default(),
        }
    }
}

impl LimitsConfig {
    pub(super) fn validate(&self) -> Result<(), InvalidParam> {
        for (name, v) in [
            ("position_min_m", self.position_min_m),
            ("position_max_m", self.position_max_m),
        ] {
            if !v.is_finite() {
                return Err(InvalidParam::new(name, format!("must be finite, got {v}")));
            }
        }
        if self.position_max_m <= self.position_min_m {
            return Err(InvalidParam::new(
                "position_max_m",
                format!(
                    "must exceed position_min_m ({}), got {}",
                    self.position_min_m, self.position_max_m
                ),
            ));
        }
        pneumatics::model::require_positive("max_following_error_m", self.max_following_error_m)?;
        pneumatics::model::require_positive("max_pressure_pa", self.max_pressure_pa)?;
        if !(self.min_pressure_pa.is_finite()
            && self.min_pressure_pa >= 0.0
            && self.min_pressure_pa < self.max_pressure_pa)
        {
            return Err(InvalidParam::new(
                "min_pressure_pa",
                format!(
                    "must be finite, >= 0 and below max_pressure_pa ({}), got {}",
                    self.max_pressure_pa, self.min_pressure_pa
                ),
            ));
        }
        if !(self.min_supply_pa.is_finite()
            && self.min_supply_pa > 0.0
            && self.max_supply_pa.is_finite()
            && self.min_supply_pa < self.max_supply_pa)
        {
            return Err(InvalidParam::new(
                "min_supply_pa",
                format!(
                    "must be finite, > 0 and below max_supply_pa ({}), got {}",
                    self.max_supply_pa, self.min_supply_pa
                ),
            ));
        }
        if !(self.following_error_grace_s.is_finite() && self.following_error_grace_s >= 0.0) {
            return Err(InvalidParam::new(
                "following_error_grace_s",
                format!(
                    "must be finite and >= 0, got {}",
                    self.following_error_grace_s
                ),
            ));
        }
        Ok(())
    }
}
