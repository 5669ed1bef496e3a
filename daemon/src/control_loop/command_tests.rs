//! Unit tests of the loop's command application: following-error supervision across repeated
//! trajectory commands (a stuck position sensor), bumpless trajectory starts, limits, gain sets
//! and the state table.

use super::*;

/// A DAQ whose position sensor is stuck at `position_m` (pressures plausible).
pub(super) struct StuckDaq {
    pub position_m: f64,
}

impl DaqPort for StuckDaq {
    fn read(&mut self, _cycle: u64) -> Result<Measurement, SampleFault> {
        Ok(Measurement {
            position_m: self.position_m,
            pressure_1_pa: 4e5,
            pressure_2_pa: 4e5,
            supply_pressure_pa: 7e5,
            truth: None,
        })
    }
    fn write(&mut self, _cycle: u64, _command: ValveCommand) {}
    fn safe(&mut self) {}
}

/// A sine command every 0.4 s (shorter than the 0.5 s grace) with the position sensor stuck at
/// the sine's centre: following-error supervision starts at the arm and is not restarted by
/// the commands, so `following_error` latches. (Each command used to restart the grace, and
/// the fault never came.)
#[test]
fn repeated_trajectory_commands_do_not_suspend_following_error_supervision() {
    let mut cfg = DaemonConfig::default();
    cfg.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    cfg.trajectory.hold_m = 0.5;
    let mut lp =
        ControlLoop::new_running(&cfg, StuckDaq { position_m: 0.5 }, SimulatedClock::default())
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
    assert!(
        (500..=1300).contains(&fault_cycle),
        "following_error at cycle {fault_cycle}"
    );
}
