//! One-shot commands: argument parsing into [`shm_schema::Command`]s and printing answers.

use shm_schema::{CommandResponse, GainKey, MachineState, RejectReason};

/// Parses `KEY=VALUE` (e.g. `kp=120`, `phi=2e6`) for `gains`.
pub fn parse_gain_assignment(text: &str) -> Result<(GainKey, f64), String> {
    let (key, value) = text
        .split_once('=')
        .ok_or_else(|| format!("expected KEY=VALUE, got {text:?}"))?;
    let names: Vec<&str> = GainKey::ALL.iter().map(|key| key.name()).collect();
    let key = GainKey::from_name(key.trim())
        .ok_or_else(|| format!("unknown gain {key:?}; known: {}", names.join(", ")))?;
    let value: f64 = value
        .trim()
        .parse()
        .map_err(|_| format!("gain {} needs a number, got {value:?}", key.name()))?;
    Ok((key, value))
}

/// One line describing a response, e.g. `accepted: armed (state Running)` or
/// `rejected [arm_while_faulted]: cannot arm while faulted: reset first (state Fault)`.
pub fn describe_response(response: &CommandResponse) -> String {
    let state =
        MachineState::from_code(response.machine_state).map_or("unknown", MachineState::name);
    if response.is_accepted() {
        format!("accepted: {} (state {state})", response.text)
    } else {
        let reason = response
            .reject_reason()
            .map_or("unknown_reason", RejectReason::name);
        format!("rejected [{reason}]: {} (state {state})", response.text)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use shm_schema::Rejection;

    #[test]
    fn gain_assignments() {
        assert_eq!(parse_gain_assignment("kp=120"), Ok((GainKey::Kp, 120.0)));
        assert_eq!(
            parse_gain_assignment("PHI = 2e6"),
            Ok((GainKey::Phi, 2.0e6))
        );
        assert_eq!(
            parse_gain_assignment("lambda=-3"),
            Ok((GainKey::Lambda, -3.0))
        );
        assert!(parse_gain_assignment("kp")
            .unwrap_err()
            .contains("KEY=VALUE"));
        assert!(parse_gain_assignment("ki=1")
            .unwrap_err()
            .contains("unknown gain"));
        assert!(parse_gain_assignment("kd=fast")
            .unwrap_err()
            .contains("number"));
    }

    #[test]
    fn responses_are_described() {
        let accepted = CommandResponse::accepted(1, MachineState::Running, "armed");
        assert_eq!(
            describe_response(&accepted),
            "accepted: armed (state Running)"
        );
        let rejected = CommandResponse::rejected(
            1,
            MachineState::Fault,
            &Rejection::new(RejectReason::ArmWhileFaulted, "reset first"),
        );
        assert_eq!(
            describe_response(&rejected),
            "rejected [arm_while_faulted]: reset first (state Fault)"
        );
    }
}
