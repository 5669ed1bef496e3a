//! The `[cia401]` table of the serve config: the scalings between the plant's SI values and
//! the raw 16-bit values of the CiA 401 objects (0x6401 analog inputs, 0x6411 analog output).
//! The master must use the same numbers (pneumad's `[bus] profile = "cia401"` defaults are
//! these).
//!
//! | object | raw | SI |
//! |---|---|---|
//! | 0x6401:1 position | `position_raw_min..=position_raw_max` (0..=32767) | 0..=stroke m (`cylinder.stroke_m`) |
//! | 0x6401:2..4 p1, p2, supply | `pressure_raw_min..=pressure_raw_max` (0..=32767) | `pressure_min_pa..=pressure_max_pa` (0..=1e6 Pa absolute) |
//! | 0x6411:1 valve | raw | u = (raw - `valve_centre_raw`) / `valve_half_range_raw`, clamped to [-1, 1] (16384 = 5 V = closed centre; 0..=32767 = 0..=10 V) |

use serde::{Deserialize, Serialize};

/// The `[cia401]` table. Every key is optional (defaults above); unknown keys are errors.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Cia401Config {
    /// Raw value of 0x6401:1 at position 0 m.
    pub position_raw_min: i16,
    /// Raw value of 0x6401:1 at the full stroke.
    pub position_raw_max: i16,
    /// Raw value of the pressure inputs at `pressure_min_pa`.
    pub pressure_raw_min: i16,
    /// Raw value of the pressure inputs at `pressure_max_pa`.
    pub pressure_raw_max: i16,
    /// Pressure at `pressure_raw_min`, Pa absolute.
    pub pressure_min_pa: f64,
    /// Pressure at `pressure_raw_max`, Pa absolute.
    pub pressure_max_pa: f64,
    /// Raw value of 0x6411:1 for a closed valve (u = 0).
    pub valve_centre_raw: i16,
    /// Raw distance from the centre to a fully open valve (|u| = 1).
    pub valve_half_range_raw: i16,
}

impl Default for Cia401Config {
    fn default() -> Self {
        Cia401Config {
            position_raw_min: 0,
            position_raw_max: 32767,
            pressure_raw_min: 0,
            pressure_raw_max: 32767,
            pressure_min_pa: 0.0,
            pressure_max_pa: 1.0e6,
            valve_centre_raw: 16384,
            valve_half_range_raw: 16383,
        }
    }
}

/// One bad value of the `[cia401]` table (dotted key and reason).
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{key}: {reason}")]
pub struct Cia401ConfigProblem {
    /// Dotted key (`cia401.pressure_max_pa`).
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

impl Cia401Config {
    /// Every problem, each naming its dotted key.
    pub fn problems(&self) -> Vec<Cia401ConfigProblem> {
        let mut out = Vec::new();
        let mut bad = |key: &str, reason: String| {
            out.push(Cia401ConfigProblem {
                key: format!("cia401.{key}"),
                reason,
            })
        };
        if self.position_raw_max <= self.position_raw_min {
            bad(
                "position_raw_max",
                format!("must exceed position_raw_min ({})", self.position_raw_min),
            );
        }
        if self.pressure_raw_max <= self.pressure_raw_min {
            bad(
                "pressure_raw_max",
                format!("must exceed pressure_raw_min ({})", self.pressure_raw_min),
            );
        }
        if !(self.pressure_min_pa.is_finite()
            && self.pressure_max_pa.is_finite()
            && self.pressure_max_pa > self.pressure_min_pa)
        {
            bad(
                "pressure_max_pa",
                format!(
                    "must be finite and exceed pressure_min_pa ({} Pa), got {}",
                    self.pressure_min_pa, self.pressure_max_pa
                ),
            );
        }
        if self.valve_half_range_raw <= 0 {
            bad(
                "valve_half_range_raw",
                format!("must be > 0, got {}", self.valve_half_range_raw),
            );
        }
        out
    }

    /// The raw position input for `position_m` over 0..=`stroke_m` (saturating).
    pub fn position_raw(&self, position_m: f64, stroke_m: f64) -> i16 {
        scale(
            position_m,
            0.0,
            stroke_m,
            self.position_raw_min,
            self.position_raw_max,
        )
    }

    /// The raw pressure input for `pressure_pa` (saturating).
    pub fn pressure_raw(&self, pressure_pa: f64) -> i16 {
        scale(
            pressure_pa,
            self.pressure_min_pa,
            self.pressure_max_pa,
            self.pressure_raw_min,
            self.pressure_raw_max,
        )
    }

    /// The position in m of a raw input (the master's conversion).
    pub fn position_m(&self, raw: i16, stroke_m: f64) -> f64 {
        unscale(
            raw,
            0.0,
            stroke_m,
            self.position_raw_min,
            self.position_raw_max,
        )
    }

    /// The pressure in Pa of a raw input (the master's conversion).
    pub fn pressure_pa(&self, raw: i16) -> f64 {
        unscale(
            raw,
            self.pressure_min_pa,
            self.pressure_max_pa,
            self.pressure_raw_min,
            self.pressure_raw_max,
        )
    }

    /// The valve command u in [-1, 1] of the raw output.
    pub fn valve_command(&self, raw: i16) -> f64 {
        let u = (f64::from(raw) - f64::from(self.valve_centre_raw))
            / f64::from(self.valve_half_range_raw.max(1));
        u.clamp(-1.0, 1.0)
    }

    /// The raw output of a valve command u (the master's conversion, saturating).
    pub fn valve_raw(&self, u: f64) -> i16 {
        let raw = f64::from(self.valve_centre_raw) + u * f64::from(self.valve_half_range_raw);
        if raw.is_nan() {
            self.valve_centre_raw
        } else {
            raw.round().clamp(f64::from(i16::MIN), f64::from(i16::MAX)) as i16
        }
    }
}

fn scale(x: f64, x_min: f64, x_max: f64, raw_min: i16, raw_max: i16) -> i16 {
    let fraction = (x - x_min) / (x_max - x_min);
    if fraction.is_nan() {
        return raw_min;
    }
    let raw = f64::from(raw_min) + fraction * (f64::from(raw_max) - f64::from(raw_min));
    raw.round().clamp(f64::from(raw_min), f64::from(raw_max)) as i16
}

fn unscale(raw: i16, x_min: f64, x_max: f64, raw_min: i16, raw_max: i16) -> f64 {
    x_min
        + (f64::from(raw) - f64::from(raw_min)) / (f64::from(raw_max) - f64::from(raw_min))
            * (x_max - x_min)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn default_scalings_are_the_documented_ones() {
        let c = Cia401Config::default();
        assert_eq!(c.position_raw(0.0, 0.5), 0);
        assert_eq!(c.position_raw(0.5, 0.5), 32767);
        assert_eq!(c.position_raw(0.25, 0.5), 16384);
        assert_eq!(c.position_raw(0.7, 0.5), 32767);
        assert_eq!(c.pressure_raw(1.0e6), 32767);
        assert_eq!(c.pressure_raw(-5.0), 0);
        assert!((c.pressure_pa(c.pressure_raw(6.0e5)) - 6.0e5).abs() < 31.0);
        assert_eq!(c.valve_command(16384), 0.0);
        assert_eq!(c.valve_command(32767), 1.0);
        assert_eq!(c.valve_command(1), -1.0);
        assert_eq!(c.valve_command(0), -1.0);
        assert_eq!(c.valve_command(i16::MIN), -1.0);
        assert_eq!(c.valve_raw(0.0), 16384);
        assert!(c.problems().is_empty());
        let bad = Cia401Config {
            valve_half_range_raw: 0,
            pressure_max_pa: -1.0,
            ..c
        };
        assert_eq!(bad.problems().len(), 2);
    }
}
