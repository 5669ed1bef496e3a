//! The loop's supervision of the DAQ's own state and of the loop's timing
//! (docs/design.md#safety-state-machine): pure bookkeeping over what each cycle saw, no I/O.
//!
//! - `daq_not_following` (Running): the TPDO2 status says the DAQ's output is not following
//!   (safe state set or enable clear) in more than one consecutive cycle whose sample answers
//!   an enabled RPDO, e.g. a DAQ holding its safe state after a lost EMCY 0x8250;
//! - `second_master` (any state but Boot): an RPDO1 received that this daemon did not send;
//! - `stall` (Running, where the DAQ's RPDO deadline runs): two consecutive wake-ups
//!   (SYNCs) at least `bus.daq_rpdo_deadline_periods` + 1 periods apart, i.e. a wake-up
//!   `daq_rpdo_deadline_periods` periods late or that many deadlines skipped in a row: by
//!   then the DAQ has gone safe on its own. Only with `bus.sample_time = "sync-sent"` (a DAQ
//!   on the wall clock): a DAQ on the SYNC-counted clock (`sync-stepped`) counts its deadline
//!   in SYNCs, which a stall of the master delays but never makes miss;
//! - `supply_pressure` (Running): the measured supply outside
//!   [`limits.min_supply_pa`, `limits.max_supply_pa`].

use pneumatics::Measurement;
use shm_schema::{FaultFlags, MachineState};

use crate::config::{DaemonConfig, SampleTime};
use crate::port::DaqHealth;

/// Consecutive cycles the DAQ may report "not following" an enabled RPDO before the fault.
pub const NOT_FOLLOWING_TOLERANCE: u32 = 1;

/// What one cycle saw, for [`Supervision::check`].
#[derive(Debug, Clone, Copy)]
pub struct CycleView<'a> {
    /// The state before this cycle's step.
    pub state: MachineState,
    /// The port's health of this cycle.
    pub health: &'a DaqHealth,
    /// This cycle's wake-up, loop time, ns.
    pub woke_ns: u64,
    /// This cycle's valid sample, if any.
    pub measurement: Option<&'a Measurement>,
}

/// The supervision's state between cycles. Plain data.
#[derive(Debug, Clone, Copy, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct Supervision {
    /// Wake-ups this far apart are a stall, ns ((deadline + 1) periods; `u64::MAX`: the DAQ
    /// runs on the SYNC-counted clock, no stall check).
    stall_gap_ns: u64,
    min_supply_pa: f64,
    max_supply_pa: f64,
    last_wake_ns: Option<u64>,
    /// The previous cycle's write had enable set (this cycle's TPDO2 answers it).
    enable_written: bool,
    not_following_cycles: u32,
}

impl Supervision {
    /// The supervision of a validated `config`.
    pub fn new(config: &DaemonConfig) -> Self {
        let period_ns = u64::from(config.loop_.period_us) * 1000;
        Self {
            stall_gap_ns: match config.bus.sample_time {
                SampleTime::SyncSent => {
                    u64::from(config.bus.daq_rpdo_deadline_periods + 1) * period_ns
                }
                SampleTime::SyncStepped => u64::MAX,
            },
            min_supply_pa: config.limits.min_supply_pa,
            max_supply_pa: config.limits.max_supply_pa,
            last_wake_ns: None,
            enable_written: false,
            not_following_cycles: 0,
        }
    }

    /// The faults of this cycle's view.
    pub fn check(&mut self, view: &CycleView<'_>) -> FaultFlags {
        let running = view.state == MachineState::Running;
        let mut faults = FaultFlags::NONE;

        let gap_ns = self
            .last_wake_ns
            .map_or(0, |last| view.woke_ns.saturating_sub(last));
        self.last_wake_ns = Some(view.woke_ns);
        if running && gap_ns >= self.stall_gap_ns {
            faults = faults.union(FaultFlags::STALL);
        }

        if !(running && self.enable_written) {
            self.not_following_cycles = 0;
        } else if let Some(status) = view.health.output_status {
            if status.following() {
                self.not_following_cycles = 0;
            } else {
                self.not_following_cycles = self.not_following_cycles.saturating_add(1);
            }
        }
        if self.not_following_cycles > NOT_FOLLOWING_TOLERANCE {
            faults = faults.union(FaultFlags::DAQ_NOT_FOLLOWING);
        }

        if view.state != MachineState::Boot && view.health.foreign_rpdo {
            faults = faults.union(FaultFlags::SECOND_MASTER);
        }

        if let (true, Some(m)) = (running, view.measurement) {
            if !(self.min_supply_pa..=self.max_supply_pa).contains(&m.supply_pressure_pa) {
                faults = faults.union(FaultFlags::SUPPLY_PRESSURE);
            }
        }
        faults
    }

    /// The write phase of the cycle: whether the RPDO had enable set.
    pub fn note_write(&mut self, enable: bool) {
        self.enable_written = enable;
    }
}
