//! The `diagnostics` service: about once per second, the loop's timing statistics and the
//! bus, E2E and adaptation counters.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use crate::names::SCHEMA_VERSION;

/// Number of 1 us latency buckets; bucket `i` counts latencies in [i, i+1) us, as cyclictest's
/// histogram (`cyclictest -h 1000`). Larger latencies go to `latency_overflow`.
pub const LATENCY_BUCKETS: usize = 1000;

/// Loop and bus statistics since the daemon's start (cumulative unless said otherwise).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.Diagnostics.v1")]
pub struct Diagnostics {
    /// [`SCHEMA_VERSION`] of the writer.
    pub schema_version: u32,
    /// 1 when the loop runs with real-time scheduling and locked memory, else 0.
    pub realtime: u8,
    /// 1 when the flow-rate adaptation is on, else 0.
    pub adaptation_on: u8,
    /// Padding, always 0.
    #[serde(skip)]
    pub reserved: [u8; 2],
    /// Cycle number when this record was taken.
    pub cycle: u64,
    /// CLOCK_MONOTONIC when this record was taken [ns].
    pub monotonic_ns: u64,
    /// Controller time when this record was taken [s].
    pub t_s: f64,
    /// Control period T [ns].
    pub period_ns: u64,
    /// Number of latency samples in the histogram.
    pub latency_samples: u64,
    /// Smallest wake-up latency [ns].
    pub latency_min_ns: u64,
    /// Mean wake-up latency [ns] (`latency_sum_ns / latency_samples`).
    pub latency_avg_ns: u64,
    /// Sum of all wake-up latencies [ns], to keep the mean exact.
    pub latency_sum_ns: u64,
    /// Largest wake-up latency [ns].
    pub latency_max_ns: u64,
    /// Wake-up latency histogram, 1 us buckets (see [`LATENCY_BUCKETS`]) [counts].
    #[serde(with = "crate::serde_arrays")]
    pub latency_histogram: [u64; LATENCY_BUCKETS],
    /// Latencies of [`LATENCY_BUCKETS`] us or more [counts].
    pub latency_overflow: u64,
    /// Mean execution time of a cycle [ns].
    pub exec_time_avg_ns: u64,
    /// Largest execution time of a cycle [ns].
    pub exec_time_max_ns: u64,
    /// Periods missed by overruns.
    pub overruns: u64,
    /// Cycles without a valid sensor sample.
    pub missed_samples: u64,
    /// CAN frames sent.
    pub can_tx_frames: u64,
    /// CAN frames received.
    pub can_rx_frames: u64,
    /// CAN transmit failures (buffer full, interface down).
    pub can_tx_errors: u64,
    /// CAN bus-off events.
    pub can_bus_off: u64,
    /// E2E: frames with a wrong CRC-8.
    pub e2e_crc_errors: u64,
    /// E2E: frames whose counter did not echo the SYNC counter.
    pub e2e_counter_errors: u64,
    /// E2E: frames with a wrong length.
    pub e2e_length_errors: u64,
    /// E2E: expected frames that did not arrive before the in-cycle deadline.
    pub e2e_timeouts: u64,
    /// State samples the shm publisher had to discard (a subscriber's buffer was full).
    pub state_samples_discarded: u64,
    /// Estimated flow maxima Q_hat [Q1_fill, Q1_exh, Q2_fill, Q2_exh] [kg/s] (paper eq. 18).
    pub q_hat: [f64; 4],
    /// Adaptation gain matrix P diagonal, same order as `q_hat` (paper eq. 19) [(kg/s)^2 s].
    pub adaptation_p_diag: [f64; 4],
    /// The controller gains in [`crate::GainKey`] code order [kp, kd, lambda, k, phi] (units of
    /// each key): the ones the loop runs at or, during a gain ramp, the ones it ramps to (what
    /// an accepted `SetGain` set).
    pub gains: [f64; 5],
    /// Number of execution-time samples in [`Self::exec_time_histogram`].
    pub exec_time_samples: u64,
    /// Sum of all execution times [ns], to keep the mean exact.
    pub exec_time_sum_ns: u64,
    /// Execution-time histogram, 1 us buckets as the latency's ([`LATENCY_BUCKETS`]) [counts].
    #[serde(with = "crate::serde_arrays")]
    pub exec_time_histogram: [u64; LATENCY_BUCKETS],
    /// Execution times of [`LATENCY_BUCKETS`] us or more [counts].
    pub exec_time_overflow: u64,
}

impl Default for Diagnostics {
    fn default() -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            realtime: 0,
            adaptation_on: 0,
            reserved: [0; 2],
            cycle: 0,
            monotonic_ns: 0,
            t_s: 0.0,
            period_ns: 1_000_000,
            latency_samples: 0,
            latency_min_ns: 0,
            latency_avg_ns: 0,
            latency_sum_ns: 0,
            latency_max_ns: 0,
            latency_histogram: [0; LATENCY_BUCKETS],
            latency_overflow: 0,
            exec_time_avg_ns: 0,
            exec_time_max_ns: 0,
            overruns: 0,
            missed_samples: 0,
            can_tx_frames: 0,
            can_rx_frames: 0,
            can_tx_errors: 0,
            can_bus_off: 0,
            e2e_crc_errors: 0,
            e2e_counter_errors: 0,
            e2e_length_errors: 0,
            e2e_timeouts: 0,
            state_samples_discarded: 0,
            q_hat: [0.0; 4],
            adaptation_p_diag: [0.0; 4],
            gains: [0.0; 5],
            exec_time_samples: 0,
            exec_time_sum_ns: 0,
            exec_time_histogram: [0; LATENCY_BUCKETS],
            exec_time_overflow: 0,
        }
    }
}

impl Diagnostics {
    /// Adds one latency sample to the histogram and min/avg/max (the pure update a daemon can
    /// call each cycle).
    pub fn record_latency(&mut self, latency_ns: u64) {
        let bucket = (latency_ns / 1000) as usize;
        match self.latency_histogram.get_mut(bucket) {
            Some(count) => *count += 1,
            None => self.latency_overflow += 1,
        }
        if self.latency_samples == 0 {
            self.latency_min_ns = latency_ns;
            self.latency_max_ns = latency_ns;
        } else {
            self.latency_min_ns = self.latency_min_ns.min(latency_ns);
            self.latency_max_ns = self.latency_max_ns.max(latency_ns);
        }
        self.latency_sum_ns = self.latency_sum_ns.saturating_add(latency_ns);
        self.latency_samples += 1;
        self.latency_avg_ns = self.latency_sum_ns / self.latency_samples;
    }

    /// Adds one cycle's execution time to its histogram, mean and maximum (the pure update the
    /// daemon's service thread calls for each cycle it drains).
    pub fn record_exec_time(&mut self, exec_ns: u64) {
        match self.exec_time_histogram.get_mut((exec_ns / 1000) as usize) {
            Some(count) => *count += 1,
            None => self.exec_time_overflow += 1,
        }
        self.exec_time_max_ns = self.exec_time_max_ns.max(exec_ns);
        self.exec_time_sum_ns = self.exec_time_sum_ns.saturating_add(exec_ns);
        self.exec_time_samples += 1;
        self.exec_time_avg_ns = self.exec_time_sum_ns / self.exec_time_samples;
    }

    /// The latency below which `quantile` (0..=1) of the samples fall, from the histogram [ns]
    /// (upper edge of the bucket; `None` without samples or when it lies in the overflow).
    pub fn latency_quantile_ns(&self, quantile: f64) -> Option<u64> {
        if self.latency_samples == 0 {
            return None;
        }
        let target = (quantile.clamp(0.0, 1.0) * self.latency_samples as f64).ceil() as u64;
        let mut seen = 0;
        for (bucket, count) in self.latency_histogram.iter().enumerate() {
            seen += count;
            if seen >= target.max(1) {
                return Some((bucket as u64 + 1) * 1000);
            }
        }
        None
    }

    /// The histogram as cyclictest prints it with `-h`: one line per non-empty bucket
    /// `"<us> <count>"` (zero-padded six digits, as cyclictest) and an overflow line.
    pub fn cyclictest_histogram(&self) -> String {
        let mut text = String::from("# Histogram\n");
        for (bucket, count) in self.latency_histogram.iter().enumerate() {
            if *count > 0 {
                text.push_str(&format!("{bucket:06} {count:06}\n"));
            }
        }
        text.push_str(&format!("# Total: {:09}\n", self.latency_samples));
        text.push_str(&format!(
            "# Min Latencies: {:05}\n",
            self.latency_min_ns / 1000
        ));
        text.push_str(&format!(
            "# Avg Latencies: {:05}\n",
            self.latency_avg_ns / 1000
        ));
        text.push_str(&format!(
            "# Max Latencies: {:05}\n",
            self.latency_max_ns / 1000
        ));
        text.push_str(&format!(
            "# Histogram Overflows: {:05}\n",
            self.latency_overflow
        ));
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn latency_statistics() {
        let mut diagnostics = Diagnostics::default();
        for latency in [3_500, 12_000, 7_200, 2_000_000] {
            diagnostics.record_latency(latency);
        }
        assert_eq!(diagnostics.latency_samples, 4);
        assert_eq!(diagnostics.latency_min_ns, 3_500);
        assert_eq!(diagnostics.latency_max_ns, 2_000_000);
        assert_eq!(
            diagnostics.latency_avg_ns,
            (3_500 + 12_000 + 7_200 + 2_000_000) / 4
        );
        assert_eq!(diagnostics.latency_histogram[3], 1);
        assert_eq!(diagnostics.latency_histogram[7], 1);
        assert_eq!(diagnostics.latency_histogram[12], 1);
        assert_eq!(diagnostics.latency_overflow, 1);
        assert_eq!(diagnostics.latency_quantile_ns(0.5), Some(8_000));
        assert_eq!(diagnostics.latency_quantile_ns(1.0), None);
        assert!(diagnostics.cyclictest_histogram().contains("000012 000001"));
    }

    #[test]
    fn json_round_trip_of_the_long_histogram() {
        let mut diagnostics = Diagnostics::default();
        diagnostics.record_latency(999_999);
        let json = serde_json::to_string(&diagnostics).unwrap();
        let back: Diagnostics = serde_json::from_str(&json).unwrap();
        assert_eq!(back, diagnostics);
    }
}
