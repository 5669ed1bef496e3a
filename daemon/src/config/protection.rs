//! The physical range of every protection limit (docs/design.md#safety-state-machine): a
//! value outside it would switch the protection off in effect (a sample-loss tolerance longer
//! than the DAQ's own deadline, a following-error limit beyond the stroke, a minimum pressure
//! of 0 Pa, ...) and is refused, naming the key. A site that really needs a protection off lists it in
//! `limits.allow_disabled` ([`Protections`]): the protection is then off, its limit unchecked,
//! and the daemon says so at warn on every start ([`DaemonConfig::disabled_protections`]).

use pneumatics::model::InvalidParam;
use serde::{Deserialize, Serialize};

use super::DaemonConfig;

/// Atmosphere, Pa absolute (docs/model.md#reference-plant).
pub const ATMOSPHERE_PA: f64 = 1.013e5;
/// Ceiling of the sample-loss tolerance, s: `loop.max_missed_samples` x period at most this
/// (and at most the DAQ's RPDO deadline). 0.25 s: the longest blackout a shared VM needs held
/// (`scripts/soak --tolerate-stalls`, docs/reliability.md); at the default 2 m/s limit the axis
/// then runs on the held command for at most 0.5 m.
pub const MAX_SAMPLE_LOSS_S: f64 = 0.25;
/// Ceiling of the overrun tolerance, s: `loop.max_consecutive_overruns` x period at most this.
pub const MAX_OVERRUN_TOLERANCE_S: f64 = 1.0;
/// Ceiling of `limits.following_error_grace_s`, s.
pub const MAX_GRACE_S: f64 = 10.0;
/// Lowest accepted `limits.min_pressure_pa`: a broken sensor or wire reads about 0 Pa.
pub const MIN_PRESSURE_FLOOR_PA: f64 = 1e4;
/// Highest accepted `limits.max_pressure_pa`: 10 bar gauge, the rating of standard
/// pneumatic cylinders and valves.
pub const MAX_PRESSURE_CEILING_PA: f64 = 1.1e6;
/// Ceiling of `limits.max_speed_mps`, m/s.
pub const MAX_SPEED_CEILING_MPS: f64 = 10.0;
/// Ceiling of `limits.max_acceleration_mps2`, m/s^2.
pub const MAX_ACCELERATION_CEILING_MPS2: f64 = 1000.0;
/// Ceiling of `limits.gain_ramp_s`, s.
pub const MAX_GAIN_RAMP_S: f64 = 10.0;

/// A protection that `limits.allow_disabled` can switch off.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Protection {
    /// `following_error` (`limits.max_following_error_m`, `limits.following_error_grace_s`).
    FollowingError,
    /// The low end of the pressure window (`limits.min_pressure_pa`).
    MinPressure,
    /// `overruns` (`loop.max_consecutive_overruns`).
    Overruns,
}

impl Protection {
    /// Every protection, in bit order.
    pub const ALL: [Self; 3] = [Self::FollowingError, Self::MinPressure, Self::Overruns];

    /// Its name in `limits.allow_disabled`.
    pub fn name(self) -> &'static str {
        match self {
            Self::FollowingError => "following_error",
            Self::MinPressure => "min_pressure",
            Self::Overruns => "overruns",
        }
    }
}

/// The protections a site switched off (`limits.allow_disabled`, a list of names; default
/// empty). `Copy`: a bit set.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub struct Protections(u8);

impl Protections {
    /// Whether `protection` is switched off.
    pub fn disabled(self, protection: Protection) -> bool {
        self.0 & 1 << protection as u8 != 0
    }

    /// This set with `protection` switched off.
    pub fn with(self, protection: Protection) -> Self {
        Self(self.0 | 1 << protection as u8)
    }

    /// The names of the protections switched off.
    pub fn names(self) -> Vec<&'static str> {
        Protection::ALL
            .into_iter()
            .filter(|p| self.disabled(*p))
            .map(Protection::name)
            .collect()
    }
}

impl Serialize for Protections {
    fn serialize<S: serde::Serializer>(&self, serializer: S) -> Result<S::Ok, S::Error> {
        self.names().serialize(serializer)
    }
}

impl<'de> Deserialize<'de> for Protections {
    fn deserialize<D: serde::Deserializer<'de>>(deserializer: D) -> Result<Self, D::Error> {
        let names = Vec::<String>::deserialize(deserializer)?;
        let mut set = Self::default();
        for name in names {
            let protection = Protection::ALL
                .into_iter()
                .find(|p| p.name() == name)
                .ok_or_else(|| {
                    serde::de::Error::custom(format!(
                        "unknown protection {name:?} in limits.allow_disabled; known: \
                         following_error, min_pressure, overruns"
                    ))
                })?;
            set = set.with(protection);
        }
        Ok(set)
    }
}

fn invalid(key: &str, reason: String) -> InvalidParam {
    InvalidParam::new(key, reason)
}

impl DaemonConfig {
    /// The protections switched off by `limits.allow_disabled`, one warning line each (the
    /// daemon logs them at warn on every start; `check-config` prints them).
    pub fn disabled_protections(&self) -> Vec<String> {
        self.limits
            .allow_disabled
            .names()
            .into_iter()
            .map(|name| {
                format!(
                    "PROTECTION DISABLED: {name} (limits.allow_disabled): this fault is never \
                     raised; the valve is NOT made safe on it"
                )
            })
            .collect()
    }

    /// The physical ranges of the protection limits; every problem names its dotted key.
    pub(super) fn protection_problems(&self) -> Vec<InvalidParam> {
        let mut problems = Vec::new();
        let off = self.limits.allow_disabled;
        let period_s = self.loop_.period_s();
        let deadline = self.bus.daq_rpdo_deadline_periods;
        if !(1..=1000).contains(&deadline) {
            problems.push(invalid(
                "bus.daq_rpdo_deadline_periods",
                format!("must be in 1..=1000 (and match the DAQ's), got {deadline}"),
            ));
        }
        let missed = self.loop_.max_missed_samples;
        let ceiling = ((MAX_SAMPLE_LOSS_S / period_s).floor() as u32).min(deadline);
        if missed > ceiling {
            problems.push(invalid(
                "loop.max_missed_samples",
                format!(
                    "must be at most {ceiling} (x period at most the DAQ's RPDO deadline \
                     bus.daq_rpdo_deadline_periods = {deadline} and at most \
                     {MAX_SAMPLE_LOSS_S} s), got {missed}"
                ),
            ));
        }
        let overruns = self.loop_.max_consecutive_overruns;
        let ceiling = (MAX_OVERRUN_TOLERANCE_S / period_s).floor() as u32;
        if !off.disabled(Protection::Overruns) && overruns > ceiling {
            problems.push(invalid(
                "loop.max_consecutive_overruns",
                format!(
                    "must be at most {ceiling} (x period at most {MAX_OVERRUN_TOLERANCE_S} s; \
                     limits.allow_disabled = [\"overruns\"] switches the protection off), got \
                     {overruns}"
                ),
            ));
        }
        let l = &self.limits;
        let stroke = self.cylinder.stroke_m;
        if !off.disabled(Protection::FollowingError) {
            // <= 0 and non-finite values are refused by LimitsConfig::validate already
            if l.max_following_error_m > stroke {
                problems.push(invalid(
                    "limits.max_following_error_m",
                    format!(
                        "must be in (0, {stroke}] (the stroke), got {}",
                        l.max_following_error_m
                    ),
                ));
            }
            if l.following_error_grace_s > MAX_GRACE_S {
                problems.push(invalid(
                    "limits.following_error_grace_s",
                    format!(
                        "must be in [0, {MAX_GRACE_S}] s, got {}",
                        l.following_error_grace_s
                    ),
                ));
            }
        }
        if !off.disabled(Protection::MinPressure)
            && l.min_pressure_pa >= 0.0
            && !(MIN_PRESSURE_FLOOR_PA..=ATMOSPHERE_PA).contains(&l.min_pressure_pa)
        {
            problems.push(invalid(
                "limits.min_pressure_pa",
                format!(
                    "must be in [{MIN_PRESSURE_FLOOR_PA}, {ATMOSPHERE_PA}] Pa absolute (a broken \
                     sensor reads about 0 Pa), got {}",
                    l.min_pressure_pa
                ),
            ));
        }
        if l.max_pressure_pa > MAX_PRESSURE_CEILING_PA {
            problems.push(invalid(
                "limits.max_pressure_pa",
                format!(
                    "must be at most {MAX_PRESSURE_CEILING_PA} Pa absolute, got {}",
                    l.max_pressure_pa
                ),
            ));
        }
        if l.position_min_m < -0.05 * stroke {
            problems.push(invalid(
                "limits.position_min_m",
                format!(
                    "must be at least -0.05 x stroke = {} m, got {}",
                    -0.05 * stroke,
                    l.position_min_m
                ),
            ));
        }
        if l.position_max_m > 1.05 * stroke {
            problems.push(invalid(
                "limits.position_max_m",
                format!(
                    "must be at most 1.05 x stroke = {} m, got {}",
                    1.05 * stroke,
                    l.position_max_m
                ),
            ));
        }
        for (key, value, ceiling) in [
            (
                "limits.max_speed_mps",
                l.max_speed_mps,
                MAX_SPEED_CEILING_MPS,
            ),
            (
                "limits.max_acceleration_mps2",
                l.max_acceleration_mps2,
                MAX_ACCELERATION_CEILING_MPS2,
            ),
        ] {
            if !(value > 0.0 && value <= ceiling) {
                problems.push(invalid(
                    key,
                    format!("must be in (0, {ceiling}], got {value}"),
                ));
            }
        }
        if !(0.0..=MAX_GAIN_RAMP_S).contains(&l.gain_ramp_s) {
            problems.push(invalid(
                "limits.gain_ramp_s",
                format!("must be in [0, {MAX_GAIN_RAMP_S}] s, got {}", l.gain_ramp_s),
            ));
        }
        problems.extend(self.gain_range_problems());
        problems
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Sets a value at its limit (`false`) or one step past it (`true`).
    type Edit = dyn Fn(&mut DaemonConfig, bool);

    /// The keys `protection_problems` names for the default config with `edit` applied.
    fn refused(edit: impl FnOnce(&mut DaemonConfig)) -> Vec<String> {
        let mut config = DaemonConfig::default();
        edit(&mut config);
        config
            .protection_problems()
            .into_iter()
            .map(|problem| problem.field)
            .collect()
    }

    /// The position window's bounds scale with the stroke (a 0.5 m cylinder: -25 mm and
    /// 525 mm), not only at the default 1 m where x and / agree.
    #[test]
    fn the_position_bounds_scale_with_the_stroke() {
        let with = |min: f64, max: f64| {
            refused(|c| {
                c.cylinder.stroke_m = 0.5;
                c.limits.position_min_m = min;
                c.limits.position_max_m = max;
            })
        };
        assert!(with(-0.025, 0.525).is_empty(), "{:?}", with(-0.025, 0.525));
        assert!(with(-0.03, 0.5).contains(&"limits.position_min_m".to_string()));
        assert!(with(0.0, 0.53).contains(&"limits.position_max_m".to_string()));
    }

    /// A protection named twice stays off (a set, not a toggle), and the names serialize
    /// back: the config a replay log carries (its TOML) keeps what was switched off.
    #[test]
    fn switched_off_protections_are_a_set_and_round_trip_through_toml() {
        let twice = Protections::default()
            .with(Protection::MinPressure)
            .with(Protection::MinPressure);
        assert!(twice.disabled(Protection::MinPressure));
        assert_eq!(twice.names(), vec!["min_pressure"]);
        let mut config = DaemonConfig::default();
        config.limits.allow_disabled = Protections::default()
            .with(Protection::Overruns)
            .with(Protection::MinPressure);
        let text = toml::to_string(&config).unwrap();
        assert!(
            text.contains(r#"allow_disabled = ["min_pressure", "overruns"]"#),
            "{text}"
        );
        let back: DaemonConfig = toml::from_str(&text).unwrap();
        assert_eq!(back.limits.allow_disabled, config.limits.allow_disabled);
        let listed: DaemonConfig =
            toml::from_str("[limits]\nallow_disabled = [\"min_pressure\", \"min_pressure\"]\n")
                .unwrap();
        assert!(listed
            .limits
            .allow_disabled
            .disabled(Protection::MinPressure));
    }

    /// Every bound holds at its limit and refuses one step past it, naming its key; a
    /// protection switched off on purpose lifts its own bound and no other.
    #[test]
    fn each_bound_holds_at_its_limit_and_refuses_past_it() {
        assert!(refused(|_| {}).is_empty());
        let stroke = DaemonConfig::default().cylinder.stroke_m;
        let cases: Vec<(&str, Box<Edit>)> = vec![
            (
                "loop.max_missed_samples",
                // the DAQ's deadline of 3 periods (default) bounds it ...
                Box::new(|c, past| c.loop_.max_missed_samples = if past { 4 } else { 3 }),
            ),
            (
                "loop.max_missed_samples",
                // ... and 0.25 s does, whatever the deadline
                Box::new(|c, past| {
                    c.bus.daq_rpdo_deadline_periods = 1000;
                    c.loop_.max_missed_samples = if past { 251 } else { 250 };
                }),
            ),
            (
                "bus.daq_rpdo_deadline_periods",
                Box::new(|c, past| {
                    c.bus.daq_rpdo_deadline_periods = if past { 1001 } else { 1000 }
                }),
            ),
            (
                "bus.daq_rpdo_deadline_periods",
                Box::new(|c, past| {
                    c.loop_.max_missed_samples = 0;
                    c.bus.daq_rpdo_deadline_periods = if past { 0 } else { 1 };
                }),
            ),
            (
                "loop.max_consecutive_overruns",
                Box::new(|c, past| {
                    c.loop_.max_consecutive_overruns = if past { 1001 } else { 1000 }
                }),
            ),
            (
                "limits.max_following_error_m",
                Box::new(move |c, past| {
                    c.limits.max_following_error_m = if past { stroke + 0.01 } else { stroke }
                }),
            ),
            (
                "limits.following_error_grace_s",
                Box::new(|c, past| {
                    c.limits.following_error_grace_s = if past { 10.01 } else { 10.0 }
                }),
            ),
            (
                "limits.min_pressure_pa",
                Box::new(|c, past| c.limits.min_pressure_pa = if past { 9_999.0 } else { 1e4 }),
            ),
            (
                "limits.min_pressure_pa",
                Box::new(|c, past| {
                    c.limits.min_pressure_pa = if past {
                        ATMOSPHERE_PA + 1.0
                    } else {
                        ATMOSPHERE_PA
                    }
                }),
            ),
            (
                "limits.max_pressure_pa",
                Box::new(|c, past| {
                    c.limits.max_pressure_pa = if past { 1.1e6 + 1.0 } else { 1.1e6 }
                }),
            ),
            (
                "limits.position_min_m",
                Box::new(move |c, past| {
                    c.limits.position_min_m = -0.05 * stroke - if past { 1e-3 } else { 0.0 }
                }),
            ),
            (
                "limits.position_max_m",
                Box::new(move |c, past| {
                    c.limits.position_max_m = 1.05 * stroke + if past { 1e-3 } else { 0.0 }
                }),
            ),
            (
                "limits.max_speed_mps",
                Box::new(|c, past| c.limits.max_speed_mps = if past { 10.01 } else { 10.0 }),
            ),
            (
                "limits.max_speed_mps",
                Box::new(|c, past| c.limits.max_speed_mps = if past { 0.0 } else { 1e-3 }),
            ),
            (
                "limits.max_acceleration_mps2",
                Box::new(|c, past| {
                    c.limits.max_acceleration_mps2 = if past { 1000.1 } else { 1000.0 }
                }),
            ),
            (
                "limits.gain_ramp_s",
                Box::new(|c, past| c.limits.gain_ramp_s = if past { 10.01 } else { 10.0 }),
            ),
            (
                "limits.gain_ramp_s",
                Box::new(|c, past| c.limits.gain_ramp_s = if past { -0.01 } else { 0.0 }),
            ),
        ];
        for (key, edit) in &cases {
            assert_eq!(
                refused(|c| edit(c, false)),
                Vec::<String>::new(),
                "{key} at its limit"
            );
            assert_eq!(
                refused(|c| edit(c, true)),
                vec![key.to_string()],
                "{key} past it"
            );
        }
        // switched off on purpose: that bound is lifted, the others stay
        let off = |protection| Protections::default().with(protection);
        assert!(refused(|c| {
            c.limits.allow_disabled = off(Protection::Overruns);
            c.loop_.max_consecutive_overruns = u32::MAX;
        })
        .is_empty());
        assert!(refused(|c| {
            c.limits.allow_disabled = off(Protection::FollowingError);
            c.limits.max_following_error_m = 1e9;
            c.limits.following_error_grace_s = 1e9;
        })
        .is_empty());
        assert!(refused(|c| {
            c.limits.allow_disabled = off(Protection::MinPressure);
            c.limits.min_pressure_pa = 0.0;
        })
        .is_empty());
        assert_eq!(
            refused(|c| {
                c.limits.allow_disabled = off(Protection::Overruns);
                c.limits.min_pressure_pa = 0.0;
            }),
            vec!["limits.min_pressure_pa".to_owned()]
        );
    }
}
