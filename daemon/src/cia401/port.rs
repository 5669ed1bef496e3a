//! [`Cia401Daq`]: the [`DaqPort`] over a standard CiA 401 I/O module (`bus.profile =
//! "cia401"`), after [`super::start_module`] has configured it.
//!
//! One cycle, in the loop's three phases (docs/design.md#the-control-cycle):
//! 1. read: first the frames already queued are taken in without waiting: a TPDO among them
//!    arrived after the last cycle's deadline and before this cycle's SYNC, it belongs to no
//!    window and is counted stale (`stale_tpdos`), never used. Then SYNC (DLC 0, or the
//!    1-byte counter 1..=240 with `cia401.sync_counter`), then one `recv_deadline` per frame
//!    until the mapped TPDO arrives or the in-cycle deadline (`bus.tpdo_deadline_fraction` x
//!    T after the SYNC) passes; at most [`MAX_FRAMES_PER_READ`] frames. The TPDO has no
//!    counter and no CRC: its freshness is only that it arrived in this window. A TPDO
//!    shorter than the mapping is `Corrupt`; an input reading `i16::MIN` (0x8000, the
//!    conventional "no valid value" of a 16-bit analog input) is `OutOfRange`. Heartbeats
//!    and EMCYs met on the way are recorded, and the read ends with the health snapshot:
//!    alive = a heartbeat within `cia401.heartbeat_timeout_ms` saying operational; EMCYs
//!    latch a DAQ error until EMCY 0x0000; a boot-up from the module (a reset: its PDO set-up
//!    is lost) latches the module as not alive and never NMT-started again, until the daemon
//!    restarts and configures it anew.
//! 2. update: `health` returns that snapshot.
//! 3. write, `write` or `safe`: the RPDO with the raw valve value (`[scaling.valve]`; a
//!    disabled command and `safe` send the closed centre), then the daemon's heartbeat
//!    (`0x700 + cia401.master_node_id`, operational) when `cia401.master_heartbeat_ms` has
//!    passed since the last, then NMT start when due (as in [`crate::can_daq`]: the loop
//!    allows it, the module's fresh heartbeat says pre-operational, `bus.nmt_start`, 100 ms
//!    since the last).
//!
//! `shutdown` sends the safe RPDO (and a SYNC after it when the RPDO is applied at SYNC),
//! then stops the daemon's heartbeat for good: the module's consumer heartbeat then drives
//! its error value, the closed centre, within `cia401.module_consumer_heartbeat_ms`.
//!
//! Nothing here allocates after [`Cia401Daq::new`].

use std::time::{Duration, Instant};

use io_drivers::protocol::{next_counter, NmtState, COB_EMCY_BASE, COB_HEARTBEAT_BASE, COB_SYNC};
use io_drivers::scaling::LinearScale;
use io_drivers::{Bus, BusError, CanFilter, CanFrame};
use pneumatics::Measurement;

use super::startup::Cia401Layout;
use crate::config::{DaemonConfig, ValveScaling};
use crate::node_link::NodeLink;
use crate::port::{DaqCounters, DaqHealth, DaqPort, SampleFault, ValveCommand};

/// At most this many frames are taken in per read (before and after the SYNC together).
pub const MAX_FRAMES_PER_READ: u32 = 32;
/// The NMT state byte of the daemon's own heartbeat: operational.
const MASTER_STATE_OPERATIONAL: u8 = 0x05;

/// What one received frame was.
enum Received {
    /// The mapped TPDO, with the four inputs (or `None`: shorter than the mapping).
    Tpdo(Option<[i16; 4]>),
    /// Anything else (heartbeat and EMCY already taken in).
    Other,
}

/// The CiA 401 module as the loop's DAQ. See the module docs.
pub struct Cia401Daq {
    /// The bus, the module's heartbeat, EMCYs, bus state and the SYNC's clock.
    link: NodeLink,
    layout: Cia401Layout,
    /// Position, p1, p2, supply.
    scales: [LinearScale; 4],
    valve: ValveScaling,
    /// SYNC with a counter (1..=240), else DLC 0.
    sync_with_counter: bool,
    sync_counter: u8,
    /// The RPDO is applied at the next SYNC: `shutdown` sends one after the safe RPDO.
    rpdo_applied_at_sync: bool,
    tpdo_wait: Duration,
    master_heartbeat: CanFrame,
    master_heartbeat_interval_ns: u64,
    last_master_heartbeat_ns: Option<u64>,
    /// Set by `shutdown`: the daemon's heartbeat never goes out again.
    master_heartbeat_stopped: bool,
    /// The module sent a boot-up after start-up: its configuration is gone.
    module_reset: bool,
    health: DaqHealth,
}

fn standard_frame(id: u32, data: &[u8]) -> Result<CanFrame, BusError> {
    CanFrame::new_standard(id, data).map_err(|_| BusError::Unsupported("CAN frame out of range"))
}

impl Cia401Daq {
    /// The port on `bus` for the module configured as `layout` ([`super::start_module`]),
    /// with the `[bus]`, `[cia401]` and `[scaling]` settings of `config`; sets the bus's
    /// receive filters to the module's TPDO, EMCY and heartbeat.
    pub fn new(
        mut bus: Box<dyn Bus>,
        config: &DaemonConfig,
        layout: Cia401Layout,
    ) -> Result<Self, BusError> {
        let node = config.bus.node_id;
        let c = &config.cia401;
        bus.set_filters(&[
            CanFilter::standard(layout.tpdo_cob_id),
            CanFilter::standard(COB_HEARTBEAT_BASE + u32::from(node.get())),
            CanFilter::standard(COB_EMCY_BASE + u32::from(node.get())),
        ])?;
        let period_ns = u64::from(config.loop_.period_us) * 1000;
        let s = config.scaling;
        Ok(Self {
            link: NodeLink::new(bus, node, c.heartbeat_timeout_ms(), config),
            layout,
            scales: [s.position, s.p1, s.p2, s.supply],
            valve: s.valve,
            sync_with_counter: c.sync_counter,
            sync_counter: 0,
            rpdo_applied_at_sync: c.rpdo_applied_at_sync(),
            tpdo_wait: Duration::from_nanos(
                (period_ns as f64 * config.bus.tpdo_deadline_fraction) as u64,
            ),
            master_heartbeat: standard_frame(
                COB_HEARTBEAT_BASE + u32::from(c.master_node_id.get()),
                &[MASTER_STATE_OPERATIONAL],
            )?,
            master_heartbeat_interval_ns: u64::from(c.master_heartbeat_ms) * 1_000_000,
            last_master_heartbeat_ns: None,
            master_heartbeat_stopped: false,
            module_reset: false,
            health: DaqHealth::default(),
        })
    }

    /// The bus (e.g. for its transport counters).
    pub fn bus(&self) -> &dyn Bus {
        self.link.bus()
    }

    /// The module was reset (boot-up seen) after start-up.
    pub fn module_reset(&self) -> bool {
        self.module_reset
    }

    /// Sends a SYNC (DLC 0, or the next counter); returns the in-cycle deadline.
    fn send_sync(&mut self) -> Instant {
        let frame = if self.sync_with_counter {
            self.sync_counter = next_counter(self.sync_counter);
            standard_frame(COB_SYNC, &[self.sync_counter])
        } else {
            standard_frame(COB_SYNC, &[])
        };
        match frame {
            Ok(frame) => self.link.send_sync(&frame, self.tpdo_wait),
            Err(_) => Instant::now() + self.tpdo_wait,
        }
    }

    /// Sends the RPDO with `raw` in the valve's field.
    fn send_rpdo(&mut self, raw: i16) {
        let mut data = [0u8; 8];
        let len = self.layout.rpdo_len.min(8);
        self.layout.valve.write_i16(&mut data[..len], raw);
        if let Ok(frame) = standard_frame(self.layout.rpdo_cob_id, &data[..len]) {
            self.link.send_command(&frame);
        }
    }

    /// The daemon's heartbeat, when its interval has passed (never after `shutdown`).
    fn send_due_master_heartbeat(&mut self) {
        if self.master_heartbeat_stopped {
            return;
        }
        let now = pneuma_rt::monotonic_now_ns();
        if self
            .last_master_heartbeat_ns
            .is_some_and(|t| now.saturating_sub(t) < self.master_heartbeat_interval_ns)
        {
            return;
        }
        let frame = self.master_heartbeat;
        if self.link.send(&frame) {
            self.last_master_heartbeat_ns = Some(now);
        }
    }

    /// NMT start while the module, heard at the snapshot, says pre-operational (never after
    /// a reset of the module), at most every 100 ms.
    fn send_due_nmt_start(&mut self) {
        let wants = !self.module_reset && self.link.nmt_state() == Some(NmtState::PreOperational);
        self.link.send_due_nmt_start(wants);
    }

    /// Takes in one frame: heartbeat and EMCY into the health, the TPDO decoded.
    fn take_in(&mut self, frame: &CanFrame) -> Received {
        if frame.is_error() || frame.is_extended() || frame.is_remote() {
            return Received::Other;
        }
        let id = frame.id();
        let data = frame.data();
        if id == self.layout.tpdo_cob_id {
            if data.len() < self.layout.tpdo_len {
                return Received::Tpdo(None);
            }
            let mut raw = [0i16; 4];
            for (value, field) in raw.iter_mut().zip(self.layout.inputs) {
                match field.read_i16(data) {
                    Some(v) => *value = v,
                    None => return Received::Tpdo(None),
                }
            }
            return Received::Tpdo(Some(raw));
        }
        let node = u32::from(self.link.node().get());
        if id == COB_HEARTBEAT_BASE + node {
            if let Some(&state) = data.first() {
                let state = NmtState::from_byte(state);
                if state == NmtState::BootUp {
                    self.module_reset = true;
                }
                self.link.note_heartbeat(state);
            }
        } else if id == COB_EMCY_BASE + node && data.len() >= 2 {
            // every error code latches: a standard module has no RPDO deadline to cover a
            // rejected RPDO (0x8210)
            self.link
                .note_emcy(u16::from_le_bytes([data[0], data[1]]), true);
        }
        Received::Other
    }

    fn take_health_snapshot(&mut self) {
        let health = self.link.take_health_snapshot();
        self.health = DaqHealth {
            alive: health.alive && !self.module_reset,
            // a reset module's configuration is gone: a DAQ error until the daemon restarts
            emergency_active: health.emergency_active || self.module_reset,
            ..health
        };
    }

    fn measurement(&self, raw: [i16; 4]) -> Result<Measurement, SampleFault> {
        if raw.contains(&i16::MIN) {
            return Err(SampleFault::OutOfRange);
        }
        let si = |i: usize| self.scales[i].to_si(f64::from(raw[i]));
        Ok(Measurement {
            position_m: si(0),
            pressure_1_pa: si(1),
            pressure_2_pa: si(2),
            supply_pressure_pa: si(3),
            truth: None,
        })
    }
}

impl DaqPort for Cia401Daq {
    fn read(&mut self, _cycle: u64) -> Result<Measurement, SampleFault> {
        let mut frames = 0u32;
        // Before the SYNC: what is queued arrived outside any window (after the last
        // deadline); a TPDO among it is stale.
        let now = Instant::now();
        while frames < MAX_FRAMES_PER_READ {
            let Ok(Some(frame)) = self.link.recv_deadline(now) else {
                break;
            };
            frames += 1;
            if let Received::Tpdo(_) = self.take_in(&frame) {
                self.link.counters.stale_tpdos += 1;
            }
        }

        let deadline = self.send_sync();
        let mut sample = None;
        let mut corrupt = false;
        let mut in_window = 0u32;
        while sample.is_none() && frames < MAX_FRAMES_PER_READ {
            if in_window > 0 && Instant::now() >= deadline {
                break;
            }
            let frame = match self.link.recv_deadline(deadline) {
                Ok(Some(frame)) => frame,
                Ok(None) | Err(_) => break,
            };
            frames += 1;
            in_window += 1;
            if let Received::Tpdo(decoded) = self.take_in(&frame) {
                match decoded {
                    Some(raw) => sample = Some(raw),
                    None => {
                        self.link.counters.e2e_errors += 1;
                        self.link.counters.e2e_length_errors += 1;
                        corrupt = true;
                    }
                }
            }
        }
        self.take_health_snapshot();
        match sample {
            Some(raw) => self.measurement(raw),
            None => {
                self.link.counters.tpdo_timeouts += 1;
                Err(if corrupt {
                    SampleFault::Corrupt
                } else {
                    SampleFault::Timeout
                })
            }
        }
    }

    fn sample_time_ns(&self) -> Option<u64> {
        Some(self.link.sample_time_ns())
    }

    fn write(&mut self, _cycle: u64, command: ValveCommand) {
        let raw = if command.enable {
            self.valve.to_raw(command.command)
        } else {
            self.valve.centre_raw()
        };
        self.send_rpdo(raw);
        self.send_due_master_heartbeat();
        self.send_due_nmt_start();
    }

    fn safe(&mut self) {
        self.send_rpdo(self.valve.centre_raw());
        self.send_due_master_heartbeat();
        self.send_due_nmt_start();
    }

    fn allow_nmt_start(&mut self, allowed: bool) {
        self.link.allow_nmt_start(allowed);
    }

    fn health(&self) -> DaqHealth {
        self.health
    }

    fn counters(&self) -> DaqCounters {
        self.link.counters
    }

    fn shutdown(&mut self) {
        self.send_rpdo(self.valve.centre_raw());
        if self.rpdo_applied_at_sync {
            self.send_sync();
        }
        // no heartbeat from here on: the module's consumer drives its error value
        self.master_heartbeat_stopped = true;
    }
}

#[cfg(test)]
#[path = "port_tests.rs"]
mod tests;
