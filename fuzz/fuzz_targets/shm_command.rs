//! Fuzz target `shm_command`: the shared-memory command request decoder (shm-schema
//! `CommandRequest::from_bytes`, `decode`, `Command::validate`, `Command::check_state`), the
//! bytes a supervisor (or anything else with access to the service) sends the daemon.
//!
//! Input: raw request bytes (seeds: every command kind as `Command::to_request(..).to_bytes()`
//! lays it out, 72 bytes, native byte order; plus wrong lengths).
//!
//! Checked, besides "never panics":
//! - `from_bytes` accepts exactly `COMMAND_REQUEST_SIZE` bytes and `to_bytes` gives them back
//!   bit for bit (NaN payloads included);
//! - a decoded command's canonical request decodes to the same command (compared bit for bit);
//! - every rejection maps to a non-`None` reason;
//! - a command that passes `validate` has finite numbers, positive gains, and a trajectory inside
//!   [margin, stroke - margin] with omega in (0, max] and a move time >= the minimum;
//! - `check_state` never lets `arm` through outside Ready nor `reset` outside Fault.
#![no_main]

use libfuzzer_sys::fuzz_target;
use shm_schema::command::{
    Command, CommandLimits, CommandRequest, RejectReason, COMMAND_REQUEST_SIZE,
};
use shm_schema::MachineState;

fuzz_target!(|bytes: &[u8]| {
    let request = match CommandRequest::from_bytes(bytes) {
        Ok(request) => request,
        Err(error) => {
            assert_ne!(bytes.len(), COMMAND_REQUEST_SIZE);
            assert_eq!(error.rejection().reason, RejectReason::Malformed);
            return;
        }
    };
    assert_eq!(bytes.len(), COMMAND_REQUEST_SIZE);
    assert_eq!(
        &request.to_bytes()[..],
        bytes,
        "to_bytes(from_bytes(b)) == b"
    );

    let command = match request.decode() {
        Ok(command) => command,
        Err(error) => {
            assert_ne!(error.rejection().reason, RejectReason::None);
            return;
        }
    };
    let canonical = command.to_request(request.request_id);
    let again = canonical.decode().expect("a canonical request decodes");
    assert_eq!(
        again.to_request(request.request_id).to_bytes(),
        canonical.to_bytes(),
        "decode(to_request(c)) == c"
    );

    let limits = CommandLimits::default();
    let low = limits.margin_m;
    let high = limits.stroke_m - limits.margin_m;
    match command.validate(&limits) {
        Ok(()) => match command {
            Command::TrajectorySine {
                amplitude_m,
                omega_rad_s,
                offset_m,
            } => {
                assert!(amplitude_m.is_finite() && omega_rad_s.is_finite() && offset_m.is_finite());
                assert!(amplitude_m >= 0.0);
                assert!(omega_rad_s > 0.0 && omega_rad_s <= limits.max_omega_rad_s);
                assert!(offset_m - amplitude_m >= low && offset_m + amplitude_m <= high);
            }
            Command::TrajectoryMove { to_m, time_s } => {
                assert!(to_m.is_finite() && time_s.is_finite());
                assert!((low..=high).contains(&to_m));
                assert!(time_s >= limits.min_move_time_s);
            }
            Command::SetGain { key, value } => {
                let [min, max] = limits.gains.range(key);
                assert!(value.is_finite() && value >= min && value <= max);
            }
            Command::SetGains(set) => {
                assert!(!set.is_empty());
                for (key, value) in set.iter() {
                    let [min, max] = limits.gains.range(key);
                    assert!(value.is_finite() && value >= min && value <= max);
                }
            }
            _ => {}
        },
        Err(rejection) => assert_ne!(rejection.reason, RejectReason::None),
    }

    for state in MachineState::ALL {
        let allowed = command.check_state(state);
        match (&command, state) {
            (Command::Arm, MachineState::Ready) | (Command::Reset, MachineState::Fault) => {
                assert!(allowed.is_ok())
            }
            (Command::Arm | Command::Reset, _) => {
                let rejection = allowed.expect_err("arm only from Ready, reset only from Fault");
                assert_ne!(rejection.reason, RejectReason::None);
            }
            _ => {}
        }
    }
});
