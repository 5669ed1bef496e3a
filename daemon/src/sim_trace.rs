//! The trace and summary of `pneumad simulate` as plain data, shared by the runner
//! ([`crate::sim`]) and the figures ([`crate::plots`]): one [`TraceRow`] per cycle, the
//! figures of merit ([`Summary`], `summary.json`, computed by [`summarize`]), the CSV text of
//! the trace ([`trace_csv`], `trace.csv`) and the error of writing them ([`OutputError`]).

use std::fmt::Write as _;
use std::path::PathBuf;

use pneumatics::model::FlowMaxima;
use pneumatics::LawKind;
use serde::Serialize;

use crate::config::SimulationFile;
use crate::control_loop::first_fault_name;
use crate::port::{CycleSample, SampleFault};

/// One row of `trace.csv`: the cycle's sample plus the plant's truth. Plain data.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct TraceRow {
    /// The loop's sample of this cycle.
    pub sample: CycleSample,
    /// True plant position, m.
    pub true_position_m: f64,
    /// True velocity, m/s.
    pub true_velocity_mps: f64,
    /// True acceleration, m/s^2.
    pub true_acceleration_mps2: f64,
    /// True chamber pressures, Pa.
    pub true_pressures_pa: (f64, f64),
    /// LuGre friction force, N.
    pub friction_n: f64,
    /// True regressors f_i^j at the sample (under the held command).
    pub true_regressors: [f64; 4],
    /// True flow maxima Q, kg/s.
    pub true_q_kgps: FlowMaxima,
}

/// The run's results.
#[derive(Debug, Clone)]
pub struct SimulationResult {
    /// One row per cycle.
    pub rows: Vec<TraceRow>,
    /// Figures of merit.
    pub summary: Summary,
}

/// Figures of merit of one run (`summary.json`).
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct Summary {
    /// Scenario name (or the config file's name).
    pub scenario: String,
    /// Law at the end ("prop" / "vsc").
    pub law: String,
    /// "exact" or "estimated".
    pub measurement: String,
    /// Adaptation enabled.
    pub adaptation: bool,
    /// Simulated duration, s.
    pub duration_s: f64,
    /// Cycles run.
    pub cycles: u64,
    /// Loop period, us.
    pub period_us: u32,
    /// max |y - y_d| for t >= 2 s, mm (true position).
    pub max_abs_err_mm_after_2s: f64,
    /// rms of y - y_d for t >= 2 s, mm.
    pub rms_err_mm_after_2s: f64,
    /// max |y - y_d| over the whole run, mm.
    pub max_abs_err_mm: f64,
    /// sum of |u_k - u_{k-1}| over cycles with t >= 2 s (both samples), dimensionless.
    pub u_total_variation: f64,
    /// |Q_hat - Q| / Q at the end, per estimate `[Q1^1 Q1^2 Q2^1 Q2^2]`.
    pub q_hat_rel_err_final: [f64; 4],
    /// Time of each estimate's first excitation (its f_i^j first non-zero), ms.
    pub q_first_excitation_ms: [Option<f64>; 4],
    /// Per estimate: from first excitation until |Q_hat - Q|/Q stays <= 1 %, ms (null: never).
    pub q_converge_each_ms: [Option<f64>; 4],
    /// The largest of `q_converge_each_ms` (null if one never converges).
    pub q_converge_ms: Option<f64>,
    /// From start until all four stay <= 1 %, ms (null if one never does).
    pub q_all_converged_ms: Option<f64>,
    /// From start until all four stay <= 5 %, ms (null if one never does).
    pub q_all_within_5pct_ms: Option<f64>,
    /// Fraction of cycles whose inversion saturated.
    pub saturated_fraction: f64,
    /// Cycles whose sample failed.
    pub sample_faults: u64,
    /// Loop state at the end ("running" or the fault).
    pub final_state: String,
    /// Point-to-point trajectories: overshoot, settling time to ±1 mm, steady-state error and
    /// stick-slip of the worst move and of each ([`crate::positioning`]); null for other
    /// trajectories.
    pub positioning: Option<crate::positioning::PositioningSummary>,
}

/// The figures of merit of a run's rows; `name` labels the summary, `law` is the law at the end.
pub fn summarize(rows: &[TraceRow], file: &SimulationFile, name: &str, law: LawKind) -> Summary {
    let mut max_after = 0.0f64;
    let mut max_all = 0.0f64;
    let mut sq_sum = 0.0;
    let mut n_after = 0u64;
    let mut tv = 0.0;
    let mut saturated = 0u64;
    let mut faults = 0u64;
    let mut first_excitation: [Option<f64>; 4] = [None; 4];
    // time of the first sample after which the estimate stays within 1 % / 5 %
    let mut settled_1pct: [Option<f64>; 4] = [Some(0.0); 4];
    let mut settled_5pct: [Option<f64>; 4] = [Some(0.0); 4];
    let mut prev_u: Option<(f64, f64)> = None;
    for row in rows {
        let s = &row.sample;
        let t = s.time_s;
        let err_mm = (row.true_position_m - s.reference.position_m) * 1e3;
        max_all = max_all.max(err_mm.abs());
        let u = s.command.command;
        if t >= 2.0 - 1e-9 {
            max_after = max_after.max(err_mm.abs());
            sq_sum += err_mm * err_mm;
            n_after += 1;
            if let Some((tp, up)) = prev_u {
                if tp >= 2.0 - 1e-9 {
                    tv += (u - up).abs();
                }
            }
        }
        prev_u = Some((t, u));
        saturated += u64::from(s.output.saturated);
        faults += u64::from(s.sample_fault.is_some());
        for i in 0..4 {
            if first_excitation[i].is_none() && row.true_regressors[i] != 0.0 {
                first_excitation[i] = Some(t);
            }
            let rel = ((s.output.q_hat_kgps[i] - row.true_q_kgps[i]) / row.true_q_kgps[i]).abs();
            if rel > 0.01 {
                settled_1pct[i] = None;
            } else if settled_1pct[i].is_none() {
                settled_1pct[i] = Some(t);
            }
            if rel > 0.05 {
                settled_5pct[i] = None;
            } else if settled_5pct[i].is_none() {
                settled_5pct[i] = Some(t);
            }
        }
    }
    let last = rows.last();
    let rel_final = last.map_or([0.0; 4], |r| {
        std::array::from_fn(|i| {
            ((r.sample.output.q_hat_kgps[i] - r.true_q_kgps[i]) / r.true_q_kgps[i]).abs()
        })
    });
    let converge_each: [Option<f64>; 4] =
        std::array::from_fn(|i| match (settled_1pct[i], first_excitation[i]) {
            (Some(settled), Some(first)) => {
                Some(((settled - first).max(0.0) * 1e3 * 1e6).round() / 1e6)
            }
            (Some(_), None) => Some(0.0),
            (None, _) => None,
        });
    let all = |v: &[Option<f64>; 4]| -> Option<f64> {
        v.iter().try_fold(0.0f64, |acc, x| x.map(|x| acc.max(x)))
    };
    let ms = |v: Option<f64>| v.map(|t| (t * 1e3 * 1e6).round() / 1e6);
    let first_ms = first_excitation.map(ms);
    Summary {
        scenario: name.to_string(),
        law: law.short_name().to_string(),
        measurement: file.simulation.measurement.name().to_string(),
        adaptation: file.daemon.adaptation.enabled,
        duration_s: file.simulation.duration_s,
        cycles: rows.len() as u64,
        period_us: file.daemon.loop_.period_us,
        max_abs_err_mm_after_2s: max_after,
        rms_err_mm_after_2s: if n_after > 0 {
            (sq_sum / n_after as f64).sqrt()
        } else {
            0.0
        },
        max_abs_err_mm: max_all,
        u_total_variation: tv,
        q_hat_rel_err_final: rel_final,
        q_first_excitation_ms: first_ms,
        q_converge_each_ms: converge_each,
        q_converge_ms: all(&converge_each),
        q_all_converged_ms: ms(all(&settled_1pct)),
        q_all_within_5pct_ms: ms(all(&settled_5pct)),
        saturated_fraction: if rows.is_empty() {
            0.0
        } else {
            saturated as f64 / rows.len() as f64
        },
        sample_faults: faults,
        positioning: pneumatics::Trajectory::from_config(&file.daemon.trajectory)
            .ok()
            .and_then(|trajectory| {
                let samples: Vec<crate::positioning::MotionSample> = rows
                    .iter()
                    .map(|row| crate::positioning::MotionSample {
                        time_s: row.sample.time_s,
                        position_m: row.true_position_m,
                        velocity_mps: row.true_velocity_mps,
                    })
                    .collect();
                crate::positioning::positioning(&samples, &trajectory)
            }),
        final_state: last.map_or("running".to_string(), |r| {
            if r.sample.state == shm_schema::MachineState::Fault {
                format!("fault:{}", first_fault_name(r.sample.faults))
            } else {
                r.sample.state.name().to_ascii_lowercase()
            }
        }),
    }
}

/// The CSV header of `trace.csv` (units in the names).
pub const TRACE_HEADER: &str =
    "t_s,y_d_m,y_m,error_mm,y_measured_m,velocity_mps,velocity_used_mps,\
acceleration_mps2,acceleration_used_mps2,u_hat_pa_per_s,u_hat_achieved_pa_per_s,u,saturated,\
p1_pa,p2_pa,p_delta_d_pa,p_delta_pa,friction_n,\
q_hat_q1_fill_kgps,q_hat_q1_exh_kgps,q_hat_q2_fill_kgps,q_hat_q2_exh_kgps,\
q_q1_fill_kgps,q_q1_exh_kgps,q_q2_fill_kgps,q_q2_exh_kgps,\
f_q1_fill,f_q1_exh,f_q2_fill,f_q2_exh,law,law_weight,state,sample_fault";

/// Formats the trace as CSV text (deterministic: shortest round-trip float formatting).
pub fn trace_csv(rows: &[TraceRow]) -> String {
    let mut out = String::with_capacity(rows.len() * 400 + TRACE_HEADER.len() + 1);
    out.push_str(TRACE_HEADER);
    out.push('\n');
    for r in rows {
        let s = &r.sample;
        let o = &s.output;
        let _ = write!(
            out,
            "{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{},{}",
            s.time_s,
            s.reference.position_m,
            r.true_position_m,
            (r.true_position_m - s.reference.position_m) * 1e3,
            s.measurement.position_m,
            r.true_velocity_mps,
            o.velocity_mps,
            r.true_acceleration_mps2,
            o.acceleration_mps2,
            o.u_hat_desired_pa_per_s,
            o.u_hat_achieved_pa_per_s,
            s.command.command,
            u8::from(o.saturated),
            r.true_pressures_pa.0,
            r.true_pressures_pa.1,
            o.mechanical.p_delta_desired_pa,
            o.p_delta_pa,
            r.friction_n,
        );
        for q in o
            .q_hat_kgps
            .iter()
            .chain(r.true_q_kgps.iter())
            .chain(r.true_regressors.iter())
        {
            let _ = write!(out, ",{q}");
        }
        let _ = writeln!(
            out,
            ",{},{},{},{}",
            o.law.short_name(),
            o.law_weight,
            s.state as u32,
            s.sample_fault.map_or("", |f| match f {
                SampleFault::Timeout => "timeout",
                SampleFault::Corrupt => "corrupt",
                SampleFault::OutOfRange => "out_of_range",
            })
        );
    }
    out
}

/// A failure writing the outputs.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// A file could not be written.
    #[error("writing {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// A plot could not be drawn.
    #[error("plotting {path}: {message}")]
    Plot {
        /// The file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
}

/// Creates the output directory `dir` (and its parents) if missing.
pub(crate) fn create_dir(dir: &std::path::Path) -> Result<(), OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
        path: dir.to_path_buf(),
        source,
    })
}

/// Writes `bytes` to `path` (the files of `pneumad simulate`, `replay` and `--sweep`).
pub(crate) fn write_file(path: &std::path::Path, bytes: &[u8]) -> Result<(), OutputError> {
    std::fs::write(path, bytes).map_err(|source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    })
}
