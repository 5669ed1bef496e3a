//! Unit tests of the loop's command application: following-error supervision across repeated
//! trajectory commands (a stuck position sensor), bumpless trajectory starts, limits, gain sets
//! and the state table.

use super::*;
use shm_schema::Command;

/// A DAQ whose position sensor is stuck at `position_m` (pressures plausible): the fuzz
/// harness's DAQ, its position left where it is set.
use crate::command_harness::HarnessDaq as StuckDaq;

/// A sine command every 0.4 s (shorter than the 0.5 s grace) with the position sensor stuck at
/// the sine's centre: following-error supervision starts at the arm and is not restarted by
/// the commands, so `following_error` latches. (Each command used to restart the grace, and
/// the fault never came.)
#[test]
fn repeated_trajectory_commands_do_not_suspend_following_error_supervision() {
    let mut cfg = DaemonConfig::default();
    cfg.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    cfg.trajectory.hold_m = 0.5;
    let mut lp = ControlLoop::new_running(
        &cfg,
        StuckDaq { position_m: 0.5 },
        SimulatedClock::default(),
    )
    .unwrap();
    let sine = Command::TrajectorySine {
        amplitude_m: 0.3,
        omega_rad_s: 2.0,
        offset_m: 0.5,
    };
    let mut fault_cycle = None;
    for cycle in 0..4000u64 {
        if cycle % 400 == 0 && lp.state() == MachineState::Running {
            assert_eq!(lp.apply_command(sine), Ok(()), "cycle {cycle}");
        }
        let s = lp.run_cycle();
        if s.faults.contains(FaultFlags::FOLLOWING_ERROR) {
            fault_cycle = Some(cycle);
            break;
        }
    }
    // the reference leaves 0.5 m by more than 0.1 m within the first 0.4 s of every command
    // (0.6 m/s at the sine's start); the grace ends 500 cycles after the arm at cycle 0, so
    // the fault comes at the first cycle after 500 where |y - y_d| > 0.1 m
    let fault_cycle = fault_cycle.expect("following_error never latched");
    eprintln!("following_error at cycle {fault_cycle} (grace ends at 500)");
    assert!(
        (500..=1300).contains(&fault_cycle),
        "following_error at cycle {fault_cycle}"
    );
}

/// Running on a hold at 0.5 m, the sensor stuck there, following errors up to 0.9 m allowed.
fn running_hold_loop() -> ControlLoop<StuckDaq, SimulatedClock> {
    let mut cfg = DaemonConfig::default();
    cfg.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    cfg.trajectory.hold_m = 0.5;
    cfg.limits.max_following_error_m = 0.9;
    ControlLoop::new_running(
        &cfg,
        StuckDaq { position_m: 0.5 },
        SimulatedClock::default(),
    )
    .unwrap()
}

#[test]
fn a_new_trajectory_starts_from_the_present_reference_without_a_step() {
    let mut lp = running_hold_loop();
    let sine = Command::TrajectorySine {
        amplitude_m: 0.3,
        omega_rad_s: 2.0,
        offset_m: 0.5,
    };
    assert_eq!(lp.apply_command(sine), Ok(()));
    let mut previous = lp.run_cycle().reference;
    assert!((previous.position_m - 0.5).abs() < 1e-9 && previous.velocity_mps.abs() < 1e-9);
    for k in 0..3000 {
        if k == 700 {
            // mid-sine, at speed: a move from where the reference is
            let move_ = Command::TrajectoryMove {
                to_m: 0.2,
                time_s: 1.0,
            };
            assert_eq!(lp.apply_command(move_), Ok(()));
        }
        let r = lp.run_cycle().reference;
        // one period: the position moves by about v T, the velocity by about a T
        assert!(
            (r.position_m - previous.position_m).abs() <= 2.1e-3,
            "step at {k}"
        );
        assert!(
            (r.velocity_mps - previous.velocity_mps).abs() <= 0.1,
            "velocity step at {k}"
        );
        previous = r;
    }
    assert!((previous.position_m - 0.2).abs() < 1e-9);
}

#[test]
fn trajectories_beyond_the_axis_and_in_the_wrong_state_are_rejected() {
    let mut lp = running_hold_loop();
    let too_fast = Command::TrajectorySine {
        amplitude_m: 0.45,
        omega_rad_s: 50.0,
        offset_m: 0.5,
    };
    assert_eq!(lp.apply_command(too_fast), Err(RejectReason::LimitExceeded));
    // 0.45 m in 0.2 s: a peak speed of 4.9 m/s
    let too_quick = Command::TrajectoryMove {
        to_m: 0.95,
        time_s: 0.2,
    };
    assert_eq!(
        lp.apply_command(too_quick),
        Err(RejectReason::LimitExceeded)
    );
    let outside = Command::TrajectoryMove {
        to_m: 0.995,
        time_s: 2.0,
    };
    assert_eq!(
        lp.apply_command(outside),
        Err(RejectReason::TrajectoryOutsideStroke)
    );
    // nothing changed: the hold goes on
    assert_eq!(lp.run_cycle().reference.position_m, 0.5);
    // Fault: no trajectory
    lp.daq_mut().position_m = 2.0;
    assert_eq!(lp.run_cycle().state, MachineState::Fault);
    let sine = Command::TrajectorySine {
        amplitude_m: 0.1,
        omega_rad_s: 1.0,
        offset_m: 0.5,
    };
    assert_eq!(lp.apply_command(sine), Err(RejectReason::WrongState));
    assert_eq!(lp.apply_command(Command::Disarm), Ok(()));
}

#[test]
fn a_gain_set_applies_whole_and_ramps_while_running() {
    use shm_schema::{GainKey, GainSet};
    let mut lp = running_hold_loop();
    let kp0 = lp.controller().settings().controller.k_p_per_s;
    // kp fine, phi not: nothing applied
    let half = GainSet::default()
        .with(GainKey::Kp, 50.0)
        .with(GainKey::Phi, -1.0);
    assert_eq!(
        lp.apply_command(Command::SetGains(half)),
        Err(RejectReason::NonPositiveGain)
    );
    assert_eq!(lp.controller().settings().controller.k_p_per_s, kp0);
    let crazy = Command::SetGain {
        key: GainKey::Kp,
        value: 1e9,
    };
    assert_eq!(lp.apply_command(crazy), Err(RejectReason::GainOutOfRange));
    // a good set ramps over limits.gain_ramp_s = 0.5 s (500 cycles)
    let set = GainSet::default()
        .with(GainKey::Kp, 80.0)
        .with(GainKey::Lambda, 60.0);
    assert_eq!(lp.apply_command(Command::SetGains(set)), Ok(()));
    for _ in 0..250 {
        lp.run_cycle();
    }
    let mid = lp.controller().settings().controller;
    assert!(
        mid.k_p_per_s > kp0 && mid.k_p_per_s < 80.0,
        "{}",
        mid.k_p_per_s
    );
    assert!(mid.lambda_per_s > 50.0 && mid.lambda_per_s < 60.0);
    for _ in 0..260 {
        lp.run_cycle();
    }
    let end = lp.controller().settings().controller;
    assert_eq!((end.k_p_per_s, end.lambda_per_s), (80.0, 60.0));
    assert_eq!(lp.gain_target(), None);
    // outside Running: at once
    assert_eq!(lp.apply_command(Command::Disarm), Ok(()));
    let kd = Command::SetGain {
        key: GainKey::Kd,
        value: 120.0,
    };
    assert_eq!(lp.apply_command(kd), Ok(()));
    assert_eq!(lp.controller().settings().controller.k_d_n_s_per_m, 120.0);
}

/// The cycle sample carries the gains a set ends at from the cycle after it, through the ramp
/// (what diagnostics publishes and the Foxglove parameters show), in GainKey order.
#[test]
fn the_cycle_sample_carries_the_gains_set() {
    use shm_schema::{GainKey, GainSet};
    let mut lp = running_hold_loop();
    let before = super::gain_values(&lp.controller().settings().controller);
    assert_eq!(lp.run_cycle().gains, before);
    let set = GainSet::default()
        .with(GainKey::Kp, 80.0)
        .with(GainKey::Phi, 3e6);
    assert_eq!(lp.apply_command(Command::SetGains(set)), Ok(()));
    let expected = [80.0, before[1], before[2], before[3], 3e6];
    // ramping (0.5 s): the sample says where it goes, the controller is still on the way
    assert_eq!(lp.run_cycle().gains, expected);
    assert!(lp.controller().settings().controller.k_p_per_s < 80.0);
    for _ in 0..600 {
        lp.run_cycle();
    }
    assert_eq!(lp.run_cycle().gains, expected);
}

/// Every gain of a ramp moves linearly from its old to its new value (none jumps to its
/// target at the start), and the ramp ends at the target.
#[test]
fn every_gain_of_a_ramp_moves_linearly() {
    use pneumatics::ControllerConfig;
    let from = ControllerConfig::default();
    let to = ControllerConfig {
        k_d_n_s_per_m: from.k_d_n_s_per_m * 2.0,
        lambda_per_s: from.lambda_per_s * 2.0,
        k_p_per_s: from.k_p_per_s * 2.0,
        vs_gain_pa_per_s: from.vs_gain_pa_per_s * 2.0,
        vs_boundary_layer_pa: from.vs_boundary_layer_pa * 2.0,
        ..from
    };
    let ramp = commands::GainRamp {
        from,
        to,
        start_cycle: 100,
        cycles: 10,
    };
    let mid = ramp.at(105);
    let half = |a: f64, b: f64| (a + b) / 2.0;
    assert_eq!(
        mid.k_d_n_s_per_m,
        half(from.k_d_n_s_per_m, to.k_d_n_s_per_m)
    );
    assert_eq!(mid.lambda_per_s, half(from.lambda_per_s, to.lambda_per_s));
    assert_eq!(mid.k_p_per_s, half(from.k_p_per_s, to.k_p_per_s));
    assert_eq!(
        mid.vs_gain_pa_per_s,
        half(from.vs_gain_pa_per_s, to.vs_gain_pa_per_s)
    );
    assert_eq!(
        mid.vs_boundary_layer_pa,
        half(from.vs_boundary_layer_pa, to.vs_boundary_layer_pa)
    );
    assert_eq!(ramp.at(99), from, "before the start");
    assert_eq!(ramp.at(110), to, "at the end");
    assert!(!ramp.done(109) && ramp.done(110));
}
