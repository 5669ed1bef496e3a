//! An in-process bus with the reference DAQ firmware (`plant_emulator::DaqNode`) on its other
//! end, stepped synchronously: every frame the daemon sends goes to the node at once and the
//! node's answers wait in the inbox; the node's time is the SYNC-counted clock (one period per
//! SYNC, docs/design.md#clocks), so a test over it is timing-free. The test reaches into the
//! wire through [`Wire`]: drop the daemon's RPDOs or the node's EMCYs (frames lost on the way),
//! put foreign frames on the bus, move the adapter's state with error frames through the
//! SocketCAN decoder ([`io_drivers::bus_state::BusStateTracker`]).

#![allow(dead_code)]

use std::collections::VecDeque;
use std::sync::{Arc, Mutex, MutexGuard};
use std::time::Instant;

use io_drivers::bus::passes_filters;
use io_drivers::bus_state::BusStateTracker;
use io_drivers::protocol::MessageKind;
use io_drivers::{Bus, BusCounters, BusError, BusState, CanFilter, CanFrame};
use plant_emulator::{ClockMode, DaqNode, FaultKind, NodeSettings, Plant, PlantConfig};

/// What the test controls and sees of the wire.
pub struct Wire {
    pub node: DaqNode,
    /// The daemon's RPDO1s still to drop (lost on the way to the node).
    pub drop_rpdos: u32,
    /// The daemon's RPDO1s still to corrupt on the way (CRC byte inverted).
    pub corrupt_rpdos: u32,
    /// Drop every EMCY of the node (lost on the way to the daemon).
    pub drop_emcy: bool,
    /// Frames on their way to the daemon.
    pub inbox: VecDeque<CanFrame>,
    /// Every frame the daemon sent.
    pub sent: Vec<CanFrame>,
    /// The node's time, ns: one period per SYNC.
    pub now_ns: u64,
    pub period_ns: u64,
    /// The adapter's state, moved by the error frames the test injects.
    pub state: BusStateTracker,
    pub counters: BusCounters,
}

impl Wire {
    /// Queues the node's frames for the daemon (EMCYs dropped when `drop_emcy`).
    pub fn deliver(&mut self, frames: impl Iterator<Item = CanFrame>) {
        for frame in frames {
            let emcy = MessageKind::of_cob_id(frame.id(), self.node.settings().node_id)
                == Some(MessageKind::Emcy);
            if !(emcy && self.drop_emcy) {
                self.inbox.push_back(frame);
            }
        }
    }

    /// Switches a fault of the node on now and delivers what it sends.
    pub fn fault(&mut self, kind: FaultKind) {
        let actions = self.node.switch_fault_on(kind);
        let frames: Vec<CanFrame> = actions.frames().copied().collect();
        self.deliver(frames.into_iter());
    }

    /// An error frame from the adapter: moves the bus state (the SocketCAN path's decoder)
    /// and goes to the daemon like any frame.
    pub fn error_frame(&mut self, frame: CanFrame) {
        self.state.note(&frame, &mut self.counters);
        self.inbox.push_back(frame);
    }

    /// How many frames of `kind` the daemon sent so far.
    pub fn sent_of(&self, kind: MessageKind) -> usize {
        let node = self.node.settings().node_id;
        self.sent
            .iter()
            .filter(|f| MessageKind::of_cob_id(f.id(), node) == Some(kind))
            .count()
    }
}

/// The daemon's side: a [`Bus`] over the shared [`Wire`].
pub struct NodeBus {
    wire: Arc<Mutex<Wire>>,
    filters: Vec<CanFilter>,
}

/// A booted node (pre-operational, waiting for NMT start) on a new wire, and the daemon's bus.
pub fn node_bus(plant: PlantConfig, period_s: f64) -> (NodeBus, Arc<Mutex<Wire>>) {
    let settings = NodeSettings {
        clock: ClockMode::SyncStepped,
        period_s,
        seed: 5,
        ..NodeSettings::default()
    };
    let mut node = DaqNode::new(Plant::new(plant).unwrap(), settings, &[]);
    let boot = node.boot(0);
    let mut wire = Wire {
        node,
        drop_rpdos: 0,
        corrupt_rpdos: 0,
        drop_emcy: false,
        inbox: VecDeque::new(),
        sent: Vec::new(),
        now_ns: 0,
        period_ns: (period_s * 1e9).round() as u64,
        state: BusStateTracker::default(),
        counters: BusCounters::default(),
    };
    let frames: Vec<CanFrame> = boot.frames().copied().collect();
    wire.deliver(frames.into_iter());
    let wire = Arc::new(Mutex::new(wire));
    (
        NodeBus {
            wire: Arc::clone(&wire),
            filters: Vec::new(),
        },
        wire,
    )
}

/// The wire, locked.
pub fn lock(wire: &Arc<Mutex<Wire>>) -> MutexGuard<'_, Wire> {
    wire.lock().unwrap_or_else(|e| e.into_inner())
}

impl Bus for NodeBus {
    fn send(&mut self, frame: &CanFrame) -> Result<(), BusError> {
        let mut wire = lock(&self.wire);
        if wire.state.state() == BusState::BusOff {
            return Err(BusError::BusOff);
        }
        wire.sent.push(*frame);
        let kind = MessageKind::of_cob_id(frame.id(), wire.node.settings().node_id);
        if kind == Some(MessageKind::Rpdo1) && wire.drop_rpdos > 0 {
            wire.drop_rpdos -= 1;
            return Ok(());
        }
        if kind == Some(MessageKind::Sync) {
            wire.now_ns += wire.period_ns;
            let now = wire.now_ns;
            let timed = wire.node.on_tick(now);
            let frames: Vec<CanFrame> = timed.frames().copied().collect();
            wire.deliver(frames.into_iter());
        }
        let mut frame = *frame;
        if kind == Some(MessageKind::Rpdo1) && wire.corrupt_rpdos > 0 {
            wire.corrupt_rpdos -= 1;
            let mut data = [0u8; 8];
            let len = frame.data().len();
            data[..len].copy_from_slice(frame.data());
            data[len - 1] ^= 0xFF;
            frame = CanFrame::new_standard(frame.id(), &data[..len]).unwrap();
        }
        let now = wire.now_ns;
        let actions = wire.node.on_frame(&frame, now);
        let frames: Vec<CanFrame> = actions.frames().copied().collect();
        wire.deliver(frames.into_iter());
        Ok(())
    }

    fn recv_deadline(&mut self, _deadline: Instant) -> Result<Option<CanFrame>, BusError> {
        let mut wire = lock(&self.wire);
        while let Some(frame) = wire.inbox.pop_front() {
            if passes_filters(&self.filters, &frame) {
                return Ok(Some(frame));
            }
        }
        Ok(None)
    }

    fn set_filters(&mut self, filters: &[CanFilter]) -> Result<(), BusError> {
        self.filters = filters.to_vec();
        Ok(())
    }

    fn bus_state(&self) -> BusState {
        lock(&self.wire).state.state()
    }

    fn counters(&self) -> BusCounters {
        lock(&self.wire).counters
    }

    fn name(&self) -> &str {
        "node-bus"
    }
}
