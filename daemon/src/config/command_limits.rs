//! The limits commands are checked against: `[limits.gains]` ([`GainRangesConfig`], the range
//! of each run-time gain) and [`DaemonConfig::command_limits`], shm-schema's
//! [`CommandLimits`] from `[limits]` and `[cylinder]`.

use pneumatics::model::InvalidParam;
use serde::{Deserialize, Serialize};
use shm_schema::{CommandLimits, GainKey, GainRanges};

use super::DaemonConfig;

/// `[limits.gains]`: [min, max] of each gain that can be set at run time. Defaults: the
/// paper's Table 2 gains divided and multiplied by 10 (`shm_schema::GainRanges::default`;
/// docs/model.md#gains-and-their-units): kp [4, 400] 1/s, kd [10, 1000] N s/m, lambda
/// [5, 500] 1/s, k [2e7, 2e9] Pa/s, phi [2e5, 2e7] Pa. Each must be 0 < min <= max (the
/// laws need positive gains) and hold the configured `[controller]` gain.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct GainRangesConfig {
    /// K_p of eq. (14), 1/s.
    pub kp: [f64; 2],
    /// K_D of eq. (12), N s/m.
    pub kd: [f64; 2],
    /// lambda of eq. (13), 1/s.
    pub lambda: [f64; 2],
    /// k of eq. (15), Pa/s.
    pub k: [f64; 2],
    /// Phi of eqs. (15)-(16), Pa.
    pub phi: [f64; 2],
}

impl Default for GainRangesConfig {
    fn default() -> Self {
        let [kp, kd, lambda, k, phi] = GainRanges::default().ranges;
        Self {
            kp,
            kd,
            lambda,
            k,
            phi,
        }
    }
}

impl GainRangesConfig {
    /// shm-schema's form.
    pub fn ranges(&self) -> GainRanges {
        GainRanges {
            ranges: [self.kp, self.kd, self.lambda, self.k, self.phi],
        }
    }
}

impl DaemonConfig {
    /// What commands are checked against: the stroke and the position window, the speed and
    /// acceleration limits and the gains' ranges.
    pub fn command_limits(&self) -> CommandLimits {
        CommandLimits {
            stroke_m: self.cylinder.stroke_m,
            position_min_m: self.limits.position_min_m,
            position_max_m: self.limits.position_max_m,
            max_speed_mps: self.limits.max_speed_mps,
            max_acceleration_mps2: self.limits.max_acceleration_mps2,
            gains: self.limits.gains.ranges(),
            ..CommandLimits::default()
        }
    }

    /// Each range 0 < min <= max, finite, holding the configured gain.
    pub(super) fn gain_range_problems(&self) -> Vec<InvalidParam> {
        let ranges = self.limits.gains.ranges();
        let c = &self.controller;
        let configured = [
            c.k_p_per_s,
            c.k_d_n_s_per_m,
            c.lambda_per_s,
            c.vs_gain_pa_per_s,
            c.vs_boundary_layer_pa,
        ];
        let mut problems = Vec::new();
        for key in GainKey::ALL {
            let [min, max] = ranges.range(key);
            let name = GainRanges::config_key(key);
            if !(min.is_finite() && max.is_finite() && min > 0.0 && min <= max) {
                problems.push(InvalidParam::new(
                    name,
                    format!("must be [min, max] with 0 < min <= max, finite, got [{min}, {max}]"),
                ));
                continue;
            }
            let gain = configured[key as usize - 1];
            if !(min..=max).contains(&gain) {
                problems.push(InvalidParam::new(
                    name,
                    format!(
                        "must hold the configured [controller] gain {gain}, got [{min}, {max}]"
                    ),
                ));
            }
        }
        problems
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every `[limits]` and `[cylinder]` value commands are checked against reaches them (a
    /// site's own stroke, window, speed, acceleration and gain ranges, not the defaults).
    #[test]
    fn command_limits_carry_the_sites_values() {
        let mut config = DaemonConfig::default();
        config.cylinder.stroke_m = 0.5;
        config.limits.position_min_m = 0.02;
        config.limits.position_max_m = 0.45;
        config.limits.max_speed_mps = 1.25;
        config.limits.max_acceleration_mps2 = 40.0;
        config.limits.gains.kp = [10.0, 100.0];
        let limits = config.command_limits();
        assert_eq!(limits.stroke_m, 0.5);
        assert_eq!((limits.position_min_m, limits.position_max_m), (0.02, 0.45));
        assert_eq!(limits.max_speed_mps, 1.25);
        assert_eq!(limits.max_acceleration_mps2, 40.0);
        assert_eq!(limits.gains.range(GainKey::Kp), [10.0, 100.0]);
    }

    /// A gain range must be a positive, ordered pair holding the configured gain; each problem
    /// names its key.
    #[test]
    fn gain_ranges_must_be_ordered_positive_and_hold_the_configured_gain() {
        let problems = |edit: &dyn Fn(&mut DaemonConfig)| {
            let mut config = DaemonConfig::default();
            edit(&mut config);
            config
                .gain_range_problems()
                .into_iter()
                .map(|p| p.field)
                .collect::<Vec<_>>()
        };
        assert!(problems(&|_| {}).is_empty());
        let kp = GainRanges::config_key(GainKey::Kp).to_owned();
        let gain = DaemonConfig::default().controller.k_p_per_s;
        for bad in [
            [0.0, 100.0],
            [50.0, 10.0],
            [f64::NAN, 100.0],
            [gain * 2.0, gain * 3.0],
            [gain / 3.0, gain / 2.0],
        ] {
            assert_eq!(
                problems(&|c| c.limits.gains.kp = bad),
                std::slice::from_ref(&kp),
                "{bad:?}"
            );
        }
        assert!(problems(&|c| c.limits.gains.kp = [gain, gain]).is_empty());
    }
}
