//! Sensor scaling from raw counts to SI and back, from config.
//!
//! Each channel is a straight line through two points, `raw = [r0, r1]` counts mapping to
//! `physical = [v0, v1]` in SI units, plus an `offset` added after scaling (zero calibration):
//! `si = v0 + (raw - r0) * (v1 - v0) / (r1 - r0) + offset`.
//! The defaults are the scaling of `pneuma-daq.dbc`: position 0..65535 = 0..1 m, pressures
//! 0..65535 = 0..1e6 Pa absolute, temperature 0.01 K per count around 273.15 K.
//!
//! In the daemon's config (TOML), all keys optional:
//! ```toml
//! [scaling.position]        # m
//! raw = [0, 65535]          # counts at the two calibration points
//! physical = [0.0, 1.0]     # m at those points
//! offset = 0.0              # m, added after scaling
//! [scaling.p1]              # Pa absolute; likewise p2, supply
//! physical = [0.0, 1.0e6]
//! [scaling.temperature]     # K; raw is the signed i16 of TPDO2
//! raw = [0, 100]
//! physical = [273.15, 274.15]
//! ```

use serde::{Deserialize, Serialize};

use crate::protocol::{Tpdo1, Tpdo2};

/// A scaling value that cannot work; the message names the field.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("scaling.{field}: {reason}")]
pub struct ScalingError {
    pub field: String,
    pub reason: String,
}

/// One linear channel: raw counts to an SI value.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct LinearScale {
    /// Raw counts at the two calibration points.
    pub raw: [i64; 2],
    /// SI values at the two calibration points (m, Pa or K).
    pub physical: [f64; 2],
    /// SI value added after scaling (zero calibration), same unit as `physical`.
    #[serde(default)]
    pub offset: f64,
}

impl LinearScale {
    /// A scale with no offset.
    pub const fn new(raw: [i64; 2], physical: [f64; 2]) -> Self {
        LinearScale {
            raw,
            physical,
            offset: 0.0,
        }
    }

    /// SI value per count.
    pub fn factor(&self) -> f64 {
        (self.physical[1] - self.physical[0]) / (self.raw[1] - self.raw[0]) as f64
    }

    /// SI value at raw 0 (the DBC "offset").
    pub fn value_at_raw_zero(&self) -> f64 {
        self.physical[0] - self.raw[0] as f64 * self.factor() + self.offset
    }

    /// The SI value of a raw reading.
    pub fn to_si(&self, raw: f64) -> f64 {
        self.physical[0] + (raw - self.raw[0] as f64) * self.factor() + self.offset
    }

    /// The raw value (not rounded) that reads as `si`.
    pub fn to_raw(&self, si: f64) -> f64 {
        self.raw[0] as f64 + (si - self.offset - self.physical[0]) / self.factor()
    }

    /// The u16 count that reads closest to `si` (saturating; NaN gives 0): what a DAQ sends.
    pub fn to_raw_u16(&self, si: f64) -> u16 {
        let raw = self.to_raw(si).round();
        if raw.is_nan() {
            0
        } else {
            raw.clamp(0.0, f64::from(u16::MAX)) as u16
        }
    }

    /// The i16 count that reads closest to `si` (saturating; NaN gives 0).
    pub fn to_raw_i16(&self, si: f64) -> i16 {
        let raw = self.to_raw(si).round();
        if raw.is_nan() {
            0
        } else {
            raw.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
        }
    }

    fn validate(&self, field: &str, raw_range: (i64, i64)) -> Result<(), ScalingError> {
        let error = |reason: String| ScalingError {
            field: field.to_string(),
            reason,
        };
        for raw in self.raw {
            if raw < raw_range.0 || raw > raw_range.1 {
                return Err(error(format!(
                    "raw point {raw} is outside the signal's range {}..={}",
                    raw_range.0, raw_range.1
                )));
            }
        }
        if self.raw[0] == self.raw[1] {
            return Err(error("the two raw points are equal".to_string()));
        }
        if !self.physical.iter().all(|v| v.is_finite()) || !self.offset.is_finite() {
            return Err(error(
                "physical points and offset must be finite numbers".to_string(),
            ));
        }
        if self.physical[0] == self.physical[1] {
            return Err(error("the two physical points are equal".to_string()));
        }
        Ok(())
    }
}

/// Position (m), pressures (Pa absolute) and temperature (K) of the DAQ, from raw counts.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorScaling {
    /// Piston position, m (TPDO1 `position`, u16).
    pub position: LinearScale,
    /// Chamber 1 pressure, Pa absolute (TPDO1 `p1`, u16).
    pub p1: LinearScale,
    /// Chamber 2 pressure, Pa absolute (TPDO1 `p2`, u16).
    pub p2: LinearScale,
    /// Supply pressure, Pa absolute (TPDO2 `supply`, u16).
    pub supply: LinearScale,
    /// Air temperature, K (TPDO2 `temperature`, i16).
    pub temperature: LinearScale,
}

/// Full scale of the u16 sensor signals.
const U16_FULL: i64 = u16::MAX as i64;

impl Default for SensorScaling {
    /// The scaling written in `pneuma-daq.dbc`.
    fn default() -> Self {
        let pressure = LinearScale::new([0, U16_FULL], [0.0, 1.0e6]);
        SensorScaling {
            position: LinearScale::new([0, U16_FULL], [0.0, 1.0]),
            p1: pressure,
            p2: pressure,
            supply: pressure,
            temperature: LinearScale::new([0, 100], [273.15, 274.15]),
        }
    }
}

/// TPDO1 in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tpdo1Si {
    /// m
    pub position_m: f64,
    /// Pa absolute
    pub p1_pa: f64,
    /// Pa absolute
    pub p2_pa: f64,
}

/// TPDO2's sensors in SI units.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Tpdo2Si {
    /// Pa absolute
    pub supply_pa: f64,
    /// K
    pub temperature_k: f64,
}

impl SensorScaling {
    /// Checks every channel; the error names the first bad field (`scaling.p1: ...`).
    pub fn validate(&self) -> Result<(), ScalingError> {
        let u16_range = (0, U16_FULL);
        let i16_range = (i64::from(i16::MIN), i64::from(i16::MAX));
        self.position.validate("position", u16_range)?;
        self.p1.validate("p1", u16_range)?;
        self.p2.validate("p2", u16_range)?;
        self.supply.validate("supply", u16_range)?;
        self.temperature.validate("temperature", i16_range)?;
        Ok(())
    }

    /// TPDO1 in SI units.
    pub fn tpdo1_to_si(&self, tpdo1: &Tpdo1) -> Tpdo1Si {
        Tpdo1Si {
            position_m: self.position.to_si(f64::from(tpdo1.position_raw)),
            p1_pa: self.p1.to_si(f64::from(tpdo1.p1_raw)),
            p2_pa: self.p2.to_si(f64::from(tpdo1.p2_raw)),
        }
    }

    /// TPDO2's sensors in SI units.
    pub fn tpdo2_to_si(&self, tpdo2: &Tpdo2) -> Tpdo2Si {
        Tpdo2Si {
            supply_pa: self.supply.to_si(f64::from(tpdo2.supply_raw)),
            temperature_k: self.temperature.to_si(f64::from(tpdo2.temperature_raw)),
        }
    }

    /// The TPDO1 a DAQ sends for these SI readings (quantized, saturating).
    pub fn tpdo1_from_si(&self, si: &Tpdo1Si, counter: u8) -> Tpdo1 {
        Tpdo1 {
            position_raw: self.position.to_raw_u16(si.position_m),
            p1_raw: self.p1.to_raw_u16(si.p1_pa),
            p2_raw: self.p2.to_raw_u16(si.p2_pa),
            counter,
        }
    }

    /// The TPDO2 a DAQ sends for these SI readings and status bits (quantized, saturating).
    pub fn tpdo2_from_si(&self, si: &Tpdo2Si, status: u8, counter: u8) -> Tpdo2 {
        Tpdo2 {
            supply_raw: self.supply.to_raw_u16(si.supply_pa),
            temperature_raw: self.temperature.to_raw_i16(si.temperature_k),
            status,
            counter,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn defaults_are_valid_and_map_the_ends() {
        let scaling = SensorScaling::default();
        scaling.validate().unwrap();
        assert_eq!(scaling.position.to_si(0.0), 0.0);
        assert!((scaling.position.to_si(65535.0) - 1.0).abs() < 1e-12);
        assert!((scaling.p1.to_si(65535.0) - 1.0e6).abs() < 1e-6);
        assert!((scaling.temperature.to_si(2000.0) - 293.15).abs() < 1e-9);
    }

    #[test]
    fn si_to_raw_and_back_is_within_half_a_count() {
        let scaling = SensorScaling::default();
        let si = Tpdo1Si {
            position_m: 0.5,
            p1_pa: 400_000.0,
            p2_pa: 300_000.0,
        };
        let raw = scaling.tpdo1_from_si(&si, 7);
        let back = scaling.tpdo1_to_si(&raw);
        assert!((back.position_m - 0.5).abs() <= 0.5 / 65535.0);
        assert!((back.p1_pa - 400_000.0).abs() <= 0.5 * 1e6 / 65535.0);
        // 300 kPa is exactly half-way between two counts.
        assert!((back.p2_pa - 300_000.0).abs() <= 0.5 * 1e6 / 65535.0 + 1e-6);
        // Out of range saturates.
        let wild = scaling.tpdo1_from_si(
            &Tpdo1Si {
                position_m: -1.0,
                p1_pa: 5e6,
                p2_pa: f64::NAN,
            },
            1,
        );
        assert_eq!(
            (wild.position_raw, wild.p1_raw, wild.p2_raw),
            (0, u16::MAX, 0)
        );
    }

    #[test]
    fn offsets_and_12_bit_ranges_apply() {
        let scale = LinearScale {
            raw: [0, 4095],
            physical: [0.0, 0.5],
            offset: 0.01,
        };
        assert!((scale.to_si(4095.0) - 0.51).abs() < 1e-12);
        assert!((scale.to_raw(0.26) - 2047.5).abs() < 1e-9);
        assert!((scale.value_at_raw_zero() - 0.01).abs() < 1e-12);
    }

    #[test]
    fn bad_config_names_the_field() {
        let text = "[position]\nraw = [0, 0]\nphysical = [0.0, 1.0]\n";
        let scaling: SensorScaling = toml::from_str(text).unwrap();
        let error = scaling.validate().unwrap_err();
        assert_eq!(error.field, "position");
        assert!(
            error.to_string().starts_with("scaling.position:"),
            "{error}"
        );

        let text = "[p2]\nraw = [0, 70000]\nphysical = [0.0, 1.0e6]\n";
        let error = toml::from_str::<SensorScaling>(text)
            .unwrap()
            .validate()
            .unwrap_err();
        assert_eq!(error.field, "p2");

        let text = "[supply]\nraw = [0, 100]\nphysical = [1.0, 1.0]\n";
        assert_eq!(
            toml::from_str::<SensorScaling>(text)
                .unwrap()
                .validate()
                .unwrap_err()
                .field,
            "supply"
        );

        assert!(toml::from_str::<SensorScaling>("[position]\nrange = [0, 1]\n").is_err());
        let partial: SensorScaling =
            toml::from_str("[p1]\nraw = [0, 65535]\nphysical = [1.0e5, 1.1e6]\n").unwrap();
        assert_eq!(partial.position, SensorScaling::default().position);
        assert!((partial.p1.to_si(0.0) - 1.0e5).abs() < 1e-9);
    }
}
