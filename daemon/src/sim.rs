//! `pneumad simulate`: the daemon's control loop ([`crate::control_loop::ControlLoop`]) run in
//! simulated time against the plant library, on the built-in scenarios of the paper
//! (docs/model.md#paper-scenarios) or a config file, to a trace and a summary on disk.
//!
//! - [`SimulatedDaq`]: a [`DaqPort`] over [`plant_emulator::Plant`]. `read(k)` first advances
//!   the plant to t_k = k T under the command held since the last write (zero-order hold, as
//!   the DAQ does), then samples it. "exact" mode delivers the true states and the true flows
//!   under the held command; "estimated" mode delivers only the sensor counts of
//!   [`plant_emulator::SensorModel`] (16-bit, noisy, seeded) scaled back to SI.
//! - [`SimulatedClock`]: time jumps to each deadline.
//! - [`scenario`]: the built-in scenarios, `paper-{prop,vsc}-{under50,over50}` with
//!   `-noadapt` and `-estimated` variants: 10 s at 1 ms, y_d = 0.5 + 0.45 sin(2 t), Table 2
//!   gains, Q_hat(0) = 0.5 Q or 1.5 Q; and the variations beyond the paper (noise, friction
//!   and mass doubled, the quiet valve, friction adaptation).
//! - [`run`]: runs a [`SimulationFile`] to a [`SimulationResult`] (trace rows + [`Summary`],
//!   both in [`crate::sim_trace`], re-exported here); [`write_outputs`] writes `trace.csv`,
//!   `summary.json`, `config.toml` and the PNG plots ([`crate::plots`]).

use std::path::{Path, PathBuf};

use plant_emulator::{Plant, PlantSignals, PlantState, SensorModel};
use pneumatics::model::REFERENCE_FLOW_MAXIMA;
use pneumatics::{LawKind, Measurement, TrueSignals};

use crate::clock::SimulatedClock;
use crate::config::{ConfigError, MeasurementMode, SimulationFile};
use crate::control_loop::ControlLoop;
use crate::port::{CycleSample, DaqPort, SampleFault, ValveCommand};
use crate::sim_trace::{summarize, write_file};
// The trace and summary types, at their old paths (`sim::Summary`, `sim::trace_csv`, ...).
pub use crate::sim_trace::{
    trace_csv, OutputError, SimulationResult, Summary, TraceRow, TRACE_HEADER,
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

    /// Puts the plant into `state` (a what-if that starts mid-run, [`crate::replay`]).
    pub fn set_plant_state(&mut self, state: PlantState) {
        self.state = state;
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

/// The paper's built-in scenarios, in listing order (docs/model.md#paper-scenarios).
pub const PAPER_SCENARIOS: [&str; 12] = [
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

/// Every built-in scenario, in listing order: the paper's, then the variations beyond it
/// (docs/model.md#beyond-the-paper): sensor noise doubled (`-noise2x`, and with the quiet
/// valve `-noise2x-quiet`), plant friction doubled (`-friction2x`, and adapted
/// `-friction2x-adaptive`), the nominal plant with friction adaptation (`-friction`) and
/// the plant's mass doubled (`-mass2x`).
pub const SCENARIOS: [&str; 28] = concat(PAPER_SCENARIOS, BEYOND_PAPER_SCENARIOS);

/// The variations beyond the paper, in listing order.
pub const BEYOND_PAPER_SCENARIOS: [&str; 16] = [
    "paper-prop-under50-noise2x",
    "paper-vsc-under50-noise2x",
    "paper-prop-under50-noise2x-quiet",
    "paper-vsc-under50-noise2x-quiet",
    "paper-prop-under50-friction",
    "paper-vsc-under50-friction",
    "paper-prop-under50-friction2x",
    "paper-vsc-under50-friction2x",
    "paper-prop-under50-friction2x-adaptive",
    "paper-vsc-under50-friction2x-adaptive",
    "paper-prop-under50-mass2x",
    "paper-vsc-under50-mass2x",
    "paper-prop-under50-mass6x",
    "paper-vsc-under50-mass6x",
    "paper-prop-under50-mass6x-adaptive",
    "paper-vsc-under50-mass6x-adaptive",
];

/// `a` then `b`, in a constant.
const fn concat<const A: usize, const B: usize, const C: usize>(
    a: [&'static str; A],
    b: [&'static str; B],
) -> [&'static str; C] {
    assert!(A + B == C);
    let mut out = [""; C];
    let mut i = 0;
    while i < A {
        out[i] = a[i];
        i += 1;
    }
    while i < C {
        out[i] = b[i - A];
        i += 1;
    }
    out
}

/// The quiet valve (docs/model.md#quiet-valve): the estimator settings that keep the valve
/// command quiet under sensor noise, with friction compensation so that the motion observer
/// can run at a lower bandwidth. Applied by the `-quiet` scenarios; a config file sets the
/// same keys (daemon/pneumad.example.toml).
pub fn apply_quiet_valve(file: &mut SimulationFile) {
    let estimator = &mut file.daemon.estimator;
    estimator.pressure_observer_bandwidth_rad_s = QUIET_PRESSURE_OBSERVER_RAD_S;
    estimator.observer_bandwidth_rad_s = QUIET_OBSERVER_RAD_S;
    estimator.law_position = pneumatics::LawPosition::Estimated;
    file.daemon.adaptation.friction.enabled = true;
}

/// `[estimator] pressure_observer_bandwidth_rad_s` of the quiet valve, rad/s.
pub const QUIET_PRESSURE_OBSERVER_RAD_S: f64 = 50.0;
/// `[estimator] observer_bandwidth_rad_s` of the quiet valve, rad/s (the default is 100).
pub const QUIET_OBSERVER_RAD_S: f64 = 70.0;

/// The config of a built-in scenario, or `None` for an unknown name.
///
/// `paper-{law}-{init}[-variant]`: law `prop` (eq. 14) or `vsc` (eqs. 15-16), Table 2 gains;
/// `under50`: Q_hat(0) = 0.5 Q, `over50`: 1.5 Q (Q = the reference valve, docs/model.md#reference-plant); adaptation
/// on unless `-noadapt`; measurement "exact" unless `-estimated` (then sensor noise
/// [`ESTIMATED_POSITION_NOISE_M`], [`ESTIMATED_PRESSURE_NOISE_PA`] on top of 16-bit
/// quantization). The variations beyond the paper:
/// - `-noise2x`: estimated, with twice that noise (10 um, 200 Pa); `-noise2x-quiet`: the same
///   with [`apply_quiet_valve`];
/// - `-friction`: exact, friction adaptation on (`[adaptation.friction]`);
/// - `-friction2x`: exact, the plant's Coulomb, static and viscous friction doubled (20 N,
///   30 N, 56 N s/m) and unknown to the controller; `-friction2x-adaptive`: with friction
///   adaptation;
/// - `-mass2x`: exact, the plant's moving mass 3 kg while the controller assumes 1.5 kg;
///   `-mass6x`: the same with 9 kg; `-mass6x-adaptive`: with friction and mass adaptation
///   (`[adaptation.friction]`, `[adaptation.mass]`).
pub fn scenario(name: &str) -> Option<SimulationFile> {
    if !SCENARIOS.contains(&name) {
        return None;
    }
    let mut parts = name.splitn(4, '-').skip(1);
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
    let estimated = |file: &mut SimulationFile, noise_scale: f64| {
        file.simulation.measurement = MeasurementMode::Estimated;
        file.plant.sensors.position_noise_m = noise_scale * ESTIMATED_POSITION_NOISE_M;
        file.plant.sensors.pressure_noise_pa = noise_scale * ESTIMATED_PRESSURE_NOISE_PA;
    };
    let double_friction = |file: &mut SimulationFile| {
        let friction = &mut file.plant.friction;
        friction.coulomb_n *= 2.0;
        friction.static_n *= 2.0;
        friction.sigma2_ns_per_m *= 2.0;
    };
    match variant {
        None => {}
        Some("noadapt") => file.daemon.adaptation.enabled = false,
        Some("estimated") => estimated(&mut file, 1.0),
        Some("noise2x") => estimated(&mut file, 2.0),
        Some("noise2x-quiet") => {
            estimated(&mut file, 2.0);
            apply_quiet_valve(&mut file);
        }
        Some("friction") => file.daemon.adaptation.friction.enabled = true,
        Some("friction2x") => double_friction(&mut file),
        Some("friction2x-adaptive") => {
            double_friction(&mut file);
            file.daemon.adaptation.friction.enabled = true;
        }
        Some("mass2x") => file.plant.cylinder.mass_kg *= 2.0,
        Some("mass6x") => file.plant.cylinder.mass_kg *= 6.0,
        Some("mass6x-adaptive") => {
            file.plant.cylinder.mass_kg *= 6.0;
            file.daemon.adaptation.friction.enabled = true;
            file.daemon.adaptation.mass.enabled = true;
        }
        Some(_) => return None,
    }
    Some(file)
}

// ---- running and the trace ------------------------------------------------------------------

/// Runs a simulation file for its `[simulation] duration_s`; `name` labels the summary.
pub fn run(file: &SimulationFile, name: &str) -> Result<SimulationResult, ConfigError> {
    run_observed(file, name, |_, _, _| {})
}

/// [`run`], with `observe` called after every cycle with the loop, the cycle's sample and the
/// number of cycles run before it (a replay log's recorder, [`crate::replay::capture`]).
pub fn run_observed(
    file: &SimulationFile,
    name: &str,
    mut observe: impl FnMut(&SimulatedLoop, &CycleSample, u64),
) -> Result<SimulationResult, ConfigError> {
    let mut lp = build_loop(file)?;
    let period_s = file.daemon.loop_.period_s();
    let cycles = (file.simulation.duration_s / period_s).round() as u64 + 1;
    let mut rows = Vec::with_capacity(cycles as usize);
    for sequence in 0..cycles {
        let sample = lp.run_cycle();
        observe(&lp, &sample, sequence);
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

/// Writes `trace.csv`, `summary.json`, `config.toml` (every key the run used) and the PNG plots
/// into `dir` (created if missing). Returns the files written.
pub fn write_outputs(
    result: &SimulationResult,
    file: &SimulationFile,
    dir: &Path,
) -> Result<Vec<PathBuf>, OutputError> {
    crate::sim_trace::create_dir(dir)?;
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
