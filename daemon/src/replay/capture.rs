//! A run's replay log built in process, encoded exactly as the service thread publishes it and
//! `pneuma-logger record` writes it (the `state` sample's JSON bytes, the `inputs` record, the
//! keyframe message): for tests, and for runs without shared memory.

use crate::config::DaemonConfig;
use crate::control_loop::LoopState;
use crate::service::{state_sample, RingSample};

use super::log::RunLog;
use super::record::{config_text, keyframe, loop_input, KeyframeError, KeyframeSlot};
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
        let keyframe = keyframe(&KeyframeSlot { sequence, state }, self.origin_ns, &self.config_toml)?;
        self.log
            .keyframes
            .insert(sequence, KeyframeMessage::of(&keyframe));
        Ok(())
    }

    /// One cycle as the RT thread hands it over.
    pub fn cycle(&mut self, ring: &RingSample) {
        let state = state_sample(ring, self.origin_ns, self.period_ns);
        self.log.inputs.insert(ring.sequence, loop_input(ring));
        self.log
            .states
            .insert(ring.sequence, serde_json::to_vec(&state).unwrap_or_default());
    }

    /// The log so far.
    pub fn log(&self) -> &RunLog {
        &self.log
    }

    /// The log.
    pub fn finish(self) -> RunLog {
        self.log
    }
}
