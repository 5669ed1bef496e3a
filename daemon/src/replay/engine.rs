//! `pneumad replay`'s engine: rebuilds the loop from a log's keyframe (config and state),
//! feeds the recorded inputs cycle by cycle through the same [`ControlLoop`] with the replay
//! port and clock ([`super::port`]), applies the recorded commands after the cycles they
//! followed, and compares every replayed `state` sample's encoding with the recorded bytes.

use std::collections::BTreeSet;
use std::time::Instant;

use serde::Serialize;
use shm_schema::{RejectReason, StateSample};

use shm_schema::KeyframeMessage;

use super::log::RunLog;
use super::port::{RecordedInputs, ReplayClock, ReplayDaq};
use super::record::{cycle_inputs, decode_state, keyframe_config, BadInput, KeyframeError};
use crate::config::{ConfigError, DaemonConfig};
use crate::control_loop::ControlLoop;
use crate::port::DaqPort;
use crate::rings::{QueuedCommand, RingSample};
use crate::run::rt_step;
use crate::service::state_sample;
use shm_schema::LoopInput;

/// What to replay, and with which changes.
#[derive(Debug, Clone, Default)]
pub struct ReplayOptions {
    /// First cycle (`state` sample `cycle`) written out; the replay starts at the last
    /// keyframe at or before it and runs up to it silently. Default (and at least): the first
    /// cycle with a recorded `state` sample.
    pub from_cycle: Option<u64>,
    /// Last cycle replayed. Default: the last recorded one.
    pub to_cycle: Option<u64>,
    /// `KEY=VALUE` config overrides (dotted keys of the daemon's config; the value in TOML
    /// syntax, a bare word taken as a string).
    pub overrides: Vec<String>,
}

/// Why a replay could not run.
#[derive(Debug, thiserror::Error)]
pub enum ReplayError {
    /// A `--set` is malformed or names an unknown or invalid key.
    #[error("--set {given}: {reason}")]
    Override {
        /// The argument.
        given: String,
        /// What is wrong.
        reason: String,
    },
    /// The recorded config or an override does not make a valid loop.
    #[error("the replay's config: {0}")]
    Config(#[from] ConfigError),
    /// A keyframe does not decode.
    #[error(transparent)]
    Keyframe(#[from] KeyframeError),
    /// An inputs record does not describe a cycle.
    #[error(transparent)]
    Input(#[from] BadInput),
}

/// One replayed cycle.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplayRow {
    /// The `state` sample's cycle (executed cycles before it).
    pub cycle: u64,
    /// Loop time of the cycle, s.
    pub t_s: f64,
    /// The position the loop read, m.
    pub y_m: f64,
    /// The recorded reference, m (NaN without a recorded state).
    pub y_d_recorded_m: f64,
    /// The replayed reference, m.
    pub y_d_replayed_m: f64,
    /// The recorded valve command (NaN without a recorded state).
    pub u_recorded: f64,
    /// The replayed valve command.
    pub u_replayed: f64,
    /// The recorded machine state code (u32::MAX without a recorded state).
    pub state_recorded: u32,
    /// The replayed machine state code.
    pub state_replayed: u32,
    /// The recorded fault bits.
    pub faults_recorded: u32,
    /// The replayed fault bits.
    pub faults_replayed: u32,
    /// The `state` fields that differ (empty: bit-identical).
    pub differing: Vec<String>,
}

/// The first cycle that differs.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct FirstDifference {
    /// Its cycle.
    pub cycle: u64,
    /// The fields that differ.
    pub fields: Vec<String>,
}

/// `summary.json` of a replay.
#[derive(Debug, Clone, PartialEq, Serialize)]
pub struct ReplaySummary {
    /// The axis of the log.
    pub axis: String,
    /// The cycle of the keyframe the replay started at.
    pub keyframe_cycle: u64,
    /// First and last cycle written out.
    pub first_cycle: u64,
    /// Last cycle written out.
    pub last_cycle: u64,
    /// Cycles written out (replayed and compared).
    pub cycles: u64,
    /// Every replayed `state` sample equal to the recorded bytes, every command outcome
    /// equal, and no cycle without a recorded state.
    pub bit_identical: bool,
    /// Largest |u_replayed - u_recorded|.
    pub max_abs_u_diff: f64,
    /// Cycles whose state differs.
    pub cycles_differing: u64,
    /// The first of them.
    pub first_difference: Option<FirstDifference>,
    /// Every `state` field that differed in some cycle.
    pub fields_differing: Vec<String>,
    /// Recorded commands applied again (the expired ones were not applied, as recorded).
    pub commands_applied: u64,
    /// Commands whose replayed outcome differs from the recorded one.
    pub command_outcomes_differing: u64,
    /// Cycles replayed without a recorded `state` sample to compare with (the logger lost it).
    pub cycles_without_recorded_state: u64,
    /// Stretches without inputs records, each skipped to the next keyframe that has them
    /// (`resumed_at` = u64::MAX: none did, the replay ended there).
    pub gaps: Vec<Gap>,
    /// Recorded `state` samples from the first replayed cycle to the last that were not
    /// replayed (in gaps).
    pub recorded_cycles_not_replayed: u64,
    /// The overrides applied.
    pub overrides: Vec<String>,
    /// What the comparison means.
    pub note: String,
    /// Wall time of the replay itself, s (reading the log excluded).
    pub replay_wall_s: f64,
}

/// A replay's rows and summary.
#[derive(Debug, Clone)]
pub struct Replay {
    /// One row per cycle written out.
    pub rows: Vec<ReplayRow>,
    /// The summary.
    pub summary: ReplaySummary,
}

/// Applies `KEY=VALUE` overrides to a config's TOML text.
pub fn apply_overrides(
    config_toml: &str,
    overrides: &[String],
) -> Result<DaemonConfig, ReplayError> {
    if overrides.is_empty() {
        return Ok(keyframe_config(config_toml.as_bytes())?);
    }
    let mut table: toml::Table =
        toml::from_str(config_toml).map_err(|e| KeyframeError::Config(e.to_string()))?;
    for given in overrides {
        let bad = |reason: String| ReplayError::Override {
            given: given.clone(),
            reason,
        };
        let (key, value) = given
            .split_once('=')
            .ok_or_else(|| bad("expected KEY=VALUE, e.g. controller.k_p_per_s=60".into()))?;
        let key = key.trim();
        if key == "loop.period_us" {
            return Err(bad(
                "the period is the recorded run's; a replay cannot change it".into(),
            ));
        }
        let value: toml::Value = toml::from_str::<toml::Table>(&format!("v = {}", value.trim()))
            .ok()
            .and_then(|mut t| t.remove("v"))
            .unwrap_or_else(|| toml::Value::String(value.trim().to_string()));
        let mut parts: Vec<&str> = key.split('.').collect();
        let leaf = parts
            .pop()
            .filter(|leaf| !leaf.is_empty())
            .ok_or_else(|| bad("empty key".into()))?;
        let mut current = &mut table;
        for part in parts {
            current = current
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()))
                .as_table_mut()
                .ok_or_else(|| bad(format!("`{part}` is not a table")))?;
        }
        current.insert(leaf.to_string(), value);
    }
    let config: DaemonConfig =
        toml::Value::Table(table)
            .try_into()
            .map_err(|e: toml::de::Error| ReplayError::Override {
                given: overrides.join(" "),
                reason: e.to_string(),
            })?;
    config.validate()?;
    Ok(config)
}

/// The recorded `state` fields that differ from the replayed ones.
fn differing_fields(recorded: &[u8], replayed: &StateSample) -> Vec<String> {
    let recorded: serde_json::Value = serde_json::from_slice(recorded).unwrap_or_default();
    let replayed = serde_json::to_value(replayed).unwrap_or_default();
    let (Some(recorded), Some(replayed)) = (recorded.as_object(), replayed.as_object()) else {
        return vec!["<not an object>".into()];
    };
    replayed
        .iter()
        .filter(|(key, value)| recorded.get(*key) != Some(value))
        .map(|(key, _)| key.clone())
        .collect()
}

#[derive(serde::Deserialize)]
struct RecordedCycle {
    u: Option<f64>,
    y_d: Option<f64>,
    machine_state: u32,
    fault_flags: u32,
}

/// One recorded cycle run again: the cycle and its commands, through the RT thread's own
/// iteration ([`rt_step`]).
pub(super) struct ReplayedCycle {
    /// The cycle, with the commands applied after it and their outcomes.
    pub ring: RingSample,
    /// Commands applied again (the expired ones are refused again, not applied).
    pub commands_applied: u64,
    /// Commands whose outcome differs from the recorded one.
    pub outcomes_differing: u64,
}

/// Runs the recorded cycle `input` (the `sequence`-th) on `control`: its inputs and timing
/// loaded, the cycle run and the recorded commands applied after it by [`rt_step`], as the RT
/// thread did (a recorded `expired` one is handed over already expired, so it is refused
/// again). Errors when the log's cycles do not follow each other or a command does not decode.
pub(super) fn replay_cycle<D: DaqPort + RecordedInputs>(
    control: &mut ControlLoop<D, ReplayClock>,
    sequence: u64,
    input: &LoopInput,
) -> Result<ReplayedCycle, BadInput> {
    if input.cycle != control.next_cycle() {
        return Err(BadInput {
            cycle: input.cycle,
            reason: format!(
                "the replayed loop runs cycle {} next: the log's cycles do not follow each other",
                control.next_cycle()
            ),
        });
    }
    let recorded = input.applied();
    let mut commands = [None; shm_schema::replay::COMMANDS_PER_CYCLE];
    let mut commands_applied = 0;
    for (slot, applied) in commands.iter_mut().zip(recorded) {
        let expired = applied.reject_code == RejectReason::Expired as u32;
        let command = applied.request.decode().map_err(|e| BadInput {
            cycle: input.cycle,
            reason: format!("a recorded command does not decode: {e}"),
        })?;
        commands_applied += u64::from(!expired);
        *slot = Some(QueuedCommand {
            id: applied.request.request_id,
            command,
            expires_ns: if expired { 0 } else { u64::MAX },
        });
    }
    control.daq_mut().load(cycle_inputs(input)?);
    control
        .clock_mut()
        .load(input.wake_latency_ns, input.execution_ns);
    let mut pending = commands.into_iter().flatten();
    let ring = rt_step(control, sequence, || pending.next(), |_| {});
    let outcomes_differing = ring.applied[..ring.applied_count as usize]
        .iter()
        .zip(recorded)
        .filter(|(replayed, recorded)| replayed.reject_code != recorded.reject_code)
        .count() as u64;
    Ok(ReplayedCycle {
        ring,
        commands_applied,
        outcomes_differing,
    })
}

/// A loop over `daq` resumed from `keyframe` with `config` (overrides adopted).
pub(super) fn resume_with<D: crate::port::DaqPort>(
    keyframe: &KeyframeMessage,
    recorded_config: &DaemonConfig,
    config: &DaemonConfig,
    daq: D,
) -> Result<(ControlLoop<D, ReplayClock>, String), ReplayError> {
    let state_bytes = keyframe
        .state_bytes()
        .ok_or_else(|| KeyframeError::Decode("state_hex is not hex".into()))?;
    let state = decode_state(&state_bytes)?;
    let mut control = ControlLoop::new(config, daq, ReplayClock::default())?;
    control.resume_from(state);
    let note = adopt_controller_overrides(&mut control, recorded_config, config)?;
    Ok((control, note))
}

fn resume(
    keyframe: &KeyframeMessage,
    recorded_config: &DaemonConfig,
    config: &DaemonConfig,
) -> Result<(ReplayLoop, String), ReplayError> {
    resume_with(keyframe, recorded_config, config, ReplayDaq::default())
}

type ReplayLoop = ControlLoop<ReplayDaq, ReplayClock>;

/// A stretch of the log without inputs records, skipped to the next keyframe.
#[derive(Debug, Clone, PartialEq, Eq, Serialize)]
pub struct Gap {
    /// The first cycle without an inputs record.
    pub missing_from: u64,
    /// The keyframe the replay resumed at.
    pub resumed_at: u64,
}

/// Replays `log` with `options`.
pub fn replay(log: &RunLog, options: &ReplayOptions) -> Result<Replay, ReplayError> {
    let mut keyframe = log.start_keyframe(options.from_cycle);
    // cycles before the first recorded state sample (the logger attached after the start and
    // got the earlier inputs from the service's history) are run, not written out
    let first_written = options
        .from_cycle
        .unwrap_or(0)
        .max(log.states.keys().next().copied().unwrap_or(0));
    let recorded_config = keyframe_config(keyframe.config_toml.as_bytes())?;
    let config = apply_overrides(&keyframe.config_toml, &options.overrides)?;
    let period_ns = u64::from(config.loop_.period_us) * 1000;
    let (mut control, controller_note) = resume(keyframe, &recorded_config, &config)?;
    let start_keyframe_cycle = keyframe.sequence;

    let started = Instant::now();
    let mut rows = Vec::new();
    let mut fields_differing = BTreeSet::new();
    let mut first_difference = None;
    let (mut cycles_differing, mut without_state, mut commands_applied, mut outcomes_differing) =
        (0u64, 0u64, 0u64, 0u64);
    let mut max_abs_u_diff = 0.0f64;
    let mut gaps = Vec::new();
    let last_recorded = log.inputs.keys().next_back().copied().unwrap_or(0);
    let mut sequence = keyframe.sequence;
    loop {
        if options.to_cycle.is_some_and(|to| sequence > to) || sequence > last_recorded {
            break;
        }
        let Some(input) = log.inputs.get(&sequence) else {
            // a gap: resume at the next keyframe that has its inputs
            let next = log
                .keyframes
                .range(sequence + 1..)
                .map(|(_, k)| k)
                .find(|k| log.inputs.contains_key(&k.sequence));
            let Some(next) = next else {
                gaps.push(Gap {
                    missing_from: sequence,
                    resumed_at: u64::MAX,
                });
                break;
            };
            gaps.push(Gap {
                missing_from: sequence,
                resumed_at: next.sequence,
            });
            keyframe = next;
            control = resume(keyframe, &recorded_config, &config)?.0;
            sequence = keyframe.sequence;
            continue;
        };
        let cycle = replay_cycle(&mut control, sequence, input)?;
        commands_applied += cycle.commands_applied;
        outcomes_differing += cycle.outcomes_differing;
        let replayed = state_sample(&cycle.ring, keyframe.origin_ns, period_ns);
        if sequence < first_written {
            sequence += 1;
            continue;
        }
        let replayed_bytes = serde_json::to_vec(&replayed).unwrap_or_default();
        let recorded = log.states.get(&sequence);
        let differing = match recorded {
            Some(bytes) if *bytes == replayed_bytes => Vec::new(),
            Some(bytes) => differing_fields(bytes, &replayed),
            None => {
                without_state += 1;
                Vec::new()
            }
        };
        let recorded_cycle: Option<RecordedCycle> =
            recorded.and_then(|bytes| serde_json::from_slice(bytes).ok());
        let u_recorded = recorded_cycle
            .as_ref()
            .and_then(|r| r.u)
            .unwrap_or(f64::NAN);
        if u_recorded.is_finite() {
            max_abs_u_diff = max_abs_u_diff.max((replayed.u - u_recorded).abs());
        }
        if !differing.is_empty() {
            cycles_differing += 1;
            fields_differing.extend(differing.iter().cloned());
            first_difference.get_or_insert_with(|| FirstDifference {
                cycle: sequence,
                fields: differing.clone(),
            });
        }
        rows.push(ReplayRow {
            cycle: sequence,
            t_s: replayed.t_s,
            y_m: replayed.y,
            y_d_recorded_m: recorded_cycle
                .as_ref()
                .and_then(|r| r.y_d)
                .unwrap_or(f64::NAN),
            y_d_replayed_m: replayed.y_d,
            u_recorded,
            u_replayed: replayed.u,
            state_recorded: recorded_cycle
                .as_ref()
                .map_or(u32::MAX, |r| r.machine_state),
            state_replayed: replayed.machine_state,
            faults_recorded: recorded_cycle.as_ref().map_or(0, |r| r.fault_flags),
            faults_replayed: replayed.fault_flags,
            differing,
        });
        sequence += 1;
    }
    let (first_cycle, last_cycle) = (
        rows.first().map_or(0, |r| r.cycle),
        rows.last().map_or(0, |r| r.cycle),
    );
    let recorded_in_range = if rows.is_empty() {
        0
    } else {
        log.states.range(first_cycle..=last_cycle).count() as u64
    };
    let recorded_cycles_not_replayed =
        recorded_in_range.saturating_sub(rows.len() as u64 - without_state);
    let bit_identical = !rows.is_empty()
        && cycles_differing == 0
        && outcomes_differing == 0
        && without_state == 0
        && recorded_cycles_not_replayed == 0;
    let mut note = if options.overrides.is_empty() {
        "open-loop replay of the unchanged loop: every cycle's state sample is compared byte for byte with the recorded one".to_string()
    } else {
        format!(
            "open-loop replay with overrides: the recorded sensor inputs are fed back, so the replayed u is what the changed controller would have commanded on the recorded motion; the plant does not react to it here (position and tracking error are the recorded ones){controller_note}"
        )
    };
    if !options.overrides.is_empty() && cycles_differing == 0 && !rows.is_empty() {
        note.push_str("; the overrides changed no replayed cycle (a gain of the law not in use, or a value equal to the recorded one)");
    }
    for gap in &gaps {
        if gap.resumed_at == u64::MAX {
            note.push_str(&format!(
                "; no inputs from cycle {} on: the replay ends there",
                gap.missing_from
            ));
        } else {
            note.push_str(&format!(
                "; no inputs from cycle {}: resumed at the keyframe of cycle {}",
                gap.missing_from, gap.resumed_at
            ));
        }
    }
    let summary = ReplaySummary {
        axis: log.axis.clone(),
        keyframe_cycle: start_keyframe_cycle,
        first_cycle,
        last_cycle,
        cycles: rows.len() as u64,
        bit_identical,
        max_abs_u_diff,
        cycles_differing,
        first_difference,
        fields_differing: fields_differing.into_iter().collect(),
        commands_applied,
        command_outcomes_differing: outcomes_differing,
        cycles_without_recorded_state: without_state,
        gaps,
        recorded_cycles_not_replayed,
        overrides: options.overrides.clone(),
        note,
        replay_wall_s: started.elapsed().as_secs_f64(),
    };
    Ok(Replay { rows, summary })
}

/// The keyframe's controller carries the recorded gains, law and adaptation; overrides of
/// `[controller]` gains and law are applied to it (its estimator and adaptation state kept),
/// overrides of `[adaptation]` or `[estimator]` rebuild it from the overridden config (state
/// from their initial values). Returns a note for the summary.
fn adopt_controller_overrides<D: crate::port::DaqPort, C: crate::port::CycleClock>(
    control: &mut ControlLoop<D, C>,
    recorded: &DaemonConfig,
    config: &DaemonConfig,
) -> Result<String, ReplayError> {
    let (old, new) = (recorded.controller_settings(), config.controller_settings());
    if old.adaptation != new.adaptation || old.estimator != new.estimator {
        let period_s = config.loop_.period_s();
        *control.controller_mut() =
            pneumatics::Controller::new(new, period_s).map_err(ConfigError::Invalid)?;
        return Ok("; [adaptation]/[estimator] changed: the controller was rebuilt at the keyframe, its estimators and Q_hat restart from their initial values".into());
    }
    if old.controller != new.controller {
        let controller = control.controller_mut();
        controller
            .set_gains(new.controller)
            .map_err(ConfigError::Invalid)?;
        controller.set_law(new.controller.law);
        return Ok("; the [controller] gains and law were applied at the keyframe, estimator and adaptation state kept".into());
    }
    Ok(String::new())
}
