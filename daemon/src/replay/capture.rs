//! A run's replay log built in process, encoded exactly as the service thread publishes it and
//! `pneuma-logger record` writes it (the `state` sample's JSON bytes, the `inputs` record, the
//! keyframe message): for tests, and for `pneumad simulate --mcap` ([`record_simulation`],
//! [`write_mcap`]: the MCAP `pneuma-logger record` would have written, same channels).

use crate::config::DaemonConfig;
use crate::control_loop::LoopState;
use crate::service::{state_sample, RingSample};

use super::log::RunLog;
use super::record::{config_text, keyframe, loop_input, KeyframeError};
use crate::rings::KeyframeSlot;
use shm_schema::KeyframeMessage;

/// Collects keyframes and cycles into a [`RunLog`].
#[derive(Debug, Clone)]
pub struct Recorder {
    log: RunLog,
    config_toml: String,
    origin_ns: u64,
    period_ns: u64,
}

impl Recorder {
    /// A recorder for a run of `config` whose loop time 0 is CLOCK_MONOTONIC `origin_ns`.
    pub fn new(config: &DaemonConfig, axis: &str, origin_ns: u64) -> Result<Self, KeyframeError> {
        Ok(Self {
            log: RunLog {
                axis: axis.to_string(),
                ..RunLog::default()
            },
            config_toml: config_text(config)?,
            origin_ns,
            period_ns: u64::from(config.loop_.period_us) * 1000,
        })
    }

    /// A keyframe of `state`, taken after `sequence` executed cycles.
    pub fn keyframe(&mut self, sequence: u64, state: LoopState) -> Result<(), KeyframeError> {
        let keyframe = keyframe(
            &KeyframeSlot { sequence, state },
            self.origin_ns,
            &self.config_toml,
        )?;
        self.log
            .keyframes
            .insert(sequence, KeyframeMessage::of(&keyframe));
        Ok(())
    }

    /// One cycle as the RT thread hands it over.
    pub fn cycle(&mut self, ring: &RingSample) {
        let state = state_sample(ring, self.origin_ns, self.period_ns);
        self.log.inputs.insert(ring.sequence, loop_input(ring));
        self.log.states.insert(
            ring.sequence,
            serde_json::to_vec(&state).unwrap_or_default(),
        );
    }

    /// The log.
    pub fn finish(self) -> RunLog {
        self.log
    }
}

/// Why a simulation could not be recorded.
#[derive(Debug, thiserror::Error)]
pub enum CaptureError {
    /// The file does not make a loop.
    #[error(transparent)]
    Config(#[from] crate::config::ConfigError),
    /// "exact" measurement hands the controller the plant's true signals, which a log does not
    /// carry.
    #[error("[simulation] measurement = \"exact\" feeds the controller the plant's true velocity and flows, which no log carries: record with measurement = \"estimated\" (the rig's mode, e.g. --scenario paper-prop-under50-estimated)")]
    ExactMeasurement,
    /// A keyframe could not be made.
    #[error(transparent)]
    Keyframe(#[from] KeyframeError),
    /// The MCAP could not be written.
    #[error("writing the MCAP: {0}")]
    Mcap(String),
}

/// Runs `file` as `pneumad simulate` does and records it as the daemon and the logger would
/// (keyframes every `[shm] keyframe_interval_s`).
pub fn record_simulation(
    file: &crate::config::SimulationFile,
    name: &str,
) -> Result<(crate::sim::SimulationResult, RunLog), CaptureError> {
    if file.simulation.measurement == crate::config::MeasurementMode::Exact {
        return Err(CaptureError::ExactMeasurement);
    }
    let config = &file.daemon;
    let interval = config.shm.keyframe_interval_cycles(config.loop_.period_s());
    let mut recorder = Recorder::new(config, &config.shm.axis, 0)?;
    recorder.keyframe(0, crate::sim::build_loop(file)?.keyframe())?;
    let mut failure = None;
    let result = crate::sim::run_observed(file, name, |lp, sample, sequence| {
        recorder.cycle(&RingSample::of(sequence, *sample));
        if (sequence + 1) % interval == 0 {
            if let Err(e) = recorder.keyframe(sequence + 1, lp.keyframe()) {
                failure.get_or_insert(e);
            }
        }
    })?;
    if let Some(e) = failure {
        return Err(e.into());
    }
    Ok((result, recorder.finish()))
}

/// Writes `log` as `pneuma-logger record` writes a run (channels `/pneuma/<axis>/state`,
/// `inputs`, `keyframes`; the config as metadata and attachment), replacing `path`. Log times
/// are the loop times of the cycles.
pub fn write_mcap(
    log: &RunLog,
    path: &std::path::Path,
    period_ns: u64,
) -> Result<(), CaptureError> {
    use pneuma_logger::mcap_sink::{ChannelKind, McapSink, SinkOptions};
    let error = |e: pneuma_logger::mcap_sink::SinkError| CaptureError::Mcap(e.to_string());
    let _ = std::fs::remove_file(path);
    let mut sink = McapSink::create(path, &log.axis, SinkOptions::default()).map_err(error)?;
    for (sequence, keyframe) in &log.keyframes {
        let t = sequence * period_ns;
        sink.write_config_once(&keyframe.config_toml, t)
            .map_err(error)?;
        sink.write(ChannelKind::Keyframes, *sequence as u32, t, t, keyframe)
            .map_err(error)?;
    }
    for (sequence, input) in &log.inputs {
        let t = input.cycle * period_ns;
        if let Some(state) = log
            .states
            .get(sequence)
            .and_then(|bytes| serde_json::from_slice::<shm_schema::StateSample>(bytes).ok())
        {
            sink.write(
                ChannelKind::State,
                *sequence as u32,
                t,
                state.monotonic_ns,
                &state,
            )
            .map_err(error)?;
        }
        sink.write(ChannelKind::Inputs, *sequence as u32, t, t, input)
            .map_err(error)?;
    }
    sink.finish().map_err(error)?;
    Ok(())
}
