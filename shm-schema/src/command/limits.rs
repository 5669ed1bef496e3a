//! The limits a command is checked against ([`CommandLimits`], from the daemon's `[limits]`
//! and `[cylinder]`), the gains' ranges ([`GainRanges`]) and a crossed limit ([`Violation`]:
//! which quantity, its value, the config key and the bound, for the operator's answer).

use serde::{Deserialize, Serialize};

use super::GainKey;

/// `value <= bound`, false when either is NaN (a NaN crosses every limit).
fn at_most(value: f64, bound: f64) -> bool {
    value <= bound
}

/// The limits the value rules need, from the daemon's configuration.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct CommandLimits {
    /// Cylinder stroke L [m].
    pub stroke_m: f64,
    /// Distance a trajectory must keep from both end stops [m].
    pub margin_m: f64,
    /// Largest accepted sine frequency [rad/s].
    pub max_omega_rad_s: f64,
    /// Shortest accepted move duration [s].
    pub min_move_time_s: f64,
    /// `limits.position_min_m`: lowest position the daemon accepts [m].
    pub position_min_m: f64,
    /// `limits.position_max_m`: highest position the daemon accepts [m].
    pub position_max_m: f64,
    /// `limits.max_speed_mps`: largest reference speed |y_d'| [m/s].
    pub max_speed_mps: f64,
    /// `limits.max_acceleration_mps2`: largest reference acceleration |y_d''| [m/s^2].
    pub max_acceleration_mps2: f64,
    /// `[limits.gains]`: the range of each run-time gain.
    pub gains: GainRanges,
}

impl Default for CommandLimits {
    /// The paper's 1 m stroke, 10 mm margin, omega up to 50 rad/s, moves of at least 0.05 s,
    /// and the daemon's default `[limits]` (docs/design.md#commands-and-states).
    fn default() -> Self {
        Self {
            stroke_m: 1.0,
            margin_m: 0.01,
            max_omega_rad_s: 50.0,
            min_move_time_s: 0.05,
            position_min_m: -0.01,
            position_max_m: 1.01,
            max_speed_mps: 2.0,
            max_acceleration_mps2: 100.0,
            gains: GainRanges::default(),
        }
    }
}

impl CommandLimits {
    /// The window every reference position must stay in, [low, high] m: the stroke less the
    /// margin at both ends, intersected with [`position_min_m`, `position_max_m`].
    pub fn window(&self) -> (f64, f64) {
        (
            self.margin_m.max(self.position_min_m),
            (self.stroke_m - self.margin_m).min(self.position_max_m),
        )
    }

    /// Checks a reference's peaks: positions in `[min_m, max_m]` inside the window (or no
    /// further outside it than `start_m`, a reference that starts outside and moves in), peak
    /// |speed| and |acceleration| within the limits.
    pub fn check_peaks(
        &self,
        start_m: f64,
        min_m: f64,
        max_m: f64,
        peak_speed_mps: f64,
        peak_acceleration_mps2: f64,
    ) -> Result<(), Violation> {
        self.check_speed_and_acceleration(peak_speed_mps, peak_acceleration_mps2)?;
        let (low, high) = self.window();
        if !at_most(low.min(start_m), min_m) {
            return Err(Violation::below(
                "reference position",
                min_m,
                "m",
                "the window's low end (limits.position_min_m, cylinder margin)",
                low,
            ));
        }
        if !at_most(max_m, high.max(start_m)) {
            return Err(Violation::above(
                "reference position",
                max_m,
                "m",
                "the window's high end (limits.position_max_m, cylinder stroke less margin)",
                high,
            ));
        }
        Ok(())
    }

    /// Checks a reference's peak |speed| and |acceleration| against the limits.
    pub fn check_speed_and_acceleration(
        &self,
        peak_speed_mps: f64,
        peak_acceleration_mps2: f64,
    ) -> Result<(), Violation> {
        if !at_most(peak_speed_mps, self.max_speed_mps) {
            return Err(Violation::above(
                "peak speed",
                peak_speed_mps,
                "m/s",
                "limits.max_speed_mps",
                self.max_speed_mps,
            ));
        }
        if !at_most(peak_acceleration_mps2, self.max_acceleration_mps2) {
            return Err(Violation::above(
                "peak acceleration",
                peak_acceleration_mps2,
                "m/s^2",
                "limits.max_acceleration_mps2",
                self.max_acceleration_mps2,
            ));
        }
        Ok(())
    }
}

/// The range [min, max] of each gain that can be set at run time (`[limits.gains]`).
///
/// Defaults: the paper's Table 2 gains (docs/model.md#gains-and-their-units) divided and
/// multiplied by 10, `[table / 10, table * 10]`: a decade either way covers any sane retune and
/// keeps every gain positive, as the laws (12)-(16) require.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct GainRanges {
    /// [min, max] per key, indexed by `GainKey as usize - 1`.
    pub ranges: [[f64; 2]; 5],
}

/// The factor around Table 2 of the default ranges.
pub const GAIN_RANGE_FACTOR: f64 = 10.0;

/// The paper's Table 2 gains in SI, in [`GainKey`] code order: K_p 40 1/s, K_D 100 N s/m,
/// lambda 50 1/s, k 2e8 Pa/s, Phi 2e6 Pa.
pub const TABLE_2_GAINS: [f64; 5] = [40.0, 100.0, 50.0, 2e8, 2e6];

impl Default for GainRanges {
    fn default() -> Self {
        Self {
            ranges: TABLE_2_GAINS.map(|g| [g / GAIN_RANGE_FACTOR, g * GAIN_RANGE_FACTOR]),
        }
    }
}

impl GainRanges {
    /// The config key of `key`'s range, e.g. `limits.gains.kp`.
    pub fn config_key(key: GainKey) -> &'static str {
        match key {
            GainKey::Kp => "limits.gains.kp",
            GainKey::Kd => "limits.gains.kd",
            GainKey::Lambda => "limits.gains.lambda",
            GainKey::K => "limits.gains.k",
            GainKey::Phi => "limits.gains.phi",
        }
    }

    /// [min, max] of `key`.
    pub fn range(&self, key: GainKey) -> [f64; 2] {
        self.ranges[key as usize - 1]
    }

    /// Checks `value` of `key` against its range.
    pub fn check(&self, key: GainKey, value: f64) -> Result<(), Violation> {
        let [min, max] = self.range(key);
        if value < min {
            return Err(Violation::below(
                key.name(),
                value,
                "",
                Self::config_key(key),
                min,
            ));
        }
        if !at_most(value, max) {
            return Err(Violation::above(
                key.name(),
                value,
                "",
                Self::config_key(key),
                max,
            ));
        }
        Ok(())
    }
}

/// A limit a command would cross: what, its value, the config key of the limit and its bound.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Violation {
    /// What crosses the limit, e.g. `peak speed`, `kp`.
    pub quantity: &'static str,
    /// Its value.
    pub value: f64,
    /// Unit of value and bound (may be empty).
    pub unit: &'static str,
    /// The limit's config key, e.g. `limits.max_speed_mps`.
    pub key: &'static str,
    /// The bound.
    pub bound: f64,
    /// Above the bound (true) or below it.
    pub above: bool,
}

impl Violation {
    /// `quantity` = `value` above `key` = `bound`.
    pub fn above(
        quantity: &'static str,
        value: f64,
        unit: &'static str,
        key: &'static str,
        bound: f64,
    ) -> Self {
        Self {
            quantity,
            value,
            unit,
            key,
            bound,
            above: true,
        }
    }

    /// `quantity` = `value` below `key` = `bound`.
    pub fn below(
        quantity: &'static str,
        value: f64,
        unit: &'static str,
        key: &'static str,
        bound: f64,
    ) -> Self {
        Self {
            above: false,
            ..Self::above(quantity, value, unit, key, bound)
        }
    }
}

impl std::fmt::Display for Violation {
    /// E.g. `peak speed 22.5 m/s exceeds limits.max_speed_mps = 2`.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let unit = |value: f64| {
            if self.unit.is_empty() {
                format!("{value}")
            } else {
                format!("{value} {}", self.unit)
            }
        };
        let verb = if self.above { "exceeds" } else { "is below" };
        write!(
            f,
            "{} {} {verb} {} = {}",
            self.quantity,
            unit(self.value),
            self.key,
            unit(self.bound)
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn violations_name_the_limit_and_the_value() {
        let limits = CommandLimits::default();
        let v = limits.check_peaks(0.5, 0.05, 0.95, 22.5, 1.0).unwrap_err();
        assert_eq!(
            v.to_string(),
            "peak speed 22.5 m/s exceeds limits.max_speed_mps = 2 m/s"
        );
        let v = limits.check_peaks(0.5, 0.05, 0.95, 1.0, 500.0).unwrap_err();
        assert_eq!(v.key, "limits.max_acceleration_mps2");
        assert_eq!(limits.check_peaks(0.5, 0.05, 0.95, 1.0, 1.0), Ok(()));
        assert!(
            !limits
                .check_peaks(0.5, 0.0, 0.95, 1.0, 1.0)
                .unwrap_err()
                .above
        );
        // a reference starting outside the window may move in, never further out
        assert_eq!(limits.check_peaks(0.0, 0.0, 0.5, 1.0, 1.0), Ok(()));
        assert!(limits.check_peaks(0.0, -0.001, 0.5, 1.0, 1.0).is_err());
        assert!(limits.check_peaks(0.5, 0.05, 0.95, f64::NAN, 1.0).is_err());
    }

    #[test]
    fn gain_ranges_are_a_decade_around_table_2() {
        let ranges = GainRanges::default();
        assert_eq!(ranges.range(GainKey::Kp), [4.0, 400.0]);
        assert_eq!(ranges.check(GainKey::Kp, 50.0), Ok(()));
        let v = ranges.check(GainKey::Kp, 1e9).unwrap_err();
        assert_eq!(v.to_string(), "kp 1000000000 exceeds limits.gains.kp = 400");
        assert!(!ranges.check(GainKey::Phi, -1.0).unwrap_err().above);
        assert!(ranges.check(GainKey::K, f64::NAN).is_err());
    }
}
