//! `pneumad simulate`: the daemon's control loop ([`crate::control_loop::ControlLoop`]) run in
//! simulated time against the plant library, the built-in scenarios of issue 3, the trace and
//! the summary.
//!
//! - [`SimulatedDaq`]: a [`DaqPort`] over [`plant_emulator::Plant`]. `read(k)` first advances
//!   the plant to t_k = k T under the command held since the last write (zero-order hold, as
//!   the DAQ does), then samples it. "exact" mode delivers the true states and the true flows
//!   under the held command; "estimated" mode delivers only the sensor counts of
//!   [`plant_emulator::SensorModel`] (16-bit, noisy, seeded) scaled back to SI.
//! - [`SimulatedClock`](crate::control_loop::SimulatedClock): time jumps to each deadline.
//! - [`scenario`]: the built-in scenarios, `paper-{prop,vsc}-{under50,over50}` with
//!   `-noadapt` and `-estimated` variants: 10 s at 1 ms, y_d = 0.5 + 0.45 sin(2 t), Table 2
//!   gains, Q_hat(0) = 0.5 Q or 1.5 Q.
//! - [`run`]: runs a [`SimulationFile`] to a [`SimulationResult`] (trace rows + [`Summary`]);
//!   [`write_outputs`] writes `trace.csv`, `summary.json`, `config.toml` and the PNG plots.

use std::fmt::Write as _;
use std::io::Write as _;
use std::path::{Path, PathBuf};

use plant_emulator::{Plant, PlantSignals, PlantState, SensorModel};
use pneumatics::model::{FlowMaxima, REFERENCE_FLOW_MAXIMA};
use pneumatics::{LawKind, Measurement, TrueSignals};
use serde::Serialize;

use crate::config::{ConfigError, MeasurementMode, SimulationFile};
use crate::control_loop::{
    ControlLoop, CycleSample, DaqPort, SampleFault, SimulatedClock, ValveCommand,
};

/// Position sensor noise of the estimated-mode scenarios, m (1 sigma; about 1/3 count).
pub const ESTIMATED_POSITION_NOISE_M: f64 = 5e-6;
/// Pressure sensor noise of the estimated-mode scenarios, Pa (1 sigma; about 7 counts,
/// 0.01 % of the 10 bar range).
pub const ESTIMATED_PRESSURE_NOISE_PA: f64 = 100.0;

/// The plant as a DAQ: see the module docs.
pub struct SimulatedDaq {
    plant: Plant,
    state: PlantState,
    sensors: SensorModel,
    mode: MeasurementMode,
    period_s: f64,
    supply_pa: f64,
    /// The command applied since the last write (valve output).
    applied_command: f64,
    /// True signals at the last sampling instant under the held command.
    signals: Option<PlantSignals>,
}

impl SimulatedDaq {
    /// A DAQ over a validated plant config, for loop period `period_s`.
    pub fn new(
        plant_config: plant_emulator::PlantConfig,
        mode: MeasurementMode,
        seed: u64,
        period_s: f64,
    ) -> Result<Self, ConfigError> {
        let plant =
            Plant::new(plant_config).map_err(|e| ConfigError::Parse(format!("[plant]: {e}")))?;
        let state = plant.initial_state();
        let sensors = plant.sensor_model(seed);
        Ok(Self {
            supply_pa: plant_config.cylinder.supply_pressure_pa,
            plant,
            state,
            sensors,
            mode,
            period_s,
            applied_command: 0.0,
            signals: None,
        })
    }

    /// The plant's true state at the last sampling instant.
    pub fn plant_state(&self) -> &PlantState {
        &self.state
    }

    /// The plant's true signals at the last sampling instant (under the held command).
    pub fn plant_signals(&self) -> Option<&PlantSignals> {
        self.signals.as_ref()
    }

    /// The plant.
    pub fn plant(&self) -> &Plant {
        &self.plant
    }

    /// The sensors (e.g. to inject faults).
    pub fn sensors_mut(&mut self) -> &mut SensorModel {
        &mut self.sensors
    }
}

impl DaqPort for SimulatedDaq {
    fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault> {
        let target_s = cycle as f64 * self.period_s;
        let remaining = target_s - self.state.time_s;
        if remaining > 1e-12 {
            self.plant
                .advance(&mut self.state, self.applied_command, remaining);
        }
        self.state.time_s = target_s; // no drift of the float sum of sub-steps
        let signals = self.plant.signals(&self.state, self.applied_command);
        self.signals = Some(signals);
        match self.mode {
            MeasurementMode::Exact => Ok(Measurement {
                position_m: self.state.position_m,
                pressure_1_pa: self.state.p1_pa,
                pressure_2_pa: self.state.p2_pa,
                supply_pressure_pa: self.supply_pa,
                truth: Some(TrueSignals {
                    velocity_mps: self.state.velocity_mps,
                    acceleration_mps2: signals.acceleration_mps2,
                    flow_1_kgps: signals.q1_kgps,
                    flow_2_kgps: signals.q2_kgps,
                }),
            }),
            MeasurementMode::Estimated => {
                let counts = self.sensors.sample(&self.state, self.supply_pa);
                // 0 counts on a pressure channel = 0 Pa absolute: a broken wire, not physics
                if counts.p1 == 0 || counts.p2 == 0 || counts.supply == 0 {
                    return Err(SampleFault::OutOfRange);
                }
                let si = self.sensors.config().counts_to_si(&counts);
                Ok(Measurement {
                    position_m: si.position_m,
                    pressure_1_pa: si.p1_pa,
                    pressure_2_pa: si.p2_pa,
                    supply_pressure_pa: si.supply_pa,
                    truth: None,
                })
            }
        }
    }

    fn write(&mut self, _cycle: u64, command: ValveCommand) {
        self.applied_command = if command.enable && command.command.is_finite() {
            command.command.clamp(-1.0, 1.0)
        } else {
            0.0
        };
    }

    fn safe(&mut self) {
        self.applied_command = 0.0;
    }
}

/// The simulated loop type.
pub type SimulatedLoop = ControlLoop<SimulatedDaq, SimulatedClock>;

/// Builds the simulated loop for a file (plant at its initial state, cycle 0 next).
pub fn build_loop(file: &SimulationFile) -> Result<SimulatedLoop, ConfigError> {
    file.validate()?;
    let daq = SimulatedDaq::new(
        file.plant,
        file.simulation.measurement,
        file.simulation.seed,
        file.daemon.loop_.period_s(),
    )?;
    ControlLoop::new_running(&file.daemon, daq, SimulatedClock::default())
}

// ---- scenarios ------------------------------------------------------------------------------

/// The built-in scenario names, in listing order.
pub const SCENARIOS: [&str; 12] = [
    "paper-prop-under50",
    "paper-prop-over50",
    "paper-vsc-under50",
    "paper-vsc-over50",
    "paper-prop-under50-noadapt",
    "paper-prop-over50-noadapt",
    "paper-vsc-under50-noadapt",
    "paper-vsc-over50-noadapt",
    "paper-prop-under50-estimated",
    "paper-prop-over50-estimated",
    "paper-vsc-under50-estimated",
    "paper-vsc-over50-estimated",
];

/// The config of a built-in scenario, or `None` for an unknown name.
///
/// `paper-{law}-{init}[-variant]`: law `prop` (eq. 14) or `vsc` (eqs. 15-16), Table 2 gains;
/// `under50`: Q_hat(0) = 0.5 Q, `over50`: 1.5 Q (Q = the reference valve, MODEL.md); adaptation
/// on unless `-noadapt`; measurement "exact" unless `-estimated` (then sensor noise
/// [`ESTIMATED_POSITION_NOISE_M`], [`ESTIMATED_PRESSURE_NOISE_PA`] on top of 16-bit quantization).
pub fn scenario(name: &str) -> Option<SimulationFile> {
    if !SCENARIOS.contains(&name) {
        return None;
    }
    let mut parts = name.split('-').skip(1);
    let law = match parts.next()? {
        "prop" => LawKind::Proportional,
        "vsc" => LawKind::VariableStructure,
        _ => return None,
    };
    let scale = match parts.next()? {
        "under50" => 0.5,
        "over50" => 1.5,
        _ => return None,
    };
    let variant = parts.next();
    let mut file = SimulationFile::default();
    file.daemon.controller.law = law;
    file.daemon.trajectory = pneumatics::TrajectoryConfig::default(); // 0.5 + 0.45 sin(2 t)
    for (q0, q) in file
        .daemon
        .adaptation
        .initial_q_hat_kgps
        .iter_mut()
        .zip(REFERENCE_FLOW_MAXIMA)
    {
        *q0 = scale * q;
    }
    match variant {
        None => {}
        Some("noadapt") => file.daemon.adaptation.enabled = false,
        Some("estimated") => {
            file.simulation.measurement = MeasurementMode::Estimated;
            file.plant.sensors.position_noise_m = ESTIMATED_POSITION_NOISE_M;
            file.plant.sensors.pressure_noise_pa = ESTIMATED_PRESSURE_NOISE_PA;
        }
        Some(_) => return None,
    }
    Some(file)
}

// ---- running and the trace ------------------------------------------------------------------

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
}

/// Runs a simulation file for its `[simulation] duration_s`; `name` labels the summary.
pub fn run(file: &SimulationFile, name: &str) -> Result<SimulationResult, ConfigError> {
    let mut lp = build_loop(file)?;
    let period_s = file.daemon.loop_.period_s();
    let cycles = (file.simulation.duration_s / period_s).round() as u64 + 1;
    let mut rows = Vec::with_capacity(cycles as usize);
    for _ in 0..cycles {
        let sample = lp.run_cycle();
        rows.push(trace_row(&lp, sample));
    }
    let summary = summarize(&rows, file, name, lp.controller().law());
    Ok(SimulationResult { rows, summary })
}

/// The trace row of a sample just produced by `lp`.
pub fn trace_row(lp: &SimulatedLoop, sample: CycleSample) -> TraceRow {
    let daq = lp.daq();
    let st = daq.plant_state();
    let sig = daq.plant_signals().copied();
    TraceRow {
        sample,
        true_position_m: st.position_m,
        true_velocity_mps: st.velocity_mps,
        true_acceleration_mps2: sig.map_or(0.0, |s| s.acceleration_mps2),
        true_pressures_pa: (st.p1_pa, st.p2_pa),
        friction_n: sig.map_or(0.0, |s| s.friction_n),
        true_regressors: sig.map_or([0.0; 4], |s| s.regressors),
        true_q_kgps: sig.map_or(REFERENCE_FLOW_MAXIMA, |s| s.flow_maxima),
    }
}

fn summarize(rows: &[TraceRow], file: &SimulationFile, name: &str, law: LawKind) -> Summary {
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
        final_state: last.map_or("running".to_string(), |r| {
            if r.sample.state == shm_schema::MachineState::Fault {
                format!(
                    "fault:{}",
                    crate::control_loop::first_fault_name(r.sample.faults)
                )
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

fn write_file(path: &Path, bytes: &[u8]) -> Result<(), OutputError> {
    let io = |source| OutputError::Io {
        path: path.to_path_buf(),
        source,
    };
    let mut f = std::fs::File::create(path).map_err(io)?;
    f.write_all(bytes).map_err(io)?;
    Ok(())
}

/// Writes `trace.csv`, `summary.json`, `config.toml` (every key the run used) and the PNG plots
/// into `dir` (created if missing). Returns the files written.
pub fn write_outputs(
    result: &SimulationResult,
    file: &SimulationFile,
    dir: &Path,
) -> Result<Vec<PathBuf>, OutputError> {
    std::fs::create_dir_all(dir).map_err(|source| OutputError::Io {
        path: dir.to_path_buf(),
        source,
    })?;
    let mut written = Vec::new();
    let trace = dir.join("trace.csv");
    write_file(&trace, trace_csv(&result.rows).as_bytes())?;
    written.push(trace);
    let summary = dir.join("summary.json");
    let json = serde_json::to_string_pretty(&result.summary).map_err(|e| OutputError::Io {
        path: summary.clone(),
        source: std::io::Error::other(e),
    })?;
    write_file(&summary, format!("{json}\n").as_bytes())?;
    written.push(summary);
    let config = dir.join("config.toml");
    write_file(&config, file.to_toml_string().as_bytes())?;
    written.push(config);
    written.extend(crate::plots::write_plots(
        dir,
        &result.rows,
        &result.summary,
    )?);
    Ok(written)
}
