//! The Foxglove parameters of an axis and their mapping to the daemon's commands, pure (no
//! shared memory, no server): a parameter name and value become a [`Command`]; the daemon's
//! [`CommandResponse`] becomes the parameter's value to report (the value set when accepted,
//! the daemon's present one when rejected) and a status line.
//!
//! | parameter | type | command |
//! |---|---|---|
//! | `/pneuma/<axis>/gains/<key>` (`kp`, `kd`, `lambda`, `k`, `phi`) | number | `SetGain` |
//! | `/pneuma/<axis>/law` | string `prop` / `vsc` | `SetLaw` |
//! | `/pneuma/<axis>/adaptation` | bool | `Adaptation(On / Off)` |
//! | `/pneuma/<axis>/machine` (only with operator commands enabled) | string `arm` / `disarm` / `reset`; reads back the state | `Arm`, `Disarm`, `Reset` |

use foxglove::websocket::{Parameter, ParameterValue};
use shm_schema::{
    AdaptationMode, Command, CommandResponse, ControlLaw, Diagnostics, GainKey, MachineState,
    RejectReason, StateSample,
};

/// What a parameter controls.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Target {
    /// One gain.
    Gain(GainKey),
    /// The pneumatic law.
    Law,
    /// The adaptation switch.
    Adaptation,
    /// Arm, disarm, reset (only when enabled).
    Machine,
}

/// Why a parameter write is not a command.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
pub enum MapError {
    /// No such parameter.
    #[error("unknown parameter {0}")]
    Unknown(String),
    /// The value has the wrong type.
    #[error("parameter {name} needs {expected}")]
    WrongType {
        /// The parameter.
        name: String,
        /// What it takes.
        expected: &'static str,
    },
    /// A law name the daemon does not know.
    #[error("unknown law {0:?}: prop or vsc")]
    UnknownLaw(String),
    /// An operator command that is not arm, disarm or reset.
    #[error("unknown machine command {0:?}: arm, disarm or reset")]
    UnknownMachineCommand(String),
    /// Arm/disarm/reset from the browser is off.
    #[error("arm, disarm and reset are not offered from Foxglove (bridge option --allow-operator-commands)")]
    OperatorCommandsDisabled,
}

/// The parameter names of one axis.
#[derive(Debug, Clone)]
pub struct ParamNames {
    prefix: String,
    operator_commands: bool,
}

impl ParamNames {
    /// The names of `axis`; `operator_commands` adds the `machine` parameter.
    pub fn new(axis: &str, operator_commands: bool) -> Self {
        Self {
            prefix: format!("/pneuma/{axis}/"),
            operator_commands,
        }
    }

    /// Every target offered, in display order.
    pub fn targets(&self) -> Vec<Target> {
        let mut targets: Vec<Target> = GainKey::ALL.into_iter().map(Target::Gain).collect();
        targets.extend([Target::Law, Target::Adaptation]);
        if self.operator_commands {
            targets.push(Target::Machine);
        }
        targets
    }

    /// The name of `target`.
    pub fn name(&self, target: Target) -> String {
        match target {
            Target::Gain(key) => format!("{}gains/{}", self.prefix, key.name()),
            Target::Law => format!("{}law", self.prefix),
            Target::Adaptation => format!("{}adaptation", self.prefix),
            Target::Machine => format!("{}machine", self.prefix),
        }
    }

    /// The target named `name`, if offered.
    pub fn target(&self, name: &str) -> Option<Target> {
        self.targets()
            .into_iter()
            .find(|target| self.name(*target) == name)
    }

    /// The command a write of `value` to `name` means.
    pub fn command(&self, name: &str, value: Option<&ParameterValue>) -> Result<Command, MapError> {
        let target = match self.target(name) {
            Some(target) => target,
            None if name == self.name(Target::Machine) => {
                return Err(MapError::OperatorCommandsDisabled)
            }
            None => return Err(MapError::Unknown(name.to_owned())),
        };
        let wrong = |expected| MapError::WrongType {
            name: name.to_owned(),
            expected,
        };
        match (target, value) {
            (Target::Gain(key), Some(ParameterValue::Float64(value))) => {
                Ok(Command::SetGain { key, value: *value })
            }
            (Target::Gain(key), Some(ParameterValue::Integer(value))) => Ok(Command::SetGain {
                key,
                value: *value as f64,
            }),
            (Target::Gain(_), _) => Err(wrong("a number")),
            (Target::Law, Some(ParameterValue::String(text))) => {
                ControlLaw::from_short_name(text.trim())
                    .map(Command::SetLaw)
                    .ok_or_else(|| MapError::UnknownLaw(text.clone()))
            }
            (Target::Law, _) => Err(wrong("a string (prop or vsc)")),
            (Target::Adaptation, Some(ParameterValue::Bool(on))) => {
                Ok(Command::Adaptation(if *on {
                    AdaptationMode::On
                } else {
                    AdaptationMode::Off
                }))
            }
            (Target::Adaptation, _) => Err(wrong("a bool")),
            (Target::Machine, Some(ParameterValue::String(text))) => {
                match text.trim().to_ascii_lowercase().as_str() {
                    "arm" => Ok(Command::Arm),
                    "disarm" => Ok(Command::Disarm),
                    "reset" => Ok(Command::Reset),
                    _ => Err(MapError::UnknownMachineCommand(text.clone())),
                }
            }
            (Target::Machine, _) => Err(wrong("a string (arm, disarm or reset)")),
        }
    }

    /// The parameter of `target` with the daemon's value in `snapshot` (no value while unknown:
    /// the SDK then leaves it out).
    pub fn parameter(&self, target: Target, snapshot: &Snapshot) -> Parameter {
        let name = self.name(target);
        match target {
            Target::Gain(key) => match snapshot.gain(key) {
                Some(value) => Parameter::float64(name, value),
                None => Parameter::empty(name),
            },
            Target::Law => match snapshot.law {
                Some(law) => Parameter::string(name, law.short_name()),
                None => Parameter::empty(name),
            },
            Target::Adaptation => match snapshot.adaptation_on {
                Some(on) => Parameter::bool(name, on),
                None => Parameter::empty(name),
            },
            Target::Machine => match snapshot.machine_state {
                Some(state) => Parameter::string(name, state.name()),
                None => Parameter::empty(name),
            },
        }
    }

    /// The parameters named in `names` (every one offered when empty), unknown names skipped.
    pub fn parameters(&self, names: &[String], snapshot: &Snapshot) -> Vec<Parameter> {
        let targets: Vec<Target> = if names.is_empty() {
            self.targets()
        } else {
            names.iter().filter_map(|name| self.target(name)).collect()
        };
        targets
            .into_iter()
            .map(|target| self.parameter(target, snapshot))
            .collect()
    }
}

/// What the bridge knows of the daemon's settings: gains from `diagnostics`, law, adaptation and
/// state from `state`, and what an accepted command set since.
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Snapshot {
    /// [kp, kd, lambda, k, phi].
    pub gains: Option<[f64; 5]>,
    /// The law.
    pub law: Option<ControlLaw>,
    /// Adaptation on.
    pub adaptation_on: Option<bool>,
    /// Machine state.
    pub machine_state: Option<MachineState>,
}

impl Snapshot {
    /// The value of `key`.
    pub fn gain(&self, key: GainKey) -> Option<f64> {
        self.gains.map(|gains| gains[key as usize - 1])
    }

    /// Takes the law, adaptation and state of a state sample.
    pub fn update_state(&mut self, sample: &StateSample) {
        self.law = sample.law().or(self.law);
        self.adaptation_on = Some(sample.adaptation_on != 0);
        self.machine_state = sample.machine_state().or(self.machine_state);
    }

    /// Takes the gains of a diagnostics record (a daemon without them publishes zeros: kept
    /// unknown, since every gain is positive).
    pub fn update_diagnostics(&mut self, diagnostics: &Diagnostics) {
        if diagnostics.gains.iter().all(|gain| *gain > 0.0) {
            self.gains = Some(diagnostics.gains);
        }
    }

    /// Takes what `command`, accepted by the daemon in `response`, set.
    pub fn apply_accepted(&mut self, command: &Command, response: &CommandResponse) {
        self.machine_state = MachineState::from_code(response.machine_state).or(self.machine_state);
        match *command {
            Command::SetGain { key, value } => {
                if let Some(gains) = self.gains.as_mut() {
                    gains[key as usize - 1] = value;
                }
            }
            Command::SetLaw(law) => self.law = Some(law),
            Command::Adaptation(AdaptationMode::On) => self.adaptation_on = Some(true),
            Command::Adaptation(AdaptationMode::Off) => self.adaptation_on = Some(false),
            _ => {}
        }
    }
}

/// The outcome of one parameter write, for the status message.
#[derive(Debug, Clone, PartialEq)]
pub struct Outcome {
    /// Accepted by the daemon.
    pub accepted: bool,
    /// `name: accepted: kp = 120` or `name: rejected [gain_out_of_range]: ...`.
    pub text: String,
}

impl Outcome {
    /// The outcome of the daemon's `response` to a write of `name`.
    pub fn of_response(name: &str, response: &CommandResponse) -> Self {
        if response.is_accepted() {
            Self {
                accepted: true,
                text: format!("{name}: accepted: {}", response.text),
            }
        } else {
            let reason = response
                .reject_reason()
                .map_or("unknown_reason", RejectReason::name);
            Self {
                accepted: false,
                text: format!("{name}: rejected [{reason}]: {}", response.text),
            }
        }
    }

    /// A write the bridge refused before sending anything, or could not deliver.
    pub fn refused(name: &str, why: &str) -> Self {
        Self {
            accepted: false,
            text: format!("{name}: rejected: {why}"),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::Rejection;

    fn names() -> ParamNames {
        ParamNames::new("x", false)
    }

    #[test]
    fn every_name_maps_back_to_its_target() {
        let names = ParamNames::new("x", true);
        for target in names.targets() {
            assert_eq!(names.target(&names.name(target)), Some(target));
        }
        assert_eq!(names.name(Target::Gain(GainKey::Kp)), "/pneuma/x/gains/kp");
        assert_eq!(names.targets().len(), 8);
        assert_eq!(ParamNames::new("x", false).targets().len(), 7);
    }

    #[test]
    fn values_become_commands() {
        let n = names();
        assert_eq!(
            n.command("/pneuma/x/gains/kp", Some(&ParameterValue::Float64(55.5))),
            Ok(Command::SetGain {
                key: GainKey::Kp,
                value: 55.5
            })
        );
        assert_eq!(
            n.command("/pneuma/x/gains/phi", Some(&ParameterValue::Integer(2))),
            Ok(Command::SetGain {
                key: GainKey::Phi,
                value: 2.0
            })
        );
        assert_eq!(
            n.command("/pneuma/x/law", Some(&ParameterValue::String("vsc".into()))),
            Ok(Command::SetLaw(ControlLaw::VariableStructure))
        );
        assert_eq!(
            n.command("/pneuma/x/adaptation", Some(&ParameterValue::Bool(false))),
            Ok(Command::Adaptation(AdaptationMode::Off))
        );
    }

    #[test]
    fn bad_writes_are_refused_with_the_reason() {
        let n = names();
        assert_eq!(
            n.command("/pneuma/x/gains/ki", Some(&ParameterValue::Float64(1.0))),
            Err(MapError::Unknown("/pneuma/x/gains/ki".into()))
        );
        assert!(matches!(
            n.command("/pneuma/x/gains/kp", Some(&ParameterValue::Bool(true))),
            Err(MapError::WrongType { .. })
        ));
        assert!(matches!(
            n.command("/pneuma/x/gains/kp", None),
            Err(MapError::WrongType { .. })
        ));
        assert_eq!(
            n.command("/pneuma/x/law", Some(&ParameterValue::String("pid".into()))),
            Err(MapError::UnknownLaw("pid".into()))
        );
    }

    #[test]
    fn operator_commands_only_when_enabled() {
        let arm = ParameterValue::String("arm".into());
        assert_eq!(
            names().command("/pneuma/x/machine", Some(&arm)),
            Err(MapError::OperatorCommandsDisabled)
        );
        let enabled = ParamNames::new("x", true);
        assert_eq!(
            enabled.command("/pneuma/x/machine", Some(&arm)),
            Ok(Command::Arm)
        );
        assert_eq!(
            enabled.command(
                "/pneuma/x/machine",
                Some(&ParameterValue::String(" Reset ".into()))
            ),
            Ok(Command::Reset)
        );
        assert!(matches!(
            enabled.command(
                "/pneuma/x/machine",
                Some(&ParameterValue::String("fly".into()))
            ),
            Err(MapError::UnknownMachineCommand(_))
        ));
    }

    #[test]
    fn the_snapshot_follows_the_daemon_and_accepted_commands() {
        let mut snapshot = Snapshot::default();
        let n = names();
        // unknown values are left out (Parameter with no value)
        assert!(n
            .parameters(&[], &snapshot)
            .iter()
            .all(|p| p.value.is_none()));
        snapshot.update_diagnostics(&Diagnostics::default());
        assert_eq!(snapshot.gains, None, "zeros are no gains");
        snapshot.update_diagnostics(&Diagnostics {
            gains: [40.0, 100.0, 50.0, 2e8, 2e6],
            ..Diagnostics::default()
        });
        snapshot.update_state(&StateSample {
            law: ControlLaw::Proportional as u32,
            adaptation_on: 1,
            machine_state: MachineState::Running as u32,
            ..StateSample::default()
        });
        let kp = Target::Gain(GainKey::Kp);
        assert_eq!(
            n.parameter(kp, &snapshot),
            Parameter::float64("/pneuma/x/gains/kp", 40.0)
        );
        let command = Command::SetGain {
            key: GainKey::Kp,
            value: 60.0,
        };
        let accepted = CommandResponse::accepted(1, MachineState::Running, "kp = 60");
        snapshot.apply_accepted(&command, &accepted);
        assert_eq!(snapshot.gain(GainKey::Kp), Some(60.0));
        assert_eq!(snapshot.gain(GainKey::Kd), Some(100.0));
        snapshot.apply_accepted(
            &Command::SetLaw(ControlLaw::VariableStructure),
            &CommandResponse::accepted(2, MachineState::Running, "law vsc"),
        );
        assert_eq!(
            n.parameters(&["/pneuma/x/law".into(), "/nope".into()], &snapshot),
            vec![Parameter::string("/pneuma/x/law", "vsc")]
        );
        assert_eq!(
            n.parameter(Target::Adaptation, &snapshot),
            Parameter::bool("/pneuma/x/adaptation", true)
        );
    }

    #[test]
    fn responses_become_status_lines() {
        let accepted = CommandResponse::accepted(1, MachineState::Running, "kp = 60");
        let outcome = Outcome::of_response("/pneuma/x/gains/kp", &accepted);
        assert!(outcome.accepted);
        assert_eq!(outcome.text, "/pneuma/x/gains/kp: accepted: kp = 60");
        let rejected = CommandResponse::rejected(
            2,
            MachineState::Running,
            &Rejection::new(RejectReason::GainOutOfRange, "kp 1e9 outside [4, 400]"),
        );
        let outcome = Outcome::of_response("/pneuma/x/gains/kp", &rejected);
        assert!(!outcome.accepted);
        assert_eq!(
            outcome.text,
            "/pneuma/x/gains/kp: rejected [gain_out_of_range]: kp 1e9 outside [4, 400]"
        );
    }
}
