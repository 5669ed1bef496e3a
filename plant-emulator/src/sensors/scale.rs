//! The sensors' ranges and quantization: [`SensorConfig`] (the `sensors` section of the plant
//! config), 16-bit counts and back, the temperature count, and one sample's counts
//! ([`SensorCounts`]) and SI values ([`SensorReadings`]).
//!
//! Conversion: `counts = round((x - min) / (max - min) * 65535)`, clamped to 0..=65535 (an
//! out-of-range signal saturates like an ADC). The default ranges are position 0..1 m (= 0..L
//! of the reference stroke) and pressure 0..10 bar absolute (resolution 15.3 um and 15.3 Pa).
//! Temperature is reported as a signed count of 0.01 degC ([`TEMPERATURE_KELVIN_PER_COUNT`],
//! [`TEMPERATURE_ZERO_K`]).

use pneumatics::model::InvalidParam;
use serde::{Deserialize, Serialize};

/// Full scale of a 16-bit sensor channel, counts.
pub const FULL_SCALE_COUNTS: u16 = u16::MAX;
/// Temperature resolution: kelvin (= degC) per count of `temperature_raw`.
pub const TEMPERATURE_KELVIN_PER_COUNT: f64 = 0.01;
/// Temperature at `temperature_raw = 0`, K (0 degC).
pub const TEMPERATURE_ZERO_K: f64 = 273.15;

/// The sensors section of the plant config: ranges and noise.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SensorConfig {
    /// Position at 0 counts, m.
    pub position_min_m: f64,
    /// Position at full scale (65535 counts), m.
    pub position_max_m: f64,
    /// Pressure at 0 counts, Pa absolute (all three pressure channels).
    pub pressure_min_pa: f64,
    /// Pressure at full scale, Pa absolute.
    pub pressure_max_pa: f64,
    /// Standard deviation of the position noise, m (0 = none).
    pub position_noise_m: f64,
    /// Standard deviation of the pressure noise, Pa (0 = none; each pressure channel).
    pub pressure_noise_pa: f64,
}

impl Default for SensorConfig {
    fn default() -> Self {
        Self {
            position_min_m: 0.0,
            position_max_m: 1.0,
            pressure_min_pa: 0.0,
            pressure_max_pa: 10.0e5,
            position_noise_m: 0.0,
            pressure_noise_pa: 0.0,
        }
    }
}

/// Quantizes `value` over `min..max` to 16-bit counts (saturating).
#[inline]
pub(super) fn to_counts(value: f64, min: f64, max: f64) -> u16 {
    let scaled = (value - min) / (max - min) * f64::from(FULL_SCALE_COUNTS);
    if scaled.is_nan() {
        0
    } else {
        // `as` saturates; round half away from zero first
        scaled.round().clamp(0.0, f64::from(FULL_SCALE_COUNTS)) as u16
    }
}

/// The SI value of `counts` over `min..max`.
#[inline]
fn from_counts(counts: u16, min: f64, max: f64) -> f64 {
    min + f64::from(counts) / f64::from(FULL_SCALE_COUNTS) * (max - min)
}

impl SensorConfig {
    /// Every problem found, each naming its key relative to this section.
    pub fn problems(&self) -> Vec<InvalidParam> {
        let mut out = Vec::new();
        for (name, value) in [
            ("position_min_m", self.position_min_m),
            ("position_max_m", self.position_max_m),
            ("pressure_min_pa", self.pressure_min_pa),
            ("pressure_max_pa", self.pressure_max_pa),
        ] {
            if !value.is_finite() {
                out.push(InvalidParam::new(
                    name,
                    format!("must be finite, got {value}"),
                ));
            }
        }
        if self.position_max_m <= self.position_min_m {
            out.push(InvalidParam::new(
                "position_max_m",
                format!(
                    "must exceed position_min_m ({} m), got {} m",
                    self.position_min_m, self.position_max_m
                ),
            ));
        }
        if self.pressure_max_pa <= self.pressure_min_pa {
            out.push(InvalidParam::new(
                "pressure_max_pa",
                format!(
                    "must exceed pressure_min_pa ({} Pa), got {} Pa",
                    self.pressure_min_pa, self.pressure_max_pa
                ),
            ));
        }
        for (name, value) in [
            ("position_noise_m", self.position_noise_m),
            ("pressure_noise_pa", self.pressure_noise_pa),
        ] {
            if !(value.is_finite() && value >= 0.0) {
                out.push(InvalidParam::new(
                    name,
                    format!("must be finite and >= 0, got {value}"),
                ));
            }
        }
        out
    }

    /// Position in counts (noise-free), for a position in m.
    pub fn position_to_counts(&self, position_m: f64) -> u16 {
        to_counts(position_m, self.position_min_m, self.position_max_m)
    }

    /// Position in m for a reading in counts.
    pub fn position_from_counts(&self, counts: u16) -> f64 {
        from_counts(counts, self.position_min_m, self.position_max_m)
    }

    /// Pressure in counts (noise-free), for a pressure in Pa absolute.
    pub fn pressure_to_counts(&self, pressure_pa: f64) -> u16 {
        to_counts(pressure_pa, self.pressure_min_pa, self.pressure_max_pa)
    }

    /// Pressure in Pa absolute for a reading in counts.
    pub fn pressure_from_counts(&self, counts: u16) -> f64 {
        from_counts(counts, self.pressure_min_pa, self.pressure_max_pa)
    }

    /// Position resolution (one count), m.
    pub fn position_resolution_m(&self) -> f64 {
        (self.position_max_m - self.position_min_m) / f64::from(FULL_SCALE_COUNTS)
    }

    /// Pressure resolution (one count), Pa.
    pub fn pressure_resolution_pa(&self) -> f64 {
        (self.pressure_max_pa - self.pressure_min_pa) / f64::from(FULL_SCALE_COUNTS)
    }

    /// All channels of a reading in SI units.
    pub fn counts_to_si(&self, counts: &SensorCounts) -> SensorReadings {
        SensorReadings {
            position_m: self.position_from_counts(counts.position),
            p1_pa: self.pressure_from_counts(counts.p1),
            p2_pa: self.pressure_from_counts(counts.p2),
            supply_pa: self.pressure_from_counts(counts.supply),
            temperature_k: temperature_raw_to_k(counts.temperature_raw),
        }
    }
}

/// Temperature in K from its raw count (0.01 degC per count).
pub fn temperature_raw_to_k(raw: i16) -> f64 {
    TEMPERATURE_ZERO_K + f64::from(raw) * TEMPERATURE_KELVIN_PER_COUNT
}

/// Raw temperature count for a temperature in K (saturating to the i16 range).
pub fn temperature_k_to_raw(temperature_k: f64) -> i16 {
    let scaled = ((temperature_k - TEMPERATURE_ZERO_K) / TEMPERATURE_KELVIN_PER_COUNT).round();
    if scaled.is_nan() {
        0
    } else {
        scaled.clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
    }
}

/// One sample of all channels as the DAQ sends them.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
pub struct SensorCounts {
    /// Piston position, counts over `position_min_m..position_max_m`.
    pub position: u16,
    /// Chamber 1 pressure, counts over `pressure_min_pa..pressure_max_pa`.
    pub p1: u16,
    /// Chamber 2 pressure, counts.
    pub p2: u16,
    /// Supply pressure, counts.
    pub supply: u16,
    /// Air temperature, 0.01 degC per count.
    pub temperature_raw: i16,
}

/// A sample converted back to SI units.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct SensorReadings {
    /// Position, m.
    pub position_m: f64,
    /// Chamber 1 pressure, Pa absolute.
    pub p1_pa: f64,
    /// Chamber 2 pressure, Pa absolute.
    pub p2_pa: f64,
    /// Supply pressure, Pa absolute.
    pub supply_pa: f64,
    /// Air temperature, K.
    pub temperature_k: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn quantization_round_trips_within_half_a_count_and_saturates() {
        let cfg = SensorConfig::default();
        for i in 0..=1000 {
            let y = i as f64 / 1000.0;
            let back = cfg.position_from_counts(cfg.position_to_counts(y));
            assert!((back - y).abs() <= 0.5 * cfg.position_resolution_m() + 1e-15);
            let p = 1e6 * i as f64 / 1000.0;
            let back = cfg.pressure_from_counts(cfg.pressure_to_counts(p));
            assert!((back - p).abs() <= 0.5 * cfg.pressure_resolution_pa() + 1e-9);
        }
        assert_eq!(cfg.position_to_counts(-0.1), 0);
        assert_eq!(cfg.position_to_counts(1.2), 65535);
        assert_eq!(cfg.pressure_to_counts(f64::NAN), 0);
        assert_eq!(cfg.position_to_counts(1.0), 65535);
        assert_eq!(temperature_raw_to_k(temperature_k_to_raw(293.15)), 293.15);
        assert_eq!(temperature_k_to_raw(293.15), 2000);
    }

    #[test]
    fn bad_ranges_are_named() {
        let bad = SensorConfig {
            pressure_max_pa: -1.0,
            ..Default::default()
        };
        assert_eq!(bad.problems()[0].field, "pressure_max_pa");
        let bad = SensorConfig {
            position_noise_m: -1.0,
            ..Default::default()
        };
        assert_eq!(bad.problems()[0].field, "position_noise_m");
    }
}
