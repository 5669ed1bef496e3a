//! The sensors as the DAQ sees them: position and the three pressures (chamber 1, chamber 2,
//! supply) as 16-bit counts over configured ranges, with optional Gaussian noise from a seeded
//! generator and faults that can be switched at run time, plus the air temperature.
//!
//! Conversion: `counts = round((x - min) / (max - min) * 65535)`, clamped to 0..=65535 (an
//! out-of-range signal saturates like an ADC). Noise is added before quantization. The default
//! ranges are position 0..1 m (= 0..L of the reference stroke) and pressure 0..10 bar absolute
//! (resolution 15.3 um and 15.3 Pa). Temperature is reported as a signed count of 0.01 degC
//! ([`TEMPERATURE_KELVIN_PER_COUNT`], [`TEMPERATURE_ZERO_K`]).
//!
//! Faults per channel ([`SensorFault`]): `stuck` freezes the reading at the counts it had when
//! the fault was switched on (or at its next reading, if none was taken yet); `offset` adds a
//! constant in SI units before quantization; `dropout` makes the reading 0 counts (a broken
//! wire) with a given probability per sample (1 = signal lost). Noise and dropouts draw from two
//! separate streams of the seed, so switching a dropout on does not change the noise sequence.

use crate::rng::{GaussianSource, Xoshiro256pp};
use crate::PlantState;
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
fn to_counts(value: f64, min: f64, max: f64) -> u16 {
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

/// A sensor channel that can carry a fault.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SensorChannel {
    /// Piston position.
    Position,
    /// Chamber 1 pressure.
    P1,
    /// Chamber 2 pressure.
    P2,
    /// Supply pressure.
    Supply,
}

impl SensorChannel {
    /// All channels, in [`SensorCounts`] order.
    pub const ALL: [SensorChannel; 4] = [Self::Position, Self::P1, Self::P2, Self::Supply];

    /// The channel's name as used in fault specs (`position`, `p1`, `p2`, `supply`).
    pub fn name(self) -> &'static str {
        match self {
            Self::Position => "position",
            Self::P1 => "p1",
            Self::P2 => "p2",
            Self::Supply => "supply",
        }
    }

    fn index(self) -> usize {
        match self {
            Self::Position => 0,
            Self::P1 => 1,
            Self::P2 => 2,
            Self::Supply => 3,
        }
    }
}

/// A fault of one sensor channel.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize, Default)]
pub enum SensorFault {
    /// No fault.
    #[default]
    Healthy,
    /// The reading freezes (see the module docs).
    Stuck,
    /// A constant offset added to the signal, in the channel's SI unit (m or Pa).
    Offset(f64),
    /// The reading is 0 counts with this probability per sample, in [0, 1].
    Dropout(f64),
}

/// A fault spec that could not be parsed or is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("fault spec '{spec}': {reason}")]
pub struct FaultSpecError {
    /// The spec as given.
    pub spec: String,
    /// What is wrong with it.
    pub reason: String,
}

/// Parses a fault spec `CHANNEL:KIND[=VALUE]`: CHANNEL one of `position`, `p1`, `p2`,
/// `supply`; KIND one of `none`, `stuck`, `offset=VALUE` (SI: m or Pa), `dropout[=PROBABILITY]`
/// (default 1). Example: `p1:offset=20000`, `position:stuck`, `p2:dropout=0.1`.
pub fn parse_fault_spec(spec: &str) -> Result<(SensorChannel, SensorFault), FaultSpecError> {
    let fail = |reason: String| FaultSpecError {
        spec: spec.to_string(),
        reason,
    };
    let (channel_name, kind) = spec
        .split_once(':')
        .ok_or_else(|| fail("expected CHANNEL:KIND, e.g. p1:stuck".into()))?;
    let channel = SensorChannel::ALL
        .into_iter()
        .find(|c| c.name() == channel_name.trim())
        .ok_or_else(|| {
            fail(format!(
                "unknown channel '{channel_name}' (expected position, p1, p2 or supply)"
            ))
        })?;
    let (kind_name, value) = match kind.split_once('=') {
        Some((k, v)) => (k.trim(), Some(v.trim())),
        None => (kind.trim(), None),
    };
    let number = |v: &str| -> Result<f64, FaultSpecError> {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| fail(format!("'{v}' is not a finite number")))
    };
    let fault = match (kind_name, value) {
        ("none", None) => SensorFault::Healthy,
        ("stuck", None) => SensorFault::Stuck,
        ("offset", Some(v)) => SensorFault::Offset(number(v)?),
        ("offset", None) => return Err(fail("offset needs a value: offset=VALUE".into())),
        ("dropout", None) => SensorFault::Dropout(1.0),
        ("dropout", Some(v)) => {
            let p = number(v)?;
            if !(0.0..=1.0).contains(&p) {
                return Err(fail(format!(
                    "dropout probability must be in [0, 1], got {p}"
                )));
            }
            SensorFault::Dropout(p)
        }
        ("none" | "stuck", Some(_)) => {
            return Err(fail(format!("{kind_name} takes no value")));
        }
        _ => {
            return Err(fail(format!(
                "unknown fault '{kind_name}' (expected none, stuck, offset=VALUE or dropout[=P])"
            )))
        }
    };
    Ok((channel, fault))
}

/// The sensor channels of one DAQ: ranges, noise, faults. Deterministic for a seed.
#[derive(Debug, Clone)]
pub struct SensorModel {
    config: SensorConfig,
    temperature_k: f64,
    noise: GaussianSource,
    dropout_rng: Xoshiro256pp,
    faults: [SensorFault; 4],
    /// The frozen counts of a stuck channel (None until its first reading after the fault).
    stuck_counts: [Option<u16>; 4],
    /// The last counts delivered per channel.
    last_counts: [Option<u16>; 4],
}

/// Stream separation for the dropout generator (any odd constant).
const DROPOUT_STREAM: u64 = 0xD1B5_4A32_D192_ED03;

impl SensorModel {
    /// Sensors with validated ranges (see [`SensorConfig::problems`]), noise and dropouts
    /// drawn from `seed`. The temperature reads 293.15 K until [`Self::set_temperature_k`].
    pub fn new(config: &SensorConfig, seed: u64) -> Self {
        Self {
            config: *config,
            temperature_k: 293.15,
            noise: GaussianSource::new(seed),
            dropout_rng: Xoshiro256pp::seed_from_u64(seed ^ DROPOUT_STREAM),
            faults: [SensorFault::Healthy; 4],
            stuck_counts: [None; 4],
            last_counts: [None; 4],
        }
    }

    /// The ranges and noise levels.
    pub fn config(&self) -> &SensorConfig {
        &self.config
    }

    /// Sets the air temperature the DAQ reports, K.
    pub fn set_temperature_k(&mut self, temperature_k: f64) {
        self.temperature_k = temperature_k;
    }

    /// Switches a channel's fault (takes effect at the next sample).
    pub fn set_fault(&mut self, channel: SensorChannel, fault: SensorFault) {
        let i = channel.index();
        self.faults[i] = fault;
        self.stuck_counts[i] = match fault {
            SensorFault::Stuck => self.last_counts[i],
            _ => None,
        };
    }

    /// The fault currently on a channel.
    pub fn fault(&self, channel: SensorChannel) -> SensorFault {
        self.faults[channel.index()]
    }

    /// Clears all faults.
    pub fn clear_faults(&mut self) {
        for channel in SensorChannel::ALL {
            self.set_fault(channel, SensorFault::Healthy);
        }
    }

    /// One channel: noise, offset, quantization, stuck and dropout.
    fn channel(&mut self, i: usize, value: f64, noise_std: f64, min: f64, max: f64) -> u16 {
        let noisy = if noise_std > 0.0 {
            value + noise_std * self.noise.standard_normal()
        } else {
            value
        };
        let offset = match self.faults[i] {
            SensorFault::Offset(o) => o,
            _ => 0.0,
        };
        let mut counts = to_counts(noisy + offset, min, max);
        match self.faults[i] {
            SensorFault::Stuck => counts = *self.stuck_counts[i].get_or_insert(counts),
            SensorFault::Dropout(p) => {
                if self.dropout_rng.uniform() < p {
                    counts = 0;
                }
            }
            SensorFault::Healthy | SensorFault::Offset(_) => {}
        }
        self.last_counts[i] = Some(counts);
        counts
    }

    /// Samples all channels at the plant state, with the supply pressure `supply_pa` (Pa abs).
    pub fn sample(&mut self, state: &PlantState, supply_pa: f64) -> SensorCounts {
        let c = self.config;
        SensorCounts {
            position: self.channel(
                0,
                state.position_m,
                c.position_noise_m,
                c.position_min_m,
                c.position_max_m,
            ),
            p1: self.channel(
                1,
                state.p1_pa,
                c.pressure_noise_pa,
                c.pressure_min_pa,
                c.pressure_max_pa,
            ),
            p2: self.channel(
                2,
                state.p2_pa,
                c.pressure_noise_pa,
                c.pressure_min_pa,
                c.pressure_max_pa,
            ),
            supply: self.channel(
                3,
                supply_pa,
                c.pressure_noise_pa,
                c.pressure_min_pa,
                c.pressure_max_pa,
            ),
            temperature_raw: temperature_k_to_raw(self.temperature_k),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn state(position_m: f64, p1_pa: f64, p2_pa: f64) -> PlantState {
        PlantState {
            position_m,
            p1_pa,
            p2_pa,
            ..PlantState::default()
        }
    }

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
    fn noise_free_sample_is_the_quantized_state() {
        let cfg = SensorConfig::default();
        let mut sensors = SensorModel::new(&cfg, 1);
        let counts = sensors.sample(&state(0.25, 3e5, 5e5), 7e5);
        assert_eq!(counts.position, 16384); // 0.25 * 65535 = 16383.75
        let si = cfg.counts_to_si(&counts);
        assert!((si.p1_pa - 3e5).abs() < 8.0 && (si.p2_pa - 5e5).abs() < 8.0);
        assert!((si.supply_pa - 7e5).abs() < 8.0);
    }

    #[test]
    fn noise_has_the_configured_deviation_and_is_deterministic_per_seed() {
        let cfg = SensorConfig {
            pressure_noise_pa: 500.0,
            position_noise_m: 1e-4,
            ..Default::default()
        };
        let run = |seed| {
            let mut sensors = SensorModel::new(&cfg, seed);
            (0..20_000)
                .map(|_| sensors.sample(&state(0.5, 4e5, 4e5), 7e5))
                .collect::<Vec<_>>()
        };
        let a = run(3);
        assert_eq!(a, run(3));
        assert_ne!(a, run(4));
        let p1: Vec<f64> = a
            .iter()
            .map(|c| cfg.pressure_from_counts(c.p1) - 4e5)
            .collect();
        let mean = p1.iter().sum::<f64>() / p1.len() as f64;
        let std =
            (p1.iter().map(|e| (e - mean) * (e - mean)).sum::<f64>() / p1.len() as f64).sqrt();
        assert!(mean.abs() < 15.0, "mean {mean}");
        assert!((std - 500.0).abs() < 15.0, "std {std}");
    }

    #[test]
    fn faults_stuck_offset_dropout_switch_at_run_time() {
        let cfg = SensorConfig::default();
        let mut sensors = SensorModel::new(&cfg, 9);
        let first = sensors.sample(&state(0.3, 3e5, 3e5), 7e5);
        sensors.set_fault(SensorChannel::Position, SensorFault::Stuck);
        sensors.set_fault(SensorChannel::P1, SensorFault::Offset(1e5));
        sensors.set_fault(SensorChannel::P2, SensorFault::Dropout(1.0));
        let faulty = sensors.sample(&state(0.6, 3e5, 3e5), 7e5);
        assert_eq!(
            faulty.position, first.position,
            "stuck at the reading before the fault"
        );
        assert!((cfg.pressure_from_counts(faulty.p1) - 4e5).abs() < 8.0);
        assert_eq!(faulty.p2, 0);
        assert_eq!(faulty.supply, first.supply);
        sensors.clear_faults();
        let healthy = sensors.sample(&state(0.6, 3e5, 3e5), 7e5);
        assert_eq!(healthy.position, cfg.position_to_counts(0.6));
        assert_eq!(healthy.p2, first.p2);

        // partial dropout: about the given fraction of samples is lost
        sensors.set_fault(SensorChannel::P2, SensorFault::Dropout(0.25));
        let lost = (0..10_000)
            .filter(|_| sensors.sample(&state(0.6, 3e5, 3e5), 7e5).p2 == 0)
            .count();
        assert!((2_300..2_700).contains(&lost), "lost {lost} of 10000");
    }

    #[test]
    fn fault_specs_parse_and_bad_ones_say_why() {
        assert_eq!(
            parse_fault_spec("p1:offset=2e4"),
            Ok((SensorChannel::P1, SensorFault::Offset(2e4)))
        );
        assert_eq!(
            parse_fault_spec("position:stuck"),
            Ok((SensorChannel::Position, SensorFault::Stuck))
        );
        assert_eq!(
            parse_fault_spec("supply:dropout"),
            Ok((SensorChannel::Supply, SensorFault::Dropout(1.0)))
        );
        assert_eq!(
            parse_fault_spec("p2:none"),
            Ok((SensorChannel::P2, SensorFault::Healthy))
        );
        for (spec, needle) in [
            ("p3:stuck", "unknown channel"),
            ("p1", "CHANNEL:KIND"),
            ("p1:dropout=2", "probability"),
            ("p1:offset", "needs a value"),
            ("p1:offset=abc", "not a finite number"),
            ("p1:melted", "unknown fault"),
        ] {
            let err = parse_fault_spec(spec).unwrap_err().to_string();
            assert!(err.contains(needle), "{spec}: {err}");
        }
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
