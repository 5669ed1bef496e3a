//! Gap counting by cycle number: the daemon numbers its cycles consecutively, so every missing
//! number is a sample lost between the daemon and the logger.

use serde::Serialize;

/// Counts of what the cycle numbers showed.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize)]
pub struct GapStats {
    /// Samples seen.
    pub samples: u64,
    /// Missing cycle numbers (sum of all gap lengths).
    pub missing_cycles: u64,
    /// Number of gaps (runs of missing numbers).
    pub gaps: u64,
    /// Times the cycle number went backwards (a daemon restart).
    pub restarts: u64,
    /// First cycle number seen.
    pub first_cycle: Option<u64>,
    /// Last cycle number seen.
    pub last_cycle: Option<u64>,
}

/// The pure gap counter.
#[derive(Debug, Clone, Default)]
pub struct GapCounter {
    stats: GapStats,
}

/// What one observation was.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Observation {
    /// The first sample, or the one right after the previous.
    InOrder,
    /// `missing` cycle numbers were skipped before this one.
    Gap {
        /// How many numbers are missing.
        missing: u64,
    },
    /// The number went backwards or repeated: the daemon restarted.
    Restart,
}

impl GapCounter {
    /// Notes the sample with cycle number `cycle`.
    pub fn observe(&mut self, cycle: u64) -> Observation {
        let stats = &mut self.stats;
        stats.samples += 1;
        let observation = match stats.last_cycle {
            None => {
                stats.first_cycle = Some(cycle);
                Observation::InOrder
            }
            Some(last) if cycle == last + 1 => Observation::InOrder,
            Some(last) if cycle > last + 1 => {
                let missing = cycle - last - 1;
                stats.missing_cycles += missing;
                stats.gaps += 1;
                Observation::Gap { missing }
            }
            Some(_) => {
                stats.restarts += 1;
                Observation::Restart
            }
        };
        stats.last_cycle = Some(cycle);
        observation
    }

    /// The counts so far.
    pub fn stats(&self) -> GapStats {
        self.stats
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counts_gaps_and_restarts() {
        let mut counter = GapCounter::default();
        let observations: Vec<Observation> = [5, 6, 7, 10, 11, 15, 0, 1]
            .iter()
            .map(|c| counter.observe(*c))
            .collect();
        assert_eq!(observations[3], Observation::Gap { missing: 2 });
        assert_eq!(observations[5], Observation::Gap { missing: 3 });
        assert_eq!(observations[6], Observation::Restart);
        let stats = counter.stats();
        assert_eq!(stats.samples, 8);
        assert_eq!(stats.missing_cycles, 5);
        assert_eq!(stats.gaps, 2);
        assert_eq!(stats.restarts, 1);
        assert_eq!(stats.first_cycle, Some(5));
        assert_eq!(stats.last_cycle, Some(1));
    }
}
