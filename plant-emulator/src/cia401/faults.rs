//! The faults of the CiA 401 node: which `--fault` SPECs apply to this profile
//! ([`Cia401Fault`]; the grammar is [`crate::daq::fault_spec`]'s plus `ignore-consumer`), the
//! schedule by node time, and the faults in force ([`Cia401Faults`]).
//!
//! | SPEC | effect on the bus |
//! |---|---|
//! | `drop-tpdo:FRACTION` | each TPDO frame is dropped with this probability (seeded); a window: `drop-tpdo:1@START`, switched off by the fault control frame |
//! | `duplicate-tpdo` | each TPDO is sent twice |
//! | `delay-tpdo:DURATION` | TPDOs go out DURATION (wall time) late, after the SYNC window |
//! | `stuck-sensor`, `offset-sensor`, `dropout-sensor` | as for the pneuma profile, on 0x6401:1..4 (an offset beyond the range saturates: out-of-range values) |
//! | `silent`, `silent-after:DURATION` | the module sends nothing (still listens) |
//! | `no-heartbeat` | the heartbeat (0x1017) stops |
//! | `stuck-valve:OPENING` | the valve stays at OPENING whatever 0x6411:1 says |
//! | `emcy:CODE` | one EMCY with CODE |
//! | `no-emcy` | no EMCY is sent |
//! | `ignore-consumer` | the heartbeat consumer (0x1016) never fires: a module whose master watchdog is broken |
//!
//! Refused under `--profile cia401` (they need the pneuma frames' CRC, counter or enable
//! bit): `corrupt-crc`, `freeze-counter`, `ignore-enable`, `safe-state`, `second-master`.
//!
//! The fault control frame (0x680 + node id) works as for the pneuma profile; kind code
//! [`IGNORE_CONSUMER_CODE`] (17) switches `ignore-consumer`.

use serde::Serialize;

use crate::daq::fault_spec::{FaultKind, FaultSpec, FaultSpecError};

/// Kind code of `ignore-consumer` in the fault control frame (byte 1).
pub const IGNORE_CONSUMER_CODE: u8 = 17;

/// A fault of the CiA 401 node.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(untagged)]
pub enum Cia401Fault {
    /// A fault of the shared grammar that applies here.
    Common(FaultKind),
    /// `ignore-consumer`.
    IgnoreConsumer,
}

impl Cia401Fault {
    /// The SPEC text (without START).
    pub fn spec(&self) -> String {
        match self {
            Cia401Fault::Common(kind) => kind.spec(),
            Cia401Fault::IgnoreConsumer => "ignore-consumer".into(),
        }
    }

    /// `kind` if it applies to a CiA 401 module, else why not.
    pub fn from_kind(kind: FaultKind) -> Result<Self, String> {
        match kind {
            FaultKind::CorruptCrc
            | FaultKind::FreezeCounter
            | FaultKind::IgnoreEnable
            | FaultKind::SafeState
            | FaultKind::SecondMaster => Err(format!(
                "{} is a fault of the pneuma profile (its CRC, counter, enable bit or safe \
                 state); it does not apply under --profile cia401",
                kind.name()
            )),
            other => Ok(Cia401Fault::Common(other)),
        }
    }
}

/// A fault and when it switches on (node time, s).
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct Cia401FaultSpec {
    /// What goes wrong.
    pub fault: Cia401Fault,
    /// Node time at which it switches on, s.
    pub start_s: f64,
}

impl Cia401FaultSpec {
    /// Parses `KIND[:ARGS][@START]` for the CiA 401 profile (see the module docs).
    pub fn parse(text: &str) -> Result<Self, FaultSpecError> {
        let error = |reason: String| FaultSpecError {
            spec: text.to_string(),
            reason,
        };
        let (body, start) = match text.rsplit_once('@') {
            Some((body, start)) => (body, Some(start)),
            None => (text, None),
        };
        if body.trim() == "ignore-consumer" {
            let start_s = match start {
                Some(s) => {
                    crate::daq::parse_duration_s(s).map_err(|e| error(format!("START: {e}")))?
                }
                None => 0.0,
            };
            return Ok(Cia401FaultSpec {
                fault: Cia401Fault::IgnoreConsumer,
                start_s,
            });
        }
        let spec = FaultSpec::parse(text)?;
        Ok(Cia401FaultSpec {
            fault: Cia401Fault::from_kind(spec.kind).map_err(error)?,
            start_s: spec.start_s,
        })
    }
}

/// Faults in force that act on frames or the valve (sensor faults live in the SensorModel).
#[derive(Debug, Clone, Copy, Default, PartialEq)]
pub struct Cia401Faults {
    pub drop_tpdo: Option<f64>,
    pub duplicate_tpdo: bool,
    pub delay_tpdo_ns: Option<u64>,
    pub silent: bool,
    pub no_heartbeat: bool,
    pub stuck_valve: Option<f64>,
    pub no_emcy: bool,
    pub ignore_consumer: bool,
}

/// The `--fault` specs by their start in node time, each switched on once.
#[derive(Debug, Clone)]
pub struct Cia401Schedule {
    /// (start, ns; the fault), sorted by start (stable).
    entries: Vec<(u64, Cia401Fault)>,
    next: usize,
}

impl Cia401Schedule {
    /// The schedule of `faults`.
    pub fn new(faults: &[Cia401FaultSpec]) -> Self {
        let mut entries: Vec<(u64, Cia401Fault)> = faults
            .iter()
            .map(|f| ((f.start_s * 1e9).round() as u64, f.fault))
            .collect();
        entries.sort_by_key(|(start, _)| *start);
        Cia401Schedule { entries, next: 0 }
    }

    /// The next fault whose start has come at node time `now_ns` (each once).
    pub fn next_due(&mut self, now_ns: u64) -> Option<Cia401Fault> {
        let &(start_ns, fault) = self.entries.get(self.next)?;
        if start_ns > now_ns {
            return None;
        }
        self.next += 1;
        Some(fault)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pneuma_only_faults_are_refused_with_a_reason() {
        for spec in [
            "corrupt-crc",
            "freeze-counter",
            "ignore-enable",
            "safe-state",
            "second-master",
        ] {
            let error = Cia401FaultSpec::parse(spec).unwrap_err().to_string();
            assert!(error.contains("--profile cia401"), "{spec}: {error}");
        }
        for spec in [
            "drop-tpdo:0.5",
            "delay-tpdo:20ms",
            "silent@1s",
            "no-heartbeat",
            "stuck-sensor:p1",
            "offset-sensor:position:2",
            "no-emcy",
            "emcy:0x1000",
        ] {
            assert!(Cia401FaultSpec::parse(spec).is_ok(), "{spec}");
        }
        let f = Cia401FaultSpec::parse("ignore-consumer@2ms").unwrap();
        assert_eq!(f.fault, Cia401Fault::IgnoreConsumer);
        assert!((f.start_s - 0.002).abs() < 1e-12);
        assert!(Cia401FaultSpec::parse("ignore-consumer@x").is_err());
        assert!(Cia401FaultSpec::parse("melt").is_err());
    }
}
