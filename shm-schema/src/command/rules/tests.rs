//! Tests of the command rules: values, boundaries, states and their texts.

use super::*;

use crate::command::{GainKey, GainSet};

/// The rules' boundaries: a value exactly at a limit is accepted, one past it refused (the
/// window here is [0.25, 0.75] m, binary-exact).
#[test]
fn limits_are_inclusive_and_each_bound_is_checked_on_its_own() {
    let limits = CommandLimits {
        margin_m: 0.25,
        ..CommandLimits::default()
    };
    assert_eq!(limits.window(), (0.25, 0.75));
    let reason = |command: Command| command.validate(&limits).map_err(|r| r.reason);
    let sine = |amplitude_m, offset_m| Command::TrajectorySine {
        amplitude_m,
        omega_rad_s: 1.0,
        offset_m,
    };
    // a sine spanning the window exactly, and a hold (amplitude 0)
    assert_eq!(reason(sine(0.25, 0.5)), Ok(()));
    assert_eq!(reason(sine(0.0, 0.5)), Ok(()));
    // past the low end only, past the high end only
    assert_eq!(
        reason(sine(0.1, 0.3)),
        Err(RejectReason::TrajectoryOutsideStroke)
    );
    assert_eq!(
        reason(sine(0.1, 0.7)),
        Err(RejectReason::TrajectoryOutsideStroke)
    );
    let to = |to_m, time_s| Command::TrajectoryMove { to_m, time_s };
    assert_eq!(reason(to(0.25, 1.0)), Ok(()));
    assert_eq!(reason(to(0.75, 1.0)), Ok(()));
    assert_eq!(reason(to(0.5, limits.min_move_time_s)), Ok(()));
    assert_eq!(
        reason(to(0.5, limits.min_move_time_s * 0.99)),
        Err(RejectReason::InvalidTrajectory)
    );
    // one value not finite is enough
    assert_eq!(reason(to(0.5, f64::NAN)), Err(RejectReason::NotFinite));
    assert_eq!(reason(to(f64::INFINITY, 1.0)), Err(RejectReason::NotFinite));
}

/// Every wire code has its own snake_case name (the supervisor prints and the logger
/// records them), and the code round-trips.
#[test]
fn each_reject_reason_has_its_own_snake_case_name() {
    let reasons: Vec<RejectReason> = (0..64).filter_map(RejectReason::from_code).collect();
    assert!(reasons.len() >= 20, "{reasons:?}");
    let mut names: Vec<&str> = reasons.iter().map(|r| r.name()).collect();
    for (reason, name) in reasons.iter().zip(&names) {
        assert_eq!(RejectReason::from_code(*reason as u32), Some(*reason));
        assert!(
            !name.is_empty() && name.chars().all(|c| c.is_ascii_lowercase() || c == '_'),
            "{reason:?}: {name:?}"
        );
    }
    assert_eq!(RejectReason::LimitExceeded.name(), "limit_exceeded");
    names.sort_unstable();
    names.dedup();
    assert_eq!(names.len(), reasons.len(), "names are not distinct");
}

#[test]
fn value_rules() {
    let limits = CommandLimits::default();
    let reason = |command: Command| command.validate(&limits).map_err(|r| r.reason);
    assert_eq!(
        reason(Command::SetGain {
            key: GainKey::Kd,
            value: -1.0
        }),
        Err(RejectReason::NonPositiveGain)
    );
    assert_eq!(
        reason(Command::SetGain {
            key: GainKey::Kd,
            value: f64::NAN
        }),
        Err(RejectReason::NotFinite)
    );
    assert_eq!(
        reason(Command::SetGain {
            key: GainKey::Kd,
            value: 50.0
        }),
        Ok(())
    );
    let sine = |amplitude_m, offset_m| Command::TrajectorySine {
        amplitude_m,
        omega_rad_s: 2.0,
        offset_m,
    };
    assert_eq!(reason(sine(0.45, 0.5)), Ok(()));
    assert_eq!(
        reason(sine(0.6, 0.5)),
        Err(RejectReason::TrajectoryOutsideStroke)
    );
    assert_eq!(
        reason(sine(0.1, 0.95)),
        Err(RejectReason::TrajectoryOutsideStroke)
    );
    assert_eq!(
        reason(sine(-0.1, 0.5)),
        Err(RejectReason::InvalidTrajectory)
    );
    assert_eq!(
        reason(Command::TrajectorySine {
            amplitude_m: 0.1,
            omega_rad_s: 0.0,
            offset_m: 0.5
        }),
        Err(RejectReason::InvalidTrajectory)
    );
    assert_eq!(
        reason(Command::TrajectoryMove {
            to_m: 1.2,
            time_s: 1.0
        }),
        Err(RejectReason::TrajectoryOutsideStroke)
    );
    assert_eq!(
        reason(Command::TrajectoryMove {
            to_m: 0.2,
            time_s: 0.0
        }),
        Err(RejectReason::InvalidTrajectory)
    );
    assert_eq!(
        reason(Command::TrajectoryMove {
            to_m: 0.2,
            time_s: 1.0
        }),
        Ok(())
    );
    let short = CommandLimits {
        stroke_m: 0.2,
        ..limits
    };
    assert_eq!(
        Command::TrajectoryMove {
            to_m: 0.5,
            time_s: 1.0
        }
        .validate(&short)
        .map_err(|r| r.reason),
        Err(RejectReason::TrajectoryOutsideStroke)
    );
}

#[test]
fn state_rules() {
    assert_eq!(Command::Arm.check_state(MachineState::Ready), Ok(()));
    assert_eq!(
        Command::Arm
            .check_state(MachineState::Fault)
            .unwrap_err()
            .reason,
        RejectReason::ArmWhileFaulted
    );
    assert_eq!(
        Command::Arm
            .check_state(MachineState::Boot)
            .unwrap_err()
            .reason,
        RejectReason::NotReady
    );
    assert_eq!(Command::Reset.check_state(MachineState::Fault), Ok(()));
    assert_eq!(
        Command::Reset
            .check_state(MachineState::Ready)
            .unwrap_err()
            .reason,
        RejectReason::NotFaulted
    );
    assert_eq!(Command::Disarm.check_state(MachineState::Fault), Ok(()));
}

#[test]
fn sines_beyond_the_axis_are_rejected_naming_the_limit() {
    let limits = CommandLimits::default();
    let r = Command::TrajectorySine {
        amplitude_m: 0.45,
        omega_rad_s: 50.0,
        offset_m: 0.5,
    }
    .validate(&limits)
    .unwrap_err();
    assert_eq!(r.reason, RejectReason::LimitExceeded);
    assert_eq!(
        r.text,
        "peak speed 22.5 m/s exceeds limits.max_speed_mps = 2 m/s"
    );
    // 0.04 m at 30 rad/s: 1.2 m/s, 36 m/s^2; at 40 rad/s 1.6 m/s, 64 m/s^2 (> 50)
    let limits = CommandLimits {
        max_acceleration_mps2: 50.0,
        ..limits
    };
    let sine = |omega_rad_s| Command::TrajectorySine {
        amplitude_m: 0.04,
        omega_rad_s,
        offset_m: 0.5,
    };
    assert_eq!(sine(30.0).validate(&limits), Ok(()));
    let r = sine(40.0).validate(&limits).unwrap_err();
    assert!(
        r.text.contains("limits.max_acceleration_mps2 = 50"),
        "{}",
        r.text
    );
}

#[test]
fn a_gain_set_is_checked_whole() {
    let limits = CommandLimits::default();
    let set = GainSet::default()
        .with(GainKey::Kp, 50.0)
        .with(GainKey::Phi, -1.0);
    let r = Command::SetGains(set).validate(&limits).unwrap_err();
    assert_eq!(r.reason, RejectReason::NonPositiveGain);
    assert!(r.text.contains("phi") && r.text.contains("nothing applied"));
    let r = Command::SetGain {
        key: GainKey::Kp,
        value: 1e9,
    }
    .validate(&limits)
    .unwrap_err();
    assert_eq!(r.reason, RejectReason::GainOutOfRange);
    assert_eq!(r.text, "kp 1000000000 exceeds limits.gains.kp = 400");
    assert_eq!(
        Command::SetGains(GainSet::default())
            .validate(&limits)
            .map_err(|r| r.reason),
        Err(RejectReason::UnknownGain)
    );
}

#[test]
fn the_state_table() {
    use MachineState::*;
    let sine = Command::TrajectorySine {
        amplitude_m: 0.1,
        omega_rad_s: 1.0,
        offset_m: 0.5,
    };
    let gains = Command::SetGains(GainSet::default().with(GainKey::Kp, 50.0));
    let reason = |c: Command, s: MachineState| c.check_state(s).map_err(|r| r.reason);
    for state in [Boot, PreOperational, Ready, Running, Fault] {
        assert_eq!(reason(Command::Disarm, state), Ok(()));
        assert_eq!(reason(gains, state), Ok(()));
        assert_eq!(
            reason(Command::Adaptation(crate::AdaptationMode::Off), state),
            Ok(())
        );
        let trajectory_ok = matches!(state, Ready | Running);
        assert_eq!(
            reason(sine, state),
            if trajectory_ok {
                Ok(())
            } else {
                Err(RejectReason::WrongState)
            }
        );
    }
    let r = sine.check_state(Fault).unwrap_err();
    assert!(r.text.contains("state Fault"), "{}", r.text);
    // each refusal's text says why, naming the state where it matters
    let text = |c: Command, s: MachineState| c.check_state(s).unwrap_err().text;
    assert_eq!(text(Command::Reset, Ready), "nothing to reset in Ready");
    assert_eq!(
        text(Command::Arm, PreOperational),
        "cannot arm in PreOperational"
    );
    assert_eq!(
        text(Command::Arm, Fault),
        "cannot arm while faulted: reset first"
    );
    assert_eq!(text(Command::Arm, Running), "already running");
    assert_eq!(
        reason(Command::Arm, Running),
        Err(RejectReason::AlreadyRunning)
    );
    assert_eq!(
        reason(Command::Arm, PreOperational),
        Err(RejectReason::NotReady)
    );
}

#[test]
fn reject_reason_codes() {
    for code in 0..20 {
        if let Some(reason) = RejectReason::from_code(code) {
            assert_eq!(reason as u32, code);
        }
    }
    assert_eq!(RejectReason::from_code(15), Some(RejectReason::Busy));
    assert_eq!(RejectReason::from_code(19), Some(RejectReason::Expired));
}
