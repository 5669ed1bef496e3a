//! Faults switching on and off in the DAQ node: the `--fault` schedule by node time, the
//! fault control frame at run time ([`super::fault_control`]), and the faults in force.
//! Frame faults act in `node/tpdo.rs` (TPDOs), `DaqNode::emit` (`silent`), the heartbeat
//! (`no-heartbeat`) and the valve (`stuck-valve`); sensor faults live in the `SensorModel`.

use super::fault_spec::{FaultKind, FaultSpec};
use super::NS_PER_S;

/// Faults in force that act on frames or the valve (sensor faults live in the SensorModel).
#[derive(Debug, Clone, Copy, Default)]
pub(super) struct ActiveFaults {
    pub(super) drop_tpdo: Option<f64>,
    pub(super) duplicate_tpdo: bool,
    pub(super) delay_tpdo_ns: Option<u64>,
    pub(super) corrupt_crc: bool,
    /// Some(counter captured at the first TPDO after switching on, or None before it).
    pub(super) freeze_counter: Option<Option<u8>>,
    pub(super) silent: bool,
    pub(super) no_heartbeat: bool,
    pub(super) stuck_valve: Option<f64>,
    pub(super) ignore_enable: bool,
    pub(super) no_emcy: bool,
}

/// The `--fault` specs by their start in node time, each switched on once.
#[derive(Debug, Clone)]
pub(super) struct FaultSchedule {
    /// (start, ns; the spec), sorted by start (stable: equal starts keep their order).
    entries: Vec<(u64, FaultSpec)>,
    /// The first entry not yet switched on.
    next: usize,
}

impl FaultSchedule {
    pub(super) fn new(faults: &[FaultSpec]) -> Self {
        let mut entries: Vec<(u64, FaultSpec)> = faults
            .iter()
            .map(|f| ((f.start_s * NS_PER_S).round() as u64, *f))
            .collect();
        entries.sort_by_key(|(start, _)| *start);
        FaultSchedule { entries, next: 0 }
    }

    /// The next fault whose start has come at node time `now_ns` (each once).
    pub(super) fn next_due(&mut self, now_ns: u64) -> Option<FaultKind> {
        let &(start_ns, spec) = self.entries.get(self.next)?;
        if start_ns > now_ns {
            return None;
        }
        self.next += 1;
        Some(spec.kind)
    }
}
