//! The sensor fault spec of the command line, `CHANNEL:KIND[=VALUE]` ([`parse_fault_spec`]).

use super::{SensorChannel, SensorFault};

/// A fault spec that could not be parsed or is out of range.
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("fault spec '{spec}': {reason}")]
pub struct FaultSpecError {
    /// The spec as given.
    pub spec: String,
    /// What is wrong with it.
    pub reason: String,
}

/// Parses a fault spec `CHANNEL:KIND[=VALUE]`: CHANNEL one of `position`, `p1`, `p2`,
/// `supply`; KIND one of `none`, `stuck`, `offset=VALUE` (SI: m or Pa), `dropout[=PROBABILITY]`
/// (default 1). Example: `p1:offset=20000`, `position:stuck`, `p2:dropout=0.1`.
pub fn parse_fault_spec(spec: &str) -> Result<(SensorChannel, SensorFault), FaultSpecError> {
    let fail = |reason: String| FaultSpecError {
        spec: spec.to_string(),
        reason,
    };
    let (channel_name, kind) = spec
        .split_once(':')
        .ok_or_else(|| fail("expected CHANNEL:KIND, e.g. p1:stuck".into()))?;
    let channel = SensorChannel::ALL
        .into_iter()
        .find(|c| c.name() == channel_name.trim())
        .ok_or_else(|| {
            fail(format!(
                "unknown channel '{channel_name}' (expected position, p1, p2 or supply)"
            ))
        })?;
    let (kind_name, value) = match kind.split_once('=') {
        Some((k, v)) => (k.trim(), Some(v.trim())),
        None => (kind.trim(), None),
    };
    let number = |v: &str| -> Result<f64, FaultSpecError> {
        v.parse::<f64>()
            .ok()
            .filter(|x| x.is_finite())
            .ok_or_else(|| fail(format!("'{v}' is not a finite number")))
    };
    let fault = match (kind_name, value) {
        ("none", None) => SensorFault::Healthy,
        ("stuck", None) => SensorFault::Stuck,
        ("offset", Some(v)) => SensorFault::Offset(number(v)?),
        ("offset", None) => return Err(fail("offset needs a value: offset=VALUE".into())),
        ("dropout", None) => SensorFault::Dropout(1.0),
        ("dropout", Some(v)) => {
            let p = number(v)?;
            if !(0.0..=1.0).contains(&p) {
                return Err(fail(format!(
                    "dropout probability must be in [0, 1], got {p}"
                )));
            }
            SensorFault::Dropout(p)
        }
        ("none" | "stuck", Some(_)) => {
            return Err(fail(format!("{kind_name} takes no value")));
        }
        _ => {
            return Err(fail(format!(
                "unknown fault '{kind_name}' (expected none, stuck, offset=VALUE or dropout[=P])"
            )))
        }
    };
    Ok((channel, fault))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn fault_specs_parse_and_bad_ones_say_why() {
        assert_eq!(
            parse_fault_spec("p1:offset=2e4"),
            Ok((SensorChannel::P1, SensorFault::Offset(2e4)))
        );
        assert_eq!(
            parse_fault_spec("position:stuck"),
            Ok((SensorChannel::Position, SensorFault::Stuck))
        );
        assert_eq!(
            parse_fault_spec("supply:dropout"),
            Ok((SensorChannel::Supply, SensorFault::Dropout(1.0)))
        );
        assert_eq!(
            parse_fault_spec("p2:none"),
            Ok((SensorChannel::P2, SensorFault::Healthy))
        );
        for (spec, needle) in [
            ("p3:stuck", "unknown channel"),
            ("p1", "CHANNEL:KIND"),
            ("p1:dropout=2", "probability"),
            ("p1:offset", "needs a value"),
            ("p1:offset=abc", "not a finite number"),
            ("p1:melted", "unknown fault"),
        ] {
            let err = parse_fault_spec(spec).unwrap_err().to_string();
            assert!(err.contains(needle), "{spec}: {err}");
        }
    }
}
