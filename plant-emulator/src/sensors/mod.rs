//! The sensors as the DAQ sees them: position and the three pressures (chamber 1, chamber 2,
//! supply) as 16-bit counts over configured ranges, with optional Gaussian noise from a seeded
//! generator and faults that can be switched at run time, plus the air temperature: the
//! [`SensorModel`]. Noise is added before quantization ([`scale`]: ranges, counts,
//! temperature).
//!
//! Faults per channel ([`SensorFault`]): `stuck` freezes the reading at the counts it had when
//! the fault was switched on (or at its next reading, if none was taken yet); `offset` adds a
//! constant in SI units before quantization; `dropout` makes the reading 0 counts (a broken
//! wire) with a given probability per sample (1 = signal lost). Noise and dropouts draw from two
//! separate streams of the seed, so switching a dropout on does not change the noise sequence.
//! The fault spec of the command line is [`spec`].

pub mod scale;
pub mod spec;

pub use scale::{
    temperature_k_to_raw, temperature_raw_to_k, SensorConfig, SensorCounts, SensorReadings,
    FULL_SCALE_COUNTS, TEMPERATURE_KELVIN_PER_COUNT, TEMPERATURE_ZERO_K,
};
pub use spec::{parse_fault_spec, FaultSpecError};

use crate::rng::{GaussianSource, Xoshiro256pp};
use crate::PlantState;
use scale::to_counts;
use serde::{Deserialize, Serialize};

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
}
