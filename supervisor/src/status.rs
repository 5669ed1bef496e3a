//! The `status` report: what an operator or a script wants to know at a glance.

use serde::Serialize;
use shm_schema::{ControlLaw, Diagnostics, EventKind, EventRecord, MachineState, StateSample};

/// One recent event, readable.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct EventLine {
    /// Event sequence number.
    pub sequence: u64,
    /// Controller time [s].
    pub t_s: f64,
    /// Kind name.
    pub kind: String,
    /// Description.
    pub text: String,
}

impl From<&EventRecord> for EventLine {
    fn from(event: &EventRecord) -> Self {
        Self {
            sequence: event.sequence,
            t_s: event.t_s,
            kind: event
                .event_kind()
                .map_or("unknown", EventKind::name)
                .to_owned(),
            text: event.text.to_string(),
        }
    }
}

/// Loop timing figures from the diagnostics.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct LatencyFigures {
    /// Samples in the histogram.
    pub samples: u64,
    /// Smallest wake-up latency [us].
    pub min_us: f64,
    /// Mean wake-up latency [us].
    pub avg_us: f64,
    /// Largest wake-up latency [us].
    pub max_us: f64,
    /// 99th percentile (histogram bucket edge) [us].
    pub p99_us: Option<f64>,
    /// Largest execution time [us].
    pub exec_max_us: f64,
    /// Whether the loop runs with real-time scheduling.
    pub realtime: bool,
    /// State deliveries discarded by full subscriber buffers.
    pub state_samples_discarded: u64,
}

impl From<&Diagnostics> for LatencyFigures {
    fn from(d: &Diagnostics) -> Self {
        Self {
            samples: d.latency_samples,
            min_us: d.latency_min_ns as f64 / 1e3,
            avg_us: d.latency_avg_ns as f64 / 1e3,
            max_us: d.latency_max_ns as f64 / 1e3,
            p99_us: d.latency_quantile_ns(0.99).map(|ns| ns as f64 / 1e3),
            exec_max_us: d.exec_time_max_ns as f64 / 1e3,
            realtime: d.realtime != 0,
            state_samples_discarded: d.state_samples_discarded,
        }
    }
}

/// The status of one axis. SI units except where the name says otherwise.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct StatusReport {
    /// Axis name.
    pub axis: String,
    /// State machine state name.
    pub state: String,
    /// Active fault names.
    pub faults: Vec<String>,
    /// Control law, `prop` or `vsc`.
    pub law: String,
    /// Cycle number of the sample.
    pub cycle: u64,
    /// Controller time [s].
    pub t_s: f64,
    /// Position [m].
    pub y: f64,
    /// Desired position [m].
    pub y_d: f64,
    /// Tracking error y - y_d [m].
    pub tracking_error: f64,
    /// Valve command [-1, 1].
    pub u: f64,
    /// Whether u saturated.
    pub saturated: bool,
    /// Chamber pressures [Pa].
    pub p1: f64,
    /// Chamber 2 pressure [Pa].
    pub p2: f64,
    /// Q_hat [kg/s].
    pub q_hat: [f64; 4],
    /// Whether the adaptation is on.
    pub adaptation_on: bool,
    /// Cumulative overruns.
    pub overruns: u64,
    /// Loop timing, when diagnostics were received.
    pub latency: Option<LatencyFigures>,
    /// The most recent events, oldest first.
    pub recent_events: Vec<EventLine>,
}

impl StatusReport {
    /// The report of `axis` from its latest sample, diagnostics and events.
    pub fn new(
        axis: &str,
        state: &StateSample,
        diagnostics: Option<&Diagnostics>,
        events: &[EventRecord],
    ) -> Self {
        Self {
            axis: axis.to_owned(),
            state: state
                .machine_state()
                .map_or("unknown", MachineState::name)
                .to_owned(),
            faults: state.faults().names(),
            law: state
                .law()
                .map_or("unknown", ControlLaw::short_name)
                .to_owned(),
            cycle: state.cycle,
            t_s: state.t_s,
            y: state.y,
            y_d: state.y_d,
            tracking_error: state.tracking_error,
            u: state.u,
            saturated: state.is_saturated(),
            p1: state.p1,
            p2: state.p2,
            q_hat: state.q_hat,
            adaptation_on: state.is_adaptation_on(),
            overruns: state.overruns,
            latency: diagnostics.map(LatencyFigures::from),
            recent_events: events.iter().map(EventLine::from).collect(),
        }
    }

    /// Human-readable, a few lines.
    pub fn to_text(&self) -> String {
        let faults = if self.faults.is_empty() {
            "none".to_owned()
        } else {
            self.faults.join(", ")
        };
        let mut text = format!(
            "axis {}: {}  law {}  faults {}  adaptation {}\n\
             cycle {}  t {:.3} s  y {:.4} m  y_d {:.4} m  error {:.2} mm  u {:+.3}{}\n\
             p1 {:.3} bar  p2 {:.3} bar  Q_hat [{:.2} {:.2} {:.2} {:.2}] g/s  overruns {}\n",
            self.axis,
            self.state,
            self.law,
            faults,
            if self.adaptation_on { "on" } else { "off" },
            self.cycle,
            self.t_s,
            self.y,
            self.y_d,
            self.tracking_error * 1e3,
            self.u,
            if self.saturated { " (saturated)" } else { "" },
            self.p1 * 1e-5,
            self.p2 * 1e-5,
            self.q_hat[0] * 1e3,
            self.q_hat[1] * 1e3,
            self.q_hat[2] * 1e3,
            self.q_hat[3] * 1e3,
            self.overruns,
        );
        if let Some(latency) = &self.latency {
            text.push_str(&format!(
                "latency min {:.1} avg {:.1} max {:.1} us  p99 {}  exec max {:.1} us  realtime {}  discarded {}\n",
                latency.min_us,
                latency.avg_us,
                latency.max_us,
                latency.p99_us.map_or("-".to_owned(), |p| format!("{p:.0} us")),
                latency.exec_max_us,
                latency.realtime,
                latency.state_samples_discarded,
            ));
        }
        for event in &self.recent_events {
            text.push_str(&format!(
                "  event #{} t {:.3} s {}: {}\n",
                event.sequence, event.t_s, event.kind, event.text
            ));
        }
        text
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::FaultFlags;

    #[test]
    fn report_names_state_faults_and_law() {
        let state = StateSample {
            machine_state: MachineState::Fault as u32,
            fault_flags: FaultFlags::SENSOR_TIMEOUT.0,
            law: ControlLaw::VariableStructure as u32,
            tracking_error: 0.0123,
            ..StateSample::default()
        };
        let report = StatusReport::new("axis0", &state, None, &[]);
        assert_eq!(report.state, "Fault");
        assert_eq!(report.faults, vec!["sensor_timeout"]);
        assert_eq!(report.law, "vsc");
        let text = report.to_text();
        assert!(text.contains("axis axis0: Fault"), "{text}");
        assert!(text.contains("error 12.30 mm"), "{text}");
        let json = serde_json::to_value(&report).unwrap();
        assert_eq!(json["state"], "Fault");
    }
}
