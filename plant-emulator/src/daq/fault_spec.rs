//! The faults the DAQ node can inject (`pneuma-plant serve --fault SPEC`): what can go wrong on
//! a real CAN I/O module, each observable on the bus; [`FaultKind`], [`FaultSpec`] and the SPEC
//! text. Switching them at run time is [`super::fault_control`]; their effects on frames are
//! `node/tpdo.rs` and [`super::schedule`].
//!
//! # SPEC grammar
//!
//! `KIND[:ARGS][@START]`, where START is the node time at which the fault switches on (default
//! 0, i.e. at once). Node time is plant time: in `--clock sync-stepped` it is `j T` at the
//! j-th SYNC (the first SYNC is j = 0), in `--clock realtime` the wall time since the node
//! started. DURATION values take a unit suffix `us`, `ms` or `s` (a bare number is seconds).
//!
//! | SPEC | effect on the bus |
//! |---|---|
//! | `drop-tpdo:FRACTION` | each TPDO1/TPDO2 frame is dropped with this probability (0..=1, seeded) |
//! | `duplicate-tpdo` | each TPDO is sent twice (the receiver sees a repeated counter) |
//! | `delay-tpdo:DURATION` | TPDOs go out DURATION (wall time, 0 < DURATION <= 10 s) after the SYNC |
//! | `corrupt-crc` | TPDO CRC bytes are inverted (the receiver sees a wrong CRC) |
//! | `freeze-counter` | TPDO counters stay at the value they had when the fault switched on (valid CRC) |
//! | `stuck-sensor:CHANNEL` | the channel's reading freezes (CHANNEL: position, p1, p2, supply) |
//! | `offset-sensor:CHANNEL:VALUE` | VALUE (SI: m or Pa) is added to the channel before quantization |
//! | `dropout-sensor:CHANNEL[:PROBABILITY]` | the channel reads 0 counts (open wire) with this probability per sample (default 1); a pressure at 0 counts sets TPDO2's sensor-fault bit and sends EMCY 0x7300 |
//! | `silent-after:DURATION` | from node time DURATION on, the node sends nothing at all (no TPDO, heartbeat or EMCY) but still listens; the same as `silent@DURATION` |
//! | `silent` | as above, from START |
//! | `no-heartbeat` | heartbeats stop (TPDOs go on) |
//! | `stuck-valve:OPENING` | the valve stays at OPENING (-1..=1) whatever the RPDOs or the safe state say |
//! | `emcy:CODE` | one EMCY with this error code (e.g. `emcy:0x7300`) when the fault switches on |
//! | `ignore-enable` | RPDO enable bits are taken as clear: the output stays disabled (u = 0, TPDO2 `status_enabled` clear) whatever the master sends |
//! | `no-emcy` | EMCY frames are not sent (lost on the way: a gateway, UDP) |
//! | `safe-state` | once: the node enters its safe state as on an expired RPDO deadline (u = 0, EMCY 0x8250 unless `no-emcy`, `status_safe_state` set until a new enable edge) |
//! | `second-master` | once: the node puts an RPDO1 (u = 0, enable clear) on the bus as another master would |
//!
//! Examples: `drop-tpdo:0.1`, `delay-tpdo:300us`, `offset-sensor:p1:20000`,
//! `corrupt-crc@1.5s`, `silent-after:2s`, `stuck-valve:0.3@0.5s`.
//!
//! At run time faults are switched by the fault control frame ([`super::fault_control`]).

use serde::Serialize;

use crate::sensors::SensorChannel;

/// Longest TPDO delay accepted, s.
pub const MAX_TPDO_DELAY_S: f64 = 10.0;

/// One kind of fault with its parameter. See the module docs for the effects.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
#[serde(tag = "kind", rename_all = "kebab-case")]
pub enum FaultKind {
    /// Drop each TPDO frame with probability `fraction` (0..=1).
    DropTpdo { fraction: f64 },
    /// Send each TPDO twice.
    DuplicateTpdo,
    /// Send TPDOs `delay_s` (wall time) after the SYNC.
    DelayTpdo { delay_s: f64 },
    /// Invert the CRC byte of each TPDO.
    CorruptCrc,
    /// Keep the TPDO counter at its value when the fault switched on.
    FreezeCounter,
    /// Freeze a sensor channel.
    StuckSensor { channel: SensorChannel },
    /// Add `offset` (SI, m or Pa) to a channel.
    OffsetSensor { channel: SensorChannel, offset: f64 },
    /// A channel reads 0 counts with `probability` per sample.
    DropoutSensor {
        channel: SensorChannel,
        probability: f64,
    },
    /// Send nothing.
    Silent,
    /// Send no heartbeat.
    NoHeartbeat,
    /// The valve stays at `opening` (-1..=1).
    StuckValve { opening: f64 },
    /// One EMCY with `code` when switched on.
    Emcy { code: u16 },
    /// Take every RPDO's enable bit as clear.
    IgnoreEnable,
    /// Send no EMCY.
    NoEmcy,
    /// Enter the RPDO-timeout safe state once, now.
    SafeState,
    /// Send one RPDO1 as another master.
    SecondMaster,
}

/// A fault and when it switches on.
#[derive(Debug, Clone, Copy, PartialEq, Serialize)]
pub struct FaultSpec {
    /// What goes wrong.
    #[serde(flatten)]
    pub kind: FaultKind,
    /// Node time at which it switches on, s (0 = at once).
    pub start_s: f64,
}

/// A SPEC that cannot be parsed; the message names the part that is wrong.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("fault spec '{spec}': {reason}")]
pub struct FaultSpecError {
    /// The spec as given.
    pub spec: String,
    /// What is wrong.
    pub reason: String,
}

/// A duration `300us`, `2ms`, `1.5s` or a bare number of seconds, in s.
pub fn parse_duration_s(text: &str) -> Result<f64, String> {
    let t = text.trim();
    let (number, scale) = if let Some(n) = t.strip_suffix("us") {
        (n, 1e-6)
    } else if let Some(n) = t.strip_suffix("ms") {
        (n, 1e-3)
    } else if let Some(n) = t.strip_suffix('s') {
        (n, 1.0)
    } else {
        (t, 1.0)
    };
    match number.trim().parse::<f64>() {
        Ok(x) if x.is_finite() && x >= 0.0 => Ok(x * scale),
        _ => Err(format!(
            "'{t}' is not a duration (a number >= 0 with us, ms or s)"
        )),
    }
}

fn parse_channel(text: &str) -> Result<SensorChannel, String> {
    SensorChannel::ALL
        .into_iter()
        .find(|c| c.name() == text.trim())
        .ok_or_else(|| format!("unknown channel '{text}' (expected position, p1, p2 or supply)"))
}

fn parse_number(text: &str, what: &str) -> Result<f64, String> {
    match text.trim().parse::<f64>() {
        Ok(x) if x.is_finite() => Ok(x),
        _ => Err(format!("{what} '{}' is not a finite number", text.trim())),
    }
}

fn parse_probability(text: &str, what: &str) -> Result<f64, String> {
    let p = parse_number(text, what)?;
    if (0.0..=1.0).contains(&p) {
        Ok(p)
    } else {
        Err(format!("{what} must be in [0, 1], got {p}"))
    }
}

fn parse_emcy_code(text: &str) -> Result<u16, String> {
    let t = text.trim();
    let parsed = match t.strip_prefix("0x").or_else(|| t.strip_prefix("0X")) {
        Some(hex) => u16::from_str_radix(hex, 16),
        None => t.parse::<u16>(),
    };
    parsed.map_err(|_| format!("EMCY code '{t}' is not a 16-bit number (e.g. 0x7300)"))
}

impl FaultKind {
    /// The kind's name in specs (`drop-tpdo`, ...).
    pub fn name(&self) -> &'static str {
        self.code().name()
    }

    /// The sensor channel of a sensor fault.
    pub fn channel(&self) -> Option<SensorChannel> {
        match self {
            FaultKind::StuckSensor { channel }
            | FaultKind::OffsetSensor { channel, .. }
            | FaultKind::DropoutSensor { channel, .. } => Some(*channel),
            _ => None,
        }
    }

    /// The SPEC text of this fault (without START).
    pub fn spec(&self) -> String {
        match *self {
            FaultKind::DropTpdo { fraction } => format!("drop-tpdo:{fraction}"),
            FaultKind::DelayTpdo { delay_s } => format!("delay-tpdo:{}us", delay_s * 1e6),
            FaultKind::StuckSensor { channel } => format!("stuck-sensor:{}", channel.name()),
            FaultKind::OffsetSensor { channel, offset } => {
                format!("offset-sensor:{}:{offset}", channel.name())
            }
            FaultKind::DropoutSensor {
                channel,
                probability,
            } => format!("dropout-sensor:{}:{probability}", channel.name()),
            FaultKind::StuckValve { opening } => format!("stuck-valve:{opening}"),
            FaultKind::Emcy { code } => format!("emcy:0x{code:04X}"),
            _ => self.name().to_string(),
        }
    }
}

impl FaultSpec {
    /// Parses `KIND[:ARGS][@START]` (see the module docs).
    pub fn parse(spec: &str) -> Result<FaultSpec, FaultSpecError> {
        Self::parse_inner(spec).map_err(|reason| FaultSpecError {
            spec: spec.to_string(),
            reason,
        })
    }

    fn parse_inner(spec: &str) -> Result<FaultSpec, String> {
        let (body, start) = match spec.rsplit_once('@') {
            Some((body, start)) => (
                body,
                parse_duration_s(start).map_err(|e| format!("START: {e}"))?,
            ),
            None => (spec, 0.0),
        };
        let mut parts = body.trim().splitn(2, ':');
        let name = parts.next().unwrap_or("").trim();
        let args = parts.next();
        let no_args = |kind: FaultKind| match args {
            None => Ok(kind),
            Some(_) => Err(format!("{name} takes no argument")),
        };
        let need = |what: &str| args.ok_or_else(|| format!("{name} needs {what}: {name}:{what}"));
        let mut start_s = start;
        let kind = match name {
            "drop-tpdo" => FaultKind::DropTpdo {
                fraction: parse_probability(need("FRACTION")?, "FRACTION")?,
            },
            "duplicate-tpdo" => no_args(FaultKind::DuplicateTpdo)?,
            "delay-tpdo" => {
                let delay_s = parse_duration_s(need("DURATION")?)?;
                if !(delay_s > 0.0 && delay_s <= MAX_TPDO_DELAY_S) {
                    return Err(format!("DURATION must be in (0, 10] s, got {delay_s} s"));
                }
                FaultKind::DelayTpdo { delay_s }
            }
            "corrupt-crc" => no_args(FaultKind::CorruptCrc)?,
            "freeze-counter" => no_args(FaultKind::FreezeCounter)?,
            "stuck-sensor" => FaultKind::StuckSensor {
                channel: parse_channel(need("CHANNEL")?)?,
            },
            "offset-sensor" => {
                let (channel, value) = need("CHANNEL:VALUE")?
                    .split_once(':')
                    .ok_or("offset-sensor needs CHANNEL:VALUE, e.g. offset-sensor:p1:20000")?;
                FaultKind::OffsetSensor {
                    channel: parse_channel(channel)?,
                    offset: parse_number(value, "VALUE")?,
                }
            }
            "dropout-sensor" => {
                let args = need("CHANNEL")?;
                let (channel, probability) = match args.split_once(':') {
                    Some((c, p)) => (c, parse_probability(p, "PROBABILITY")?),
                    None => (args, 1.0),
                };
                FaultKind::DropoutSensor {
                    channel: parse_channel(channel)?,
                    probability,
                }
            }
            "silent" => no_args(FaultKind::Silent)?,
            "silent-after" => {
                if spec.contains('@') {
                    return Err("silent-after:DURATION takes no @START (it is one)".into());
                }
                start_s = parse_duration_s(need("DURATION")?)?;
                FaultKind::Silent
            }
            "no-heartbeat" => no_args(FaultKind::NoHeartbeat)?,
            "stuck-valve" => {
                let opening = parse_number(need("OPENING")?, "OPENING")?;
                if !(-1.0..=1.0).contains(&opening) {
                    return Err(format!("OPENING must be in [-1, 1], got {opening}"));
                }
                FaultKind::StuckValve { opening }
            }
            "emcy" => FaultKind::Emcy {
                code: parse_emcy_code(need("CODE")?)?,
            },
            "ignore-enable" => no_args(FaultKind::IgnoreEnable)?,
            "no-emcy" => no_args(FaultKind::NoEmcy)?,
            "safe-state" => no_args(FaultKind::SafeState)?,
            "second-master" => no_args(FaultKind::SecondMaster)?,
            "" => return Err("empty spec".into()),
            other => {
                return Err(format!(
                    "unknown fault '{other}' (expected drop-tpdo, duplicate-tpdo, delay-tpdo, \
                     corrupt-crc, freeze-counter, stuck-sensor, offset-sensor, dropout-sensor, \
                     silent, silent-after, no-heartbeat, stuck-valve, emcy, ignore-enable, \
                     no-emcy, safe-state or second-master)"
                ))
            }
        };
        Ok(FaultSpec { kind, start_s })
    }

    /// The SPEC text (`KIND[:ARGS]@START`).
    pub fn spec(&self) -> String {
        if self.start_s > 0.0 {
            format!("{}@{}s", self.kind.spec(), self.start_s)
        } else {
            self.kind.spec()
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_spec_of_the_docs_parses() {
        let cases = [
            ("drop-tpdo:0.1", FaultKind::DropTpdo { fraction: 0.1 }, 0.0),
            ("duplicate-tpdo", FaultKind::DuplicateTpdo, 0.0),
            (
                "delay-tpdo:300us",
                FaultKind::DelayTpdo { delay_s: 300e-6 },
                0.0,
            ),
            ("corrupt-crc@1.5s", FaultKind::CorruptCrc, 1.5),
            ("freeze-counter@20ms", FaultKind::FreezeCounter, 0.02),
            (
                "stuck-sensor:position",
                FaultKind::StuckSensor {
                    channel: SensorChannel::Position,
                },
                0.0,
            ),
            (
                "offset-sensor:p1:20000",
                FaultKind::OffsetSensor {
                    channel: SensorChannel::P1,
                    offset: 20000.0,
                },
                0.0,
            ),
            (
                "dropout-sensor:p2",
                FaultKind::DropoutSensor {
                    channel: SensorChannel::P2,
                    probability: 1.0,
                },
                0.0,
            ),
            (
                "dropout-sensor:supply:0.25@1",
                FaultKind::DropoutSensor {
                    channel: SensorChannel::Supply,
                    probability: 0.25,
                },
                1.0,
            ),
            ("silent-after:2s", FaultKind::Silent, 2.0),
            ("silent@3ms", FaultKind::Silent, 0.003),
            ("no-heartbeat", FaultKind::NoHeartbeat, 0.0),
            (
                "stuck-valve:0.3",
                FaultKind::StuckValve { opening: 0.3 },
                0.0,
            ),
            ("emcy:0x7300", FaultKind::Emcy { code: 0x7300 }, 0.0),
            ("ignore-enable@1s", FaultKind::IgnoreEnable, 1.0),
            ("no-emcy", FaultKind::NoEmcy, 0.0),
            ("safe-state@1s", FaultKind::SafeState, 1.0),
            ("second-master@0.5s", FaultKind::SecondMaster, 0.5),
        ];
        for (spec, kind, start_s) in cases {
            let parsed = FaultSpec::parse(spec).unwrap_or_else(|e| panic!("{spec}: {e}"));
            assert_eq!(parsed.kind, kind, "{spec}");
            assert!((parsed.start_s - start_s).abs() < 1e-15, "{spec}");
            // the printed spec parses back to the same fault
            let again = FaultSpec::parse(&parsed.spec()).unwrap();
            assert_eq!(again.kind, parsed.kind, "{}", parsed.spec());
            assert!((again.start_s - parsed.start_s).abs() < 1e-12);
        }
    }

    #[test]
    fn bad_specs_say_what_is_wrong() {
        for (spec, needle) in [
            ("melt", "unknown fault"),
            ("drop-tpdo", "needs FRACTION"),
            ("drop-tpdo:1.5", "in [0, 1]"),
            ("delay-tpdo:0", "(0, 10]"),
            ("delay-tpdo:3 parsecs", "not a duration"),
            ("duplicate-tpdo:2", "takes no argument"),
            ("stuck-sensor:p3", "unknown channel"),
            ("offset-sensor:p1", "CHANNEL:VALUE"),
            ("offset-sensor:p1:lots", "not a finite number"),
            ("stuck-valve:2", "[-1, 1]"),
            ("emcy:0x1FFFF", "16-bit"),
            ("corrupt-crc@-1s", "START"),
            ("silent-after:1s@2s", "no @START"),
            ("", "empty"),
        ] {
            let error = FaultSpec::parse(spec).unwrap_err().to_string();
            assert!(error.contains(needle), "{spec}: {error}");
        }
    }
}
