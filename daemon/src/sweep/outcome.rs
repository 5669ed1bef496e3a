//! What one run of a sweep gives: its figures of merit ([`Metrics`], from simulate's
//! [`Summary`]), whether it works ([`Status`], judged against the file's [`Works`]
//! thresholds), and the three metrics the heat maps show ([`Metric`]).

use crate::sim_trace::Summary;

/// The "works" thresholds (`[works]`): a run that finished running with finite figures and
/// stays within all of them is `ok`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Works {
    /// Largest max |y - y_d| after 2 s, mm (`max_error_mm`, default 10).
    pub max_error_mm: f64,
    /// Largest u total variation after 2 s (`max_u_total_variation`, default none).
    pub max_u_total_variation: Option<f64>,
    /// Largest final |Q_hat - Q| / Q of the four (`max_q_hat_rel_err`, default none).
    pub max_q_hat_rel_err: Option<f64>,
}

impl Works {
    /// What is not ok, in words ("fault, non-finite, max error > 12 mm or u TV > 100").
    pub fn describe_not_ok(&self) -> String {
        let mut parts = vec![format!("max error > {} mm", self.max_error_mm)];
        if let Some(v) = self.max_u_total_variation {
            parts.push(format!("u TV > {v}"));
        }
        if let Some(v) = self.max_q_hat_rel_err {
            parts.push(format!("Q_hat error > {v}"));
        }
        format!("fault, non-finite, {}", parts.join(" or "))
    }
}

impl Default for Works {
    fn default() -> Self {
        Self {
            max_error_mm: 10.0,
            max_u_total_variation: None,
            max_q_hat_rel_err: None,
        }
    }
}

/// A metric of the heat maps (each larger = worse).
#[derive(Debug, Clone, Copy, PartialEq, Eq, PartialOrd, Ord, Hash)]
pub enum Metric {
    /// max |y - y_d| after 2 s, mm.
    MaxError,
    /// Total variation of u after 2 s.
    UTotalVariation,
    /// The largest final |Q_hat - Q| / Q of the four estimates.
    QHatRelErr,
}

impl Metric {
    /// Every metric.
    pub const ALL: [Metric; 3] = [
        Metric::MaxError,
        Metric::UTotalVariation,
        Metric::QHatRelErr,
    ];

    /// The name in the sweep file and in the heat maps' file names.
    pub fn name(self) -> &'static str {
        match self {
            Metric::MaxError => "max_error_mm",
            Metric::UTotalVariation => "u_total_variation",
            Metric::QHatRelErr => "q_hat_rel_err",
        }
    }

    /// The metric of a sweep-file name.
    pub fn from_name(name: &str) -> Option<Self> {
        Self::ALL.into_iter().find(|m| m.name() == name)
    }

    /// A title for plots and tables.
    pub fn title(self) -> &'static str {
        match self {
            Metric::MaxError => "max |y - y_d| after 2 s [mm]",
            Metric::UTotalVariation => "u total variation after 2 s [-]",
            Metric::QHatRelErr => "max final |Q_hat - Q| / Q [-]",
        }
    }

    /// This metric of `metrics`.
    pub fn of(self, metrics: &Metrics) -> f64 {
        match self {
            Metric::MaxError => metrics.max_error_mm,
            Metric::UTotalVariation => metrics.u_total_variation,
            Metric::QHatRelErr => metrics.q_hat_rel_err,
        }
    }
}

/// The figures of one finished run.
#[derive(Debug, Clone, PartialEq)]
pub struct Metrics {
    /// `max_abs_err_mm_after_2s`.
    pub max_error_mm: f64,
    /// `rms_err_mm_after_2s`.
    pub rms_error_mm: f64,
    /// `u_total_variation`.
    pub u_total_variation: f64,
    /// The largest of `q_hat_rel_err_final`.
    pub q_hat_rel_err: f64,
    /// `q_all_within_5pct_ms`: from start until all four estimates stay within 5 %, ms
    /// (`None`: one never does).
    pub q_within_5pct_ms: Option<f64>,
    /// `saturated_fraction`.
    pub saturated_fraction: f64,
    /// `sample_faults`.
    pub sample_faults: u64,
    /// `final_state` ("running" or "fault:<name>").
    pub final_state: String,
}

impl Metrics {
    /// The figures of a run's summary.
    pub fn of(summary: &Summary) -> Self {
        Self {
            max_error_mm: summary.max_abs_err_mm_after_2s,
            rms_error_mm: summary.rms_err_mm_after_2s,
            u_total_variation: summary.u_total_variation,
            // NaN-propagating max: a non-finite estimate must not hide behind a finite one
            q_hat_rel_err: summary.q_hat_rel_err_final.iter().fold(0.0f64, |a, &e| {
                if e.is_nan() || a.is_nan() {
                    f64::NAN
                } else {
                    a.max(e)
                }
            }),
            q_within_5pct_ms: summary.q_all_within_5pct_ms,
            saturated_fraction: summary.saturated_fraction,
            sample_faults: summary.sample_faults,
            final_state: summary.final_state.clone(),
        }
    }

    fn finite(&self) -> bool {
        [
            self.max_error_mm,
            self.rms_error_mm,
            self.u_total_variation,
            self.q_hat_rel_err,
        ]
        .iter()
        .all(|v| v.is_finite())
    }
}

/// Whether a run works.
#[derive(Debug, Clone, PartialEq, Eq)]
pub enum Status {
    /// Finished running, finite, within every threshold.
    Ok,
    /// Finished running, finite, but over the listed thresholds (their metric names).
    OverThreshold(Vec<&'static str>),
    /// The loop faulted (the fault's name).
    Fault(String),
    /// A figure is NaN or infinite.
    NonFinite,
    /// The daemon refuses the point's config (the dotted key).
    Invalid(String),
    /// The simulation panicked.
    Panicked,
}

impl Status {
    /// `ok`, `over-threshold`, `fault:<name>`, `non-finite`, `invalid:<key>`, `panicked`.
    pub fn name(&self) -> String {
        match self {
            Status::Ok => "ok".into(),
            Status::OverThreshold(_) => "over-threshold".into(),
            Status::Fault(name) => format!("fault:{name}"),
            Status::NonFinite => "non-finite".into(),
            Status::Invalid(key) => format!("invalid:{key}"),
            Status::Panicked => "panicked".into(),
        }
    }

    /// [`Status::name`], with the thresholds exceeded in words: `over-threshold (error, u TV)`.
    pub fn describe(&self) -> String {
        match self {
            Status::OverThreshold(names) => {
                let words: Vec<&str> = names
                    .iter()
                    .map(|n| match *n {
                        "max_error_mm" => "error",
                        "max_u_total_variation" => "u TV",
                        "max_q_hat_rel_err" => "Q_hat",
                        other => other,
                    })
                    .collect();
                format!("over-threshold ({})", words.join(", "))
            }
            other => other.name(),
        }
    }

    /// Whether the run works.
    pub fn is_ok(&self) -> bool {
        *self == Status::Ok
    }

    /// The thresholds exceeded, `;`-separated (empty unless over threshold).
    pub fn over(&self) -> String {
        match self {
            Status::OverThreshold(names) => names.join(";"),
            _ => String::new(),
        }
    }

    /// A short mark for a heat-map cell ("" when ok).
    pub fn mark(&self) -> &'static str {
        match self {
            Status::Ok => "",
            Status::OverThreshold(_) => "X over",
            Status::Fault(_) => "X fault",
            Status::NonFinite => "X NaN",
            Status::Invalid(_) => "X invalid",
            Status::Panicked => "X panic",
        }
    }

    /// How bad, for the worst case of several runs (0 = ok).
    pub fn severity(&self) -> u8 {
        match self {
            Status::Ok => 0,
            Status::OverThreshold(_) => 1,
            Status::NonFinite => 2,
            Status::Fault(_) => 3,
            Status::Panicked => 4,
            Status::Invalid(_) => 5,
        }
    }
}

/// One run's result: its figures (none when it did not run) and status.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// The figures, when the run ran.
    pub metrics: Option<Metrics>,
    /// Whether it works.
    pub status: Status,
}

impl Outcome {
    /// Judges a finished run's summary against `works`.
    pub fn judge(summary: &Summary, works: &Works) -> Self {
        let metrics = Metrics::of(summary);
        let status = if let Some(fault) = metrics.final_state.strip_prefix("fault:") {
            Status::Fault(fault.to_string())
        } else if !metrics.finite() {
            Status::NonFinite
        } else {
            let mut over = Vec::new();
            if metrics.max_error_mm > works.max_error_mm {
                over.push("max_error_mm");
            }
            if works
                .max_u_total_variation
                .is_some_and(|limit| metrics.u_total_variation > limit)
            {
                over.push("max_u_total_variation");
            }
            if works
                .max_q_hat_rel_err
                .is_some_and(|limit| metrics.q_hat_rel_err > limit)
            {
                over.push("max_q_hat_rel_err");
            }
            if over.is_empty() {
                Status::Ok
            } else {
                Status::OverThreshold(over)
            }
        };
        Self {
            metrics: Some(metrics),
            status,
        }
    }

    /// This outcome's `metric` as a figure of the controller: NaN when it did not run or the
    /// loop faulted (it stopped controlling; `sweep.csv` still has the raw figures).
    pub fn value(&self, metric: Metric) -> f64 {
        match (&self.status, &self.metrics) {
            (Status::Fault(_) | Status::Invalid(_) | Status::Panicked, _) | (_, None) => f64::NAN,
            (_, Some(m)) => metric.of(m),
        }
    }
}
