//! Reading a run's MCAP for a replay: the `keyframes`, `inputs` and `state` channels of one
//! axis (as `pneuma-logger record` writes them), each in sequence order.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use shm_schema::{KeyframeMessage, LoopInput};

/// Why a log cannot be replayed.
#[derive(Debug, thiserror::Error)]
pub enum LogError {
    /// The file could not be read.
    #[error("reading {path}: {source}")]
    Io {
        /// The file.
        path: PathBuf,
        /// The cause.
        source: std::io::Error,
    },
    /// Not an MCAP file, or a damaged one.
    #[error("{path} is not a readable MCAP file: {message}")]
    Mcap {
        /// The file.
        path: PathBuf,
        /// The cause.
        message: String,
    },
    /// A message on a replay channel is not what its schema says.
    #[error("{path}: a message on {topic} does not decode: {message}")]
    Message {
        /// The file.
        path: PathBuf,
        /// Its topic.
        topic: String,
        /// The cause.
        message: String,
    },
    /// The log has no keyframe (a log of a daemon without replay records, or one stopped
    /// before its first keyframe reached the logger).
    #[error("{path} has no keyframe (topic /pneuma/<axis>/keyframes): it cannot be replayed; record it with pneuma-logger of this version")]
    NoKeyframe {
        /// The file.
        path: PathBuf,
    },
}

/// What a replay reads from a run's log. Messages are keyed by their `sequence` (executed
/// cycles before them; the `state` sample's `cycle`).
#[derive(Debug, Clone, Default)]
pub struct RunLog {
    /// The axis (from the topics).
    pub axis: String,
    /// Keyframes by sequence.
    pub keyframes: BTreeMap<u64, KeyframeMessage>,
    /// Loop inputs by sequence.
    pub inputs: BTreeMap<u64, LoopInput>,
    /// The recorded `state` messages by sequence, as the bytes the logger wrote (a replayed
    /// cycle is bit-identical when its encoding equals these bytes).
    pub states: BTreeMap<u64, Vec<u8>>,
}

impl RunLog {
    /// Reads `path`.
    pub fn read(path: &Path) -> Result<Self, LogError> {
        let bytes = std::fs::read(path).map_err(|source| LogError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        Self::from_bytes(path, &bytes)
    }

    /// Reads the MCAP in `bytes` (`path` names it in errors).
    pub fn from_bytes(path: &Path, bytes: &[u8]) -> Result<Self, LogError> {
        let mcap_error = |e: mcap::McapError| LogError::Mcap {
            path: path.to_path_buf(),
            message: e.to_string(),
        };
        let mut log = RunLog::default();
        for message in mcap::MessageStream::new(bytes).map_err(mcap_error)? {
            let message = message.map_err(mcap_error)?;
            let topic = message.channel.topic.as_str();
            let Some((axis, channel)) = topic
                .strip_prefix("/pneuma/")
                .and_then(|rest| rest.rsplit_once('/'))
            else {
                continue;
            };
            let decode_error = |e: serde_json::Error| LogError::Message {
                path: path.to_path_buf(),
                topic: topic.to_string(),
                message: e.to_string(),
            };
            match channel {
                "keyframes" => {
                    let keyframe: KeyframeMessage =
                        serde_json::from_slice(&message.data).map_err(decode_error)?;
                    log.axis = axis.to_string();
                    log.keyframes.insert(keyframe.sequence, keyframe);
                }
                "inputs" => {
                    let input: LoopInput =
                        serde_json::from_slice(&message.data).map_err(decode_error)?;
                    log.inputs.insert(input.sequence, input);
                }
                "state" => {
                    #[derive(serde::Deserialize)]
                    struct Cycle {
                        cycle: u64,
                    }
                    let cycle: Cycle =
                        serde_json::from_slice(&message.data).map_err(decode_error)?;
                    log.states.insert(cycle.cycle, message.data.to_vec());
                }
                _ => {}
            }
        }
        if log.keyframes.is_empty() {
            return Err(LogError::NoKeyframe {
                path: path.to_path_buf(),
            });
        }
        Ok(log)
    }

    /// The keyframe a replay from `from_sequence` starts at: the last one at or before it
    /// (the first one when `None` or when none is that early).
    pub fn start_keyframe(&self, from_sequence: Option<u64>) -> &KeyframeMessage {
        let first = self.keyframes.values().next();
        let at_or_before = from_sequence.and_then(|from| self.keyframes.range(..=from).next_back());
        at_or_before
            .map(|(_, keyframe)| keyframe)
            .or(first)
            .expect("a RunLog has at least one keyframe")
    }
}
