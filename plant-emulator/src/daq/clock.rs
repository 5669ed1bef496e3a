//! The node's clock: node time is plant time, integer nanoseconds, moved by one of two
//! [`ClockMode`]s (docs/design.md#clocks):
//! - [`ClockMode::SyncStepped`]: the first valid SYNC samples the initial state (t = 0); every
//!   later valid SYNC first advances the plant by exactly one nominal period `period_s` under
//!   the valve opening in force (zero-order hold of the last valid RPDO's command), then
//!   samples. So the j-th SYNC (j = 0, 1, ...) samples t_j = j T, and the RPDO answering it
//!   holds over [t_j, t_(j+1)). This is the order of `pneumad simulate`'s `SimulatedDaq`
//!   (read(k): advance to k T under the held command, then sample; write(k): the command
//!   for the next period) and of `pneuma-plant offline` (row at t, command at t held over the
//!   next steps). When `period_s` is a whole number of integrator steps the period is
//!   integrated as that many `Plant::step_by(h)` calls, bit-identical to `run_offline`'s
//!   steps; otherwise by `Plant::advance`. SYNCs advance the plant in every NMT state (it is
//!   the physics), but PDOs are only exchanged in operational.
//! - [`ClockMode::Realtime`]: the caller advances the plant with the wall clock
//!   (`DaqNode::advance_wall_clock`, in fixed ticks from an RT thread); a SYNC samples the
//!   state as it is at that moment.
//!
//! In both a valid SYNC is the sample instant (`DaqNode::on_sync` here; the TPDOs it answers
//! are in `node/tpdo.rs`).

use serde::{Deserialize, Serialize};

use crate::config::IntegratorMethod;
use crate::plant::{Plant, PlantState};

/// How the node's plant time moves.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum ClockMode {
    /// Each valid SYNC advances the plant by one nominal period (deterministic co-simulation).
    SyncStepped,
    /// The plant follows the wall clock; a SYNC samples it as it is.
    Realtime,
}

impl ClockMode {
    /// The name used on the command line and in config (`sync-stepped`, `realtime`).
    pub fn name(self) -> &'static str {
        match self {
            ClockMode::SyncStepped => "sync-stepped",
            ClockMode::Realtime => "realtime",
        }
    }
}

/// The whole number of integrator steps of `step_s` in a period, if it is one (then a period
/// is integrated as that many `Plant::step_by` calls, bit-identical to `run_offline`).
pub(crate) fn whole_steps_per_period(period_s: f64, step_s: f64) -> Option<u64> {
    let steps = period_s / step_s;
    if (steps - steps.round()).abs() < 1e-9 * steps && steps >= 1.0 {
        Some(steps.round() as u64)
    } else {
        None
    }
}

/// Advances `state` by one nominal period `period_s` under `opening` (zero-order hold), as
/// both DAQ nodes do at a sync-stepped SYNC: with RK4 and a whole number of steps per period
/// (`whole_steps`, from [`whole_steps_per_period`]) as that many `Plant::step_by` calls,
/// bit-identical to `run_offline`; otherwise (Dopri5 takes the period as one call, or a
/// period that is no whole number of steps) by `Plant::advance`.
pub(crate) fn advance_one_period(
    plant: &Plant,
    state: &mut PlantState,
    opening: f64,
    period_s: f64,
    whole_steps: Option<u64>,
) {
    match whole_steps {
        Some(steps) if plant.integrator_method() == IntegratorMethod::Rk4 => {
            let h = plant.step_s();
            for _ in 0..steps {
                plant.step_by(state, opening, h);
            }
        }
        _ => {
            plant.advance(state, opening, period_s);
        }
    }
}
