//! `pneumad replay --closed-loop`: the what-if that needs a plant. The log's keyframe, its
//! operator commands (after the cycles they followed) and its DAQ health and sample validity
//! (so the state machine arms, holds and faults on the recorded cycles) drive the loop, but
//! the measurement comes from the plant library ([`crate::sim::SimulatedDaq`], the model the
//! emulator runs) under the replayed commands: a changed gain shows its effect on tracking.
//! This is a simulation, not the rig; the summary says so.

use std::time::Instant;

use plant_emulator::PlantConfig;
use pneumatics::Measurement;
use serde::Serialize;

use super::engine::{apply_overrides, replay_cycle, resume_with, ReplayError};
use super::log::RunLog;
use super::port::{RecordedInputs, ReplayClock};
use super::record::{cycle_inputs, keyframe_config};
use crate::config::MeasurementMode;
use crate::control_loop::ControlLoop;
use crate::port::{CycleInputs, DaqHealth, DaqPort, SampleFault, ValveCommand};
use crate::service::state_sample;
use crate::sim::SimulatedDaq;

/// The plant's measurement, with the recorded cycle's validity, health and sample time.
pub struct ClosedLoopDaq {
    plant: SimulatedDaq,
    recorded: CycleInputs,
}

impl RecordedInputs for ClosedLoopDaq {
    fn load(&mut self, recorded: CycleInputs) {
        self.recorded = recorded;
    }
}

impl ClosedLoopDaq {
    /// The plant.
    pub fn plant(&self) -> &SimulatedDaq {
        &self.plant
    }
}

impl DaqPort for ClosedLoopDaq {
    fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault> {
        // the plant moves on whether or not the recorded sample was good
        let measured = self.plant.read(cycle);
        self.recorded.read.and(measured)
    }

    fn write(&mut self, cycle: u64, command: ValveCommand) {
        self.plant.write(cycle, command);
    }

    fn safe(&mut self) {
        self.plant.safe();
    }

    fn health(&self) -> DaqHealth {
        self.recorded.health
    }
}

/// What the closed-loop what-if takes besides the log.
#[derive(Debug, Clone, Default)]
pub struct ClosedLoopOptions {
    /// The plant (default: the reference plant the emulator runs by default).
    pub plant: PlantConfig,
    /// Seed of the plant's sensor noise.
    pub seed: u64,
    /// Last cycle simulated.
    pub to_cycle: Option<u64>,
    /// `KEY=VALUE` config overrides, as for the open-loop replay.
    pub overrides: Vec<String>,
}

/// One simulated cycle against the recorded one.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClosedLoopRow {
    /// The `state` sample's cycle.
    pub cycle: u64,
    /// Loop time, s.
    pub t_s: f64,
    /// The reference, m.
    pub y_d_m: f64,
    /// The recorded position, m (NaN without a recorded state).
    pub y_recorded_m: f64,
    /// The simulated plant's measured position, m.
    pub y_simulated_m: f64,
    /// The recorded valve command (NaN without a recorded state).
    pub u_recorded: f64,
    /// The simulated loop's valve command.
    pub u_simulated: f64,
    /// The simulated loop's machine state code.
    pub state: u32,
}

/// `summary.json` of a closed-loop what-if.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ClosedLoopSummary {
    /// Always "simulation": the plant library, not the rig.
    pub kind: String,
    /// The keyframe the simulation started at.
    pub keyframe_cycle: u64,
    /// Cycles simulated.
    pub cycles: u64,
    /// Cycles in Running compared (before the recorded fault).
    pub running_cycles: u64,
    /// The recorded run's first cycle in Fault: positions are compared before it (after it the
    /// recorded DAQ holds its safe state, which the what-if's loop sees as its DAQ's health).
    pub recorded_fault_cycle: Option<u64>,
    /// Largest |y_simulated - y_recorded| over the Running cycles before the recorded fault, m.
    pub max_abs_y_diff_m: f64,
    /// RMS of it, m.
    pub rms_y_diff_m: f64,
    /// Largest |y - y_d| of the recorded run after 2 s of Running
    /// ([`crate::stats::TRACKING_WINDOW_START_S`]), m.
    pub max_abs_tracking_error_recorded_m: f64,
    /// Largest |y - y_d| of the simulation after 2 s of Running, m.
    pub max_abs_tracking_error_simulated_m: f64,
    /// Faults the simulated loop latched (names).
    pub faults: Vec<String>,
    /// The overrides applied.
    pub overrides: Vec<String>,
    /// What this is.
    pub note: String,
    /// Wall time, s.
    pub wall_s: f64,
}

/// A what-if's rows and summary.
#[derive(Debug, Clone)]
pub struct ClosedLoop {
    /// One row per simulated cycle.
    pub rows: Vec<ClosedLoopRow>,
    /// The summary.
    pub summary: ClosedLoopSummary,
}

#[derive(serde::Deserialize)]
struct Recorded {
    y: Option<f64>,
    u: Option<f64>,
    machine_state: u32,
}

/// Runs the closed-loop what-if of `log` (from its first keyframe).
pub fn closed_loop(log: &RunLog, options: &ClosedLoopOptions) -> Result<ClosedLoop, ReplayError> {
    let keyframe = log.start_keyframe(None);
    let recorded_config = keyframe_config(keyframe.config_toml.as_bytes())?;
    let config = apply_overrides(&keyframe.config_toml, &options.overrides)?;
    let period_s = config.loop_.period_s();
    let mut plant = SimulatedDaq::new(
        options.plant,
        MeasurementMode::Estimated,
        options.seed,
        period_s,
    )?;
    let mut start = *plant.plant_state();
    start.time_s = keyframe.next_cycle as f64 * period_s;
    plant.set_plant_state(start);
    let daq = ClosedLoopDaq {
        plant,
        recorded: cycle_inputs(&shm_schema::LoopInput::default())?,
    };
    let (mut control, _note): (ControlLoop<ClosedLoopDaq, ReplayClock>, String) =
        resume_with(keyframe, &recorded_config, &config, daq)?;
    let period_ns = u64::from(config.loop_.period_us) * 1000;

    let started = Instant::now();
    let mut rows = Vec::new();
    let mut sequence = keyframe.sequence;
    let (mut diff_sq, mut max_diff, mut running) = (0.0f64, 0.0f64, 0u64);
    let (mut max_err_recorded, mut max_err_simulated) = (0.0f64, 0.0f64);
    let mut recorded_fault_cycle = None;
    while let Some(input) = log.inputs.get(&sequence) {
        if options.to_cycle.is_some_and(|to| sequence > to) {
            break;
        }
        let cycle = replay_cycle(&mut control, sequence, input)?;
        let sample = cycle.ring.sample;
        let state = state_sample(&cycle.ring, keyframe.origin_ns, period_ns);
        let recorded: Option<Recorded> = log
            .states
            .get(&sequence)
            .and_then(|bytes| serde_json::from_slice(bytes).ok());
        let y_recorded = recorded.as_ref().and_then(|r| r.y).unwrap_or(f64::NAN);
        if recorded_fault_cycle.is_none()
            && recorded
                .as_ref()
                .is_some_and(|r| r.machine_state == shm_schema::MachineState::Fault as u32)
        {
            recorded_fault_cycle = Some(sequence);
        }
        let is_running = sample.state == shm_schema::MachineState::Running;
        if is_running && y_recorded.is_finite() && recorded_fault_cycle.is_none() {
            let diff = state.y - y_recorded;
            running += 1;
            diff_sq += diff * diff;
            max_diff = max_diff.max(diff.abs());
            if sample.run_time_s >= crate::stats::TRACKING_WINDOW_START_S {
                max_err_recorded = max_err_recorded.max((y_recorded - state.y_d).abs());
                max_err_simulated = max_err_simulated.max((state.y - state.y_d).abs());
            }
        }
        rows.push(ClosedLoopRow {
            cycle: sequence,
            t_s: state.t_s,
            y_d_m: state.y_d,
            y_recorded_m: y_recorded,
            y_simulated_m: state.y,
            u_recorded: recorded.as_ref().and_then(|r| r.u).unwrap_or(f64::NAN),
            u_simulated: state.u,
            state: state.machine_state,
        });
        sequence += 1;
    }
    let rms = if running > 0 {
        (diff_sq / running as f64).sqrt()
    } else {
        0.0
    };
    let summary = ClosedLoopSummary {
        kind: "simulation".into(),
        keyframe_cycle: keyframe.sequence,
        cycles: rows.len() as u64,
        running_cycles: running,
        recorded_fault_cycle,
        max_abs_y_diff_m: max_diff,
        rms_y_diff_m: rms,
        max_abs_tracking_error_recorded_m: max_err_recorded,
        max_abs_tracking_error_simulated_m: max_err_simulated,
        faults: control.faults().names(),
        overrides: options.overrides.clone(),
        note: "a simulation, not the rig: the recorded keyframe, operator commands, DAQ health and sample validity drive the loop; the positions and pressures come from the plant library under the simulated loop's commands (the plant starts at rest at its configured initial state, sampled on the nominal grid k T)".into(),
        wall_s: started.elapsed().as_secs_f64(),
    };
    Ok(ClosedLoop { rows, summary })
}
