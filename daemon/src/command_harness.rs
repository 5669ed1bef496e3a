//! The invariants of the loop's command application, checked over any command sequence with
//! any timing between the commands, in simulated cycles (pure; shared by the fuzz target
//! `fuzz/fuzz_targets/loop_commands.rs` and the property test in `daemon/tests/commands.rs`):
//! - while Running, the reference stays inside the window ([`CommandLimits::window`]) and
//!   within `limits.max_speed_mps` and `limits.max_acceleration_mps2`;
//! - the controller's gains stay inside their ranges (`limits.gains`), through every ramp;
//! - following-error supervision is never suspended longer than the grace after an arm: its
//!   origin is the last arm, and a Running cycle past the grace with |y - y_d| above the limit
//!   latches `following_error`.
//!
//! [`run`] reads a byte string as steps of [`STEP_BYTES`] bytes: cycles to wait, a command, and
//! how the simulated position sensor reads (following the reference, or stuck).

use pneumatics::Measurement;
use shm_schema::{
    AdaptationMode, Command, CommandLimits, ControlLaw, FaultFlags, GainKey, GainSet, MachineState,
};

use crate::clock::SimulatedClock;
use crate::config::DaemonConfig;
use crate::control_loop::ControlLoop;
use crate::port::{DaqPort, SampleFault, ValveCommand};

/// Bytes per step.
pub const STEP_BYTES: usize = 8;

/// A DAQ whose position is set by the harness each cycle.
#[derive(Debug, Default)]
pub struct HarnessDaq {
    /// The position the next read returns, m.
    pub position_m: f64,
}

impl DaqPort for HarnessDaq {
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

/// A number in [low, high] from a byte.
fn scaled(byte: u8, low: f64, high: f64) -> f64 {
    low + (high - low) * f64::from(byte) / 255.0
}

/// The command of step bytes `b` (kind `b[2]`, arguments `b[3..7]`), values reaching past every
/// limit.
pub fn command_of(b: &[u8; STEP_BYTES]) -> Command {
    match b[2] % 10 {
        0 => Command::Arm,
        1 => Command::Disarm,
        2 => Command::Reset,
        3 => Command::SetLaw(if b[3].is_multiple_of(2) {
            ControlLaw::Proportional
        } else {
            ControlLaw::VariableStructure
        }),
        4 | 5 => Command::TrajectorySine {
            amplitude_m: scaled(b[3], 0.0, 0.6),
            omega_rad_s: scaled(b[4], 0.0, 60.0),
            offset_m: scaled(b[5], -0.1, 1.1),
        },
        6 | 7 => Command::TrajectoryMove {
            to_m: scaled(b[3], -0.1, 1.1),
            time_s: scaled(b[4], 0.0, 3.0),
        },
        8 => {
            // up to three keys, each from 1e-3 to 1e3 times its Table 2 value (log scale)
            let mut set = GainSet::default();
            for (index, byte) in b[3..6].iter().enumerate() {
                let key = GainKey::ALL[(usize::from(b[6]) + index * 2) % 5];
                let table = shm_schema::GainRanges::default().range(key)[0] * 10.0;
                set = set.with(key, table * 10f64.powf(scaled(*byte, -3.0, 3.0)));
            }
            Command::SetGains(set)
        }
        _ => Command::Adaptation(match b[3] % 3 {
            0 => AdaptationMode::On,
            1 => AdaptationMode::Off,
            _ => AdaptationMode::Reset,
        }),
    }
}

/// A broken invariant: which, at which cycle.
#[derive(Debug, Clone, PartialEq)]
pub struct Broken {
    /// The cycle.
    pub cycle: u64,
    /// What broke.
    pub what: String,
}

fn check_gains(lp: &ControlLoop<HarnessDaq, SimulatedClock>, limits: &CommandLimits) -> bool {
    let values = crate::control_loop::gain_values(&lp.controller().settings().controller);
    GainKey::ALL.into_iter().all(|key| {
        let [min, max] = limits.gains.range(key);
        let v = values[key as usize - 1];
        // the ramp's linear interpolation may round a hair outside an end
        v >= min * (1.0 - 1e-12) && v <= max * (1.0 + 1e-12)
    })
}

/// Runs the steps in `bytes` (a trailing partial step is ignored) on a loop armed at cycle 0
/// holding 0.5 m; the first broken invariant, if any.
pub fn run(bytes: &[u8]) -> Result<(), Broken> {
    let mut config = DaemonConfig::default();
    config.trajectory.kind = pneumatics::TrajectoryKind::Hold;
    config.trajectory.hold_m = 0.5;
    let limits = config.command_limits();
    let (low, high) = limits.window();
    let grace_s = config.limits.following_error_grace_s;
    let max_error_m = config.limits.max_following_error_m;
    let mut lp = ControlLoop::new_running(
        &config,
        HarnessDaq { position_m: 0.5 },
        SimulatedClock::default(),
    )
    .expect("the default config is valid");
    let period_s = lp.period_s();
    let mut arm_cycle = 0u64;
    let mut last_reference = 0.5;
    for step in bytes.chunks_exact(STEP_BYTES) {
        let b: &[u8; STEP_BYTES] = step.try_into().expect("a whole step");
        let wait = u64::from(u16::from_le_bytes([b[0], b[1]]) % 1500);
        // the sensor: following the reference, or stuck somewhere in the window
        let stuck = (b[7] & 0x80 != 0).then(|| scaled(b[7] & 0x7f, low, high));
        let command = command_of(b);
        let before = lp.state();
        let next = lp.next_cycle();
        if lp.apply_command(command).is_ok()
            && command == Command::Arm
            && before != MachineState::Running
        {
            arm_cycle = next;
        }
        for _ in 0..=wait {
            let was_running = lp.state() == MachineState::Running;
            let origin = lp.supervision_origin_cycle();
            let y = stuck.unwrap_or(last_reference);
            lp.daq_mut().position_m = y;
            let s = lp.run_cycle();
            let broken = |what: String| {
                Err(Broken {
                    cycle: s.cycle,
                    what,
                })
            };
            if !check_gains(&lp, &limits) {
                return broken(format!(
                    "gains outside their ranges: {:?}",
                    lp.controller().settings().controller
                ));
            }
            if s.state != MachineState::Running {
                continue;
            }
            let r = s.reference;
            if !(low - 1e-9..=high + 1e-9).contains(&r.position_m) {
                return broken(format!(
                    "reference {} m outside [{low}, {high}]",
                    r.position_m
                ));
            }
            if r.velocity_mps.abs() > limits.max_speed_mps * (1.0 + 1e-9) {
                return broken(format!("reference speed {} m/s", r.velocity_mps));
            }
            if r.acceleration_mps2.abs() > limits.max_acceleration_mps2 * (1.0 + 1e-9) {
                return broken(format!(
                    "reference acceleration {} m/s^2",
                    r.acceleration_mps2
                ));
            }
            if lp.supervision_origin_cycle() != arm_cycle {
                return broken(format!(
                    "supervision origin {} is not the arm at {arm_cycle}",
                    lp.supervision_origin_cycle()
                ));
            }
            let past_grace = (s.cycle - origin) as f64 * period_s >= grace_s;
            if was_running
                && past_grace
                && (y - r.position_m).abs() > max_error_m
                && !s.faults.contains(FaultFlags::FOLLOWING_ERROR)
            {
                return broken(format!(
                    "|y - y_d| = {} m past the grace without following_error",
                    (y - r.position_m).abs()
                ));
            }
            last_reference = r.position_m;
        }
    }
    Ok(())
}
