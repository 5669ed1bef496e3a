//! [`ServeNode`]: what the `pneuma-plant serve` shell needs of a node, so one shell drives
//! either profile: the pneuma DAQ node ([`crate::DaqNode`], `--profile pneuma`) or the CiA 401
//! module ([`crate::cia401::Cia401Node`], `--profile cia401`). Every method is the node's own
//! inherent method of the same name (the trait only forwards).

use io_drivers::CanFrame;
use serde::Serialize;

use crate::cia401::{Cia401Node, Cia401Summary};
use crate::daq::{Actions, ClockMode, DaqNode, NodeSummary, TraceRow};

/// A node the serve shell drives (see the module docs).
pub trait ServeNode: Send {
    /// The exit summary's node part.
    type Summary: Serialize;
    /// The clock mode.
    fn clock(&self) -> ClockMode;
    /// Boot at wall time `now_ns`.
    fn boot(&mut self, now_ns: u64) -> Actions;
    /// Timed work at wall time `now_ns`.
    fn on_tick(&mut self, now_ns: u64) -> Actions;
    /// One received frame at wall time `now_ns`.
    fn on_frame(&mut self, frame: &CanFrame, now_ns: u64) -> Actions;
    /// The earliest wall time with timed work.
    fn next_wakeup_ns(&self) -> u64;
    /// Realtime: the plant to node time `node_time_ns`, with the node's deadline check.
    fn advance_wall_clock(&mut self, node_time_ns: u64) -> Actions;
    /// Realtime: the plant to node time `node_time_ns`, deadline check deferred.
    fn advance_wall_clock_deferring_deadline(&mut self, node_time_ns: u64) -> Actions;
    /// Realtime: the deferred deadline check.
    fn check_rpdo_deadline_now(&mut self) -> Actions;
    /// Node time at which the RPDO deadline expires, if one runs.
    fn rpdo_deadline_node_ns(&self) -> Option<u64>;
    /// The last trace row.
    fn finish(&mut self) -> Option<TraceRow>;
    /// The counters.
    fn summary(&self) -> Self::Summary;
}

impl ServeNode for DaqNode {
    type Summary = NodeSummary;
    fn clock(&self) -> ClockMode {
        self.settings().clock
    }
    fn boot(&mut self, now_ns: u64) -> Actions {
        DaqNode::boot(self, now_ns)
    }
    fn on_tick(&mut self, now_ns: u64) -> Actions {
        DaqNode::on_tick(self, now_ns)
    }
    fn on_frame(&mut self, frame: &CanFrame, now_ns: u64) -> Actions {
        DaqNode::on_frame(self, frame, now_ns)
    }
    fn next_wakeup_ns(&self) -> u64 {
        DaqNode::next_wakeup_ns(self)
    }
    fn advance_wall_clock(&mut self, node_time_ns: u64) -> Actions {
        DaqNode::advance_wall_clock(self, node_time_ns)
    }
    fn advance_wall_clock_deferring_deadline(&mut self, node_time_ns: u64) -> Actions {
        DaqNode::advance_wall_clock_deferring_deadline(self, node_time_ns)
    }
    fn check_rpdo_deadline_now(&mut self) -> Actions {
        DaqNode::check_rpdo_deadline_now(self)
    }
    fn rpdo_deadline_node_ns(&self) -> Option<u64> {
        DaqNode::rpdo_deadline_node_ns(self)
    }
    fn finish(&mut self) -> Option<TraceRow> {
        DaqNode::finish(self)
    }
    fn summary(&self) -> NodeSummary {
        DaqNode::summary(self)
    }
}

/// The CiA 401 module has no RPDO deadline: the deadline methods do nothing.
impl ServeNode for Cia401Node {
    type Summary = Cia401Summary;
    fn clock(&self) -> ClockMode {
        self.settings().clock
    }
    fn boot(&mut self, now_ns: u64) -> Actions {
        Cia401Node::boot(self, now_ns)
    }
    fn on_tick(&mut self, now_ns: u64) -> Actions {
        Cia401Node::on_tick(self, now_ns)
    }
    fn on_frame(&mut self, frame: &CanFrame, now_ns: u64) -> Actions {
        Cia401Node::on_frame(self, frame, now_ns)
    }
    fn next_wakeup_ns(&self) -> u64 {
        Cia401Node::next_wakeup_ns(self)
    }
    fn advance_wall_clock(&mut self, node_time_ns: u64) -> Actions {
        Cia401Node::advance_wall_clock(self, node_time_ns)
    }
    fn advance_wall_clock_deferring_deadline(&mut self, node_time_ns: u64) -> Actions {
        Cia401Node::advance_wall_clock(self, node_time_ns)
    }
    fn check_rpdo_deadline_now(&mut self) -> Actions {
        Actions::default()
    }
    fn rpdo_deadline_node_ns(&self) -> Option<u64> {
        None
    }
    fn finish(&mut self) -> Option<TraceRow> {
        Cia401Node::finish(self)
    }
    fn summary(&self) -> Cia401Summary {
        Cia401Node::summary(self)
    }
}
