//! [`BusDaq`]: the DAQ port `pneumad run` builds for `bus.profile`, either the pneuma DAQ
//! ([`CanDaq`]) or a CiA 401 module ([`Cia401Daq`]); a plain enum, so the loop stays
//! monomorphic and allocation-free.

use pneumatics::Measurement;

use crate::can_daq::CanDaq;
use crate::cia401::Cia401Daq;
use crate::port::{DaqCounters, DaqHealth, DaqPort, SampleFault, ValveCommand};

/// The DAQ on the bus, by profile.
pub enum BusDaq {
    /// `bus.profile = "pneuma"`.
    Pneuma(CanDaq),
    /// `bus.profile = "cia401"`.
    Cia401(Cia401Daq),
}

macro_rules! each {
    ($self:expr, $daq:ident => $body:expr) => {
        match $self {
            BusDaq::Pneuma($daq) => $body,
            BusDaq::Cia401($daq) => $body,
        }
    };
}

impl DaqPort for BusDaq {
    fn read(&mut self, cycle: u64) -> Result<Measurement, SampleFault> {
        each!(self, daq => daq.read(cycle))
    }
    fn sample_time_ns(&self) -> Option<u64> {
        each!(self, daq => daq.sample_time_ns())
    }
    fn write(&mut self, cycle: u64, command: ValveCommand) {
        each!(self, daq => daq.write(cycle, command))
    }
    fn safe(&mut self) {
        each!(self, daq => daq.safe())
    }
    fn health(&self) -> DaqHealth {
        each!(self, daq => daq.health())
    }
    fn allow_nmt_start(&mut self, allowed: bool) {
        each!(self, daq => daq.allow_nmt_start(allowed))
    }
    fn counters(&self) -> DaqCounters {
        each!(self, daq => daq.counters())
    }
    fn shutdown(&mut self) {
        each!(self, daq => daq.shutdown())
    }
}
