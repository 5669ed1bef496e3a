//! The `/metrics` body: Prometheus text exposition format 0.0.4, written by hand from the
//! schema. [`render`] is pure (no I/O, no clock): a [`Snapshot`] (the latest diagnostics
//! record, the latest state sample, the bridge's own counters) and the axis name in, text out,
//! appended to a `String` the caller reuses across scrapes.
//!
//! Sources: the counters (cycles, overruns, missed samples, E2E errors by reason, CAN frames),
//! the wake-up latency histogram and the execution times come from the daemon's diagnostics
//! record (about 1 Hz, its final record when it stops); the machine state, the latched faults,
//! the tracking error and Q_hat from the latest state sample. A family whose source has not
//! arrived yet is left out rather than written as zeros.
//!
//! Wake-up latency is a Prometheus histogram built from the daemon's own 1 us buckets (bucket
//! `i` counts [i, i+1) us), not re-sampled: the bucket `le=B` is the sum of the daemon's
//! buckets below B us (exact for every latency but one of exactly B us to the nanosecond, which
//! the 1 us buckets cannot tell apart from B + 0.999 us), `+Inf` and `_count` are every sample
//! including the daemon's overflow, `_sum` is `latency_sum_ns`. Execution time likewise, from
//! the daemon's 1 us execution-time histogram (`exec_time_histogram`, `exec_time_sum_ns`).

use std::fmt::Write as _;

use shm_schema::{Diagnostics, FaultFlags, MachineState, StateSample, LATENCY_BUCKETS};

/// Default upper bounds of the wake-up latency histogram's buckets [us].
pub const DEFAULT_LATENCY_BOUNDS_US: [u32; 7] = [10, 20, 50, 100, 200, 500, 1000];

/// The `flow` label of each Q_hat index, in the schema's order.
pub const Q_HAT_FLOWS: [&str; 4] = ["q1_fill", "q1_exh", "q2_fill", "q2_exh"];

/// The bucket bounds of the latency histogram: strictly ascending whole microseconds, each
/// within the daemon's histogram (1 ..= [`LATENCY_BUCKETS`]).
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct LatencyBounds(Vec<u32>);

/// Why a list of bucket bounds is not usable.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum BoundsError {
    /// No bound at all.
    #[error("no bucket bound given")]
    Empty,
    /// A bound outside 1 ..= the daemon's histogram length.
    #[error("bucket bound {0} us outside 1..={LATENCY_BUCKETS} us (the daemon's histogram)")]
    OutOfRange(u32),
    /// Bounds not strictly ascending.
    #[error("bucket bounds must be strictly ascending ({0} us after {1} us)")]
    NotAscending(u32, u32),
}

impl LatencyBounds {
    /// Checks `bounds_us` (see the type).
    pub fn new(bounds_us: Vec<u32>) -> Result<Self, BoundsError> {
        if bounds_us.is_empty() {
            return Err(BoundsError::Empty);
        }
        if let Some(bad) = bounds_us
            .iter()
            .find(|b| **b == 0 || **b as usize > LATENCY_BUCKETS)
        {
            return Err(BoundsError::OutOfRange(*bad));
        }
        if let Some(pair) = bounds_us.windows(2).find(|pair| pair[1] <= pair[0]) {
            return Err(BoundsError::NotAscending(pair[1], pair[0]));
        }
        Ok(Self(bounds_us))
    }

    /// The bounds [us].
    pub fn as_us(&self) -> &[u32] {
        &self.0
    }
}

impl Default for LatencyBounds {
    fn default() -> Self {
        Self(DEFAULT_LATENCY_BOUNDS_US.to_vec())
    }
}

/// What the bridge itself saw of the state stream.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq)]
pub struct BridgeCounters {
    /// State samples received.
    pub state_received: u64,
    /// State samples missing between received ones (gaps in the cycle numbers): what this
    /// process's own subscriber buffer lost, never the daemon's loop.
    pub state_missed: u64,
    /// Whether the daemon's state publisher is attached now.
    pub daemon_connected: bool,
}

/// Everything one scrape shows.
#[derive(Debug, Clone, Copy, Default)]
pub struct Snapshot {
    /// The latest diagnostics record.
    pub diagnostics: Option<Diagnostics>,
    /// The latest (decimated) state sample.
    pub state: Option<StateSample>,
    /// The bridge's own counters.
    pub bridge: BridgeCounters,
}

/// Appends the exposition of `snapshot` for `axis` to `out`.
pub fn render(out: &mut String, axis: &str, snapshot: &Snapshot, bounds: &LatencyBounds) {
    let mut text = Exposition {
        out,
        axis: escape_label_value(axis),
    };
    if let Some(state) = &snapshot.state {
        state_families(&mut text, state);
    }
    if let Some(diagnostics) = &snapshot.diagnostics {
        counter_families(&mut text, diagnostics);
        daemon_histograms(&mut text, diagnostics, bounds);
        timing_gauges(&mut text, diagnostics);
    }
    bridge_families(&mut text, &snapshot.bridge);
}

/// The exposition of `snapshot` as a new string (tests, tools).
pub fn render_to_string(axis: &str, snapshot: &Snapshot, bounds: &LatencyBounds) -> String {
    let mut out = String::new();
    render(&mut out, axis, snapshot, bounds);
    out
}

fn state_families(text: &mut Exposition<'_>, state: &StateSample) {
    text.family(
        "pneuma_machine_state",
        "gauge",
        "Safety state machine: 1 for the current state, 0 for the others.",
    );
    let current = MachineState::from_code(state.machine_state);
    for candidate in MachineState::ALL {
        let value = u64::from(current == Some(candidate));
        text.sample(
            "pneuma_machine_state",
            &[("state", candidate.name())],
            value,
        );
    }
    text.family(
        "pneuma_machine_state_code",
        "gauge",
        "Safety state machine state code (0 Boot, 1 PreOperational, 2 Ready, 3 Running, 4 Fault).",
    );
    text.sample(
        "pneuma_machine_state_code",
        &[],
        u64::from(state.machine_state),
    );
    text.family(
        "pneuma_fault_latched",
        "gauge",
        "Latched faults by name: 1 latched, 0 not.",
    );
    let faults = FaultFlags(state.fault_flags);
    for (flag, name) in FaultFlags::NAMED {
        let value = u64::from(faults.contains(flag));
        text.sample("pneuma_fault_latched", &[("fault", name)], value);
    }
    text.family(
        "pneuma_tracking_error_meters",
        "gauge",
        "Tracking error y - y_d of the latest state sample.",
    );
    text.sample("pneuma_tracking_error_meters", &[], state.tracking_error);
    text.family(
        "pneuma_q_hat_kilograms_per_second",
        "gauge",
        "Estimated flow maxima Q_hat by index (paper eq. 18).",
    );
    for (index, (q, flow)) in state.q_hat.iter().zip(Q_HAT_FLOWS).enumerate() {
        let index = ["0", "1", "2", "3"][index];
        text.sample(
            "pneuma_q_hat_kilograms_per_second",
            &[("index", index), ("flow", flow)],
            *q,
        );
    }
}

fn counter_families(text: &mut Exposition<'_>, d: &Diagnostics) {
    let counters: [(&str, &str, u64); 5] = [
        (
            "pneuma_cycles_total",
            "Control cycles executed.",
            d.cycle + 1,
        ),
        (
            "pneuma_overruns_total",
            "Periods missed by overruns.",
            d.overruns,
        ),
        (
            "pneuma_missed_samples_total",
            "Cycles without a valid sensor sample.",
            d.missed_samples,
        ),
        (
            "pneuma_can_tx_errors_total",
            "CAN transmit failures.",
            d.can_tx_errors,
        ),
        (
            "pneuma_can_bus_off_total",
            "CAN bus-off events.",
            d.can_bus_off,
        ),
    ];
    for (name, help, value) in counters {
        text.family(name, "counter", help);
        text.sample(name, &[], value);
    }
    text.family(
        "pneuma_e2e_errors_total",
        "counter",
        "End-to-end protection errors of received frames, by reason.",
    );
    for (reason, value) in [
        ("crc", d.e2e_crc_errors),
        ("counter", d.e2e_counter_errors),
        ("length", d.e2e_length_errors),
        ("timeout", d.e2e_timeouts),
    ] {
        text.sample("pneuma_e2e_errors_total", &[("reason", reason)], value);
    }
    text.family(
        "pneuma_can_frames_total",
        "counter",
        "CAN frames sent (tx) and received (rx).",
    );
    for (direction, value) in [("tx", d.can_tx_frames), ("rx", d.can_rx_frames)] {
        text.sample(
            "pneuma_can_frames_total",
            &[("direction", direction)],
            value,
        );
    }
    text.family(
        "pneuma_state_samples_discarded_total",
        "counter",
        "State deliveries the daemon discarded because a subscriber's buffer was full.",
    );
    text.sample(
        "pneuma_state_samples_discarded_total",
        &[],
        d.state_samples_discarded,
    );
}

/// The daemon's bucket counts below `bound_us` [us] (its buckets are [i, i+1) us).
pub fn count_below(histogram: &[u64; LATENCY_BUCKETS], bound_us: u32) -> u64 {
    histogram[..(bound_us as usize).min(LATENCY_BUCKETS)]
        .iter()
        .sum()
}

/// One of the daemon's 1 us histograms, as a Prometheus histogram.
struct DaemonHistogram<'a> {
    name: &'a str,
    help: &'a str,
    buckets: &'a [u64; LATENCY_BUCKETS],
    /// Every sample, the overflow included.
    samples: u64,
    sum_ns: u64,
}

/// The wake-up latency and execution-time histograms.
fn daemon_histograms(text: &mut Exposition<'_>, d: &Diagnostics, bounds: &LatencyBounds) {
    histogram(
        text,
        &DaemonHistogram {
            name: "pneuma_wake_latency_seconds",
            help:
                "Wake-up latency (now - deadline, as cyclictest), from the daemon's 1 us histogram.",
            buckets: &d.latency_histogram,
            samples: d.latency_samples,
            sum_ns: d.latency_sum_ns,
        },
        bounds,
    );
    histogram(
        text,
        &DaemonHistogram {
            name: "pneuma_exec_time_seconds",
            help: "Execution time of a cycle (wake-up to the command written), from the daemon's 1 us histogram.",
            buckets: &d.exec_time_histogram,
            samples: d.exec_time_samples,
            sum_ns: d.exec_time_sum_ns,
        },
        bounds,
    );
}

fn histogram(text: &mut Exposition<'_>, h: &DaemonHistogram<'_>, bounds: &LatencyBounds) {
    text.family(h.name, "histogram", h.help);
    let mut le = String::with_capacity(16);
    let bucket = format!("{}_bucket", h.name);
    for bound_us in bounds.as_us() {
        le.clear();
        let _ = write!(le, "{}", f64::from(*bound_us) / 1e6);
        text.sample(&bucket, &[("le", &le)], count_below(h.buckets, *bound_us));
    }
    text.sample(&bucket, &[("le", "+Inf")], h.samples);
    text.sample(&format!("{}_sum", h.name), &[], h.sum_ns as f64 / 1e9);
    text.sample(&format!("{}_count", h.name), &[], h.samples);
}

fn timing_gauges(text: &mut Exposition<'_>, d: &Diagnostics) {
    let seconds = |ns: u64| ns as f64 / 1e9;
    let gauges: [(&str, &str, f64); 7] = [
        (
            "pneuma_wake_latency_min_seconds",
            "Smallest wake-up latency.",
            seconds(d.latency_min_ns),
        ),
        (
            "pneuma_wake_latency_max_seconds",
            "Largest wake-up latency.",
            seconds(d.latency_max_ns),
        ),
        (
            "pneuma_exec_time_avg_seconds",
            "Mean execution time of a cycle.",
            seconds(d.exec_time_avg_ns),
        ),
        (
            "pneuma_exec_time_max_seconds",
            "Largest execution time of a cycle.",
            seconds(d.exec_time_max_ns),
        ),
        (
            "pneuma_control_period_seconds",
            "Control period T.",
            seconds(d.period_ns),
        ),
        (
            "pneuma_realtime",
            "1 when the loop runs with real-time scheduling and locked memory.",
            f64::from(d.realtime),
        ),
        (
            "pneuma_adaptation_on",
            "1 when the flow-rate adaptation is on.",
            f64::from(d.adaptation_on),
        ),
    ];
    for (name, help, value) in gauges {
        text.family(name, "gauge", help);
        text.sample(name, &[], value);
    }
}

fn bridge_families(text: &mut Exposition<'_>, bridge: &BridgeCounters) {
    let families: [(&str, &str, &str, u64); 3] = [
        (
            "pneuma_bridge_state_samples_received_total",
            "counter",
            "State samples this bridge received.",
            bridge.state_received,
        ),
        (
            "pneuma_bridge_state_samples_missed_total",
            "counter",
            "State samples this bridge's own buffer lost (gaps in the cycle numbers).",
            bridge.state_missed,
        ),
        (
            "pneuma_bridge_daemon_connected",
            "gauge",
            "1 while the daemon's state publisher is attached.",
            u64::from(bridge.daemon_connected),
        ),
    ];
    for (name, kind, help, value) in families {
        text.family(name, kind, help);
        text.sample(name, &[], value);
    }
}

/// A label value as the text format wants it: `\`, `"` and newline escaped.
pub fn escape_label_value(value: &str) -> String {
    let mut escaped = String::with_capacity(value.len());
    push_escaped(&mut escaped, value);
    escaped
}

/// Appends `value` to `out`, escaped as a label value.
fn push_escaped(out: &mut String, value: &str) {
    for c in value.chars() {
        match c {
            '\\' => out.push_str("\\\\"),
            '"' => out.push_str("\\\""),
            '\n' => out.push_str("\\n"),
            other => out.push(other),
        }
    }
}

/// A sample value in the text format.
trait SampleValue {
    fn write_to(&self, out: &mut String);
}

impl SampleValue for u64 {
    fn write_to(&self, out: &mut String) {
        let _ = write!(out, "{self}");
    }
}

impl SampleValue for f64 {
    fn write_to(&self, out: &mut String) {
        if self.is_nan() {
            out.push_str("NaN");
        } else if self.is_infinite() {
            out.push_str(if *self > 0.0 { "+Inf" } else { "-Inf" });
        } else {
            let _ = write!(out, "{self}");
        }
    }
}

/// The text being written, with the axis label every sample carries.
struct Exposition<'a> {
    out: &'a mut String,
    axis: String,
}

impl Exposition<'_> {
    /// `# HELP` and `# TYPE` of a family (`help`: constant text without `\` or newline).
    fn family(&mut self, name: &str, kind: &str, help: &str) {
        let _ = writeln!(self.out, "# HELP {name} {help}\n# TYPE {name} {kind}");
    }

    /// One sample line; `labels` after `axis`, their values escaped here.
    fn sample(&mut self, name: &str, labels: &[(&str, &str)], value: impl SampleValue) {
        let _ = write!(self.out, "{name}{{axis=\"{}\"", self.axis);
        for (label, label_value) in labels {
            let _ = write!(self.out, ",{label}=\"");
            push_escaped(self.out, label_value);
            self.out.push('"');
        }
        self.out.push_str("} ");
        value.write_to(self.out);
        self.out.push('\n');
    }
}

#[cfg(test)]
#[path = "metrics_tests.rs"]
mod tests;
