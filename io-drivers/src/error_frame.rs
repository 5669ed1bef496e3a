//! Decoding of Linux CAN error frames (`<linux/can/error.h>`) into what a controller daemon needs:
//! the bus state (error-active, warning, passive, bus-off), controller problems and error counters.
//!
//! SocketCAN delivers these frames when the error mask is set (the SocketCAN transport enables all
//! classes); cannelloni tunnels them like any other frame. Pure functions over [`CanFrame`].

use crate::frame::CanFrame;

/// `CAN_ERR_TX_TIMEOUT`: transmission timed out.
pub const CAN_ERR_TX_TIMEOUT: u32 = 0x0001;
/// `CAN_ERR_LOSTARB`: lost arbitration (bit number in `data[0]`).
pub const CAN_ERR_LOSTARB: u32 = 0x0002;
/// `CAN_ERR_CRTL`: controller problems (details in `data[1]`).
pub const CAN_ERR_CRTL: u32 = 0x0004;
/// `CAN_ERR_PROT`: protocol violation (type in `data[2]`, location in `data[3]`).
pub const CAN_ERR_PROT: u32 = 0x0008;
/// `CAN_ERR_TRX`: transceiver status (`data[4]`).
pub const CAN_ERR_TRX: u32 = 0x0010;
/// `CAN_ERR_ACK`: no acknowledge on transmission (nobody else on the bus?).
pub const CAN_ERR_ACK: u32 = 0x0020;
/// `CAN_ERR_BUSOFF`: the controller went bus-off.
pub const CAN_ERR_BUSOFF: u32 = 0x0040;
/// `CAN_ERR_BUSERROR`: bus error (may flood).
pub const CAN_ERR_BUSERROR: u32 = 0x0080;
/// `CAN_ERR_RESTARTED`: the controller restarted after bus-off.
pub const CAN_ERR_RESTARTED: u32 = 0x0100;
/// `CAN_ERR_CNT`: TX/RX error counters are valid in `data[6]`/`data[7]`.
pub const CAN_ERR_CNT: u32 = 0x0200;

/// Bits of `data[1]` for `CAN_ERR_CRTL`.
pub mod controller {
    /// RX buffer overflow.
    pub const RX_OVERFLOW: u8 = 0x01;
    /// TX buffer overflow.
    pub const TX_OVERFLOW: u8 = 0x02;
    /// Reached the warning level for RX errors.
    pub const RX_WARNING: u8 = 0x04;
    /// Reached the warning level for TX errors.
    pub const TX_WARNING: u8 = 0x08;
    /// Reached the error-passive status for RX.
    pub const RX_PASSIVE: u8 = 0x10;
    /// Reached the error-passive status for TX.
    pub const TX_PASSIVE: u8 = 0x20;
    /// Recovered to the error-active state.
    pub const ACTIVE: u8 = 0x40;
}

/// The fault confinement state of a CAN controller, or of a tunnel's link.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash)]
pub enum BusState {
    /// Error-active: normal operation.
    Active,
    /// An error counter passed the warning level (96).
    Warning,
    /// An error counter passed 127: the node may only send passive error flags.
    Passive,
    /// Bus-off: the controller has left the bus (TX error counter > 255).
    BusOff,
    /// A network transport without a connected peer (cannelloni TCP before or after a connection).
    Disconnected,
}

impl std::fmt::Display for BusState {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.write_str(match self {
            BusState::Active => "error-active",
            BusState::Warning => "error-warning",
            BusState::Passive => "error-passive",
            BusState::BusOff => "bus-off",
            BusState::Disconnected => "disconnected",
        })
    }
}

/// What one error frame says.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct ErrorReport {
    /// The `CAN_ERR_*` class bits.
    pub classes: u32,
    /// The controller problem bits (`data[1]`, [`controller`]), 0 if not reported.
    pub controller_problems: u8,
    /// Protocol violation type and location (`data[2]`, `data[3]`), 0 if not reported.
    pub protocol_violation: (u8, u8),
    /// TX and RX error counters, if the frame carries them (`CAN_ERR_CNT`).
    pub error_counters: Option<(u8, u8)>,
    /// The state this report moves the controller to, if it says so.
    pub new_state: Option<BusState>,
}

impl ErrorReport {
    /// True if the controller reports bus-off.
    pub fn is_bus_off(&self) -> bool {
        self.classes & CAN_ERR_BUSOFF != 0
    }
    /// True if the controller reports the error-passive state.
    pub fn is_error_passive(&self) -> bool {
        self.controller_problems & (controller::RX_PASSIVE | controller::TX_PASSIVE) != 0
    }
    /// True if a receive or transmit buffer overflowed (frames were lost).
    pub fn is_overflow(&self) -> bool {
        self.controller_problems & (controller::RX_OVERFLOW | controller::TX_OVERFLOW) != 0
    }
}

/// Decodes an error frame; `None` if the frame is not one.
pub fn decode_error_frame(frame: &CanFrame) -> Option<ErrorReport> {
    if !frame.is_error() {
        return None;
    }
    let classes = frame.id();
    let mut data = [0u8; 8];
    data[..frame.data().len().min(8)].copy_from_slice(&frame.data()[..frame.data().len().min(8)]);
    let controller_problems = if classes & CAN_ERR_CRTL != 0 {
        data[1]
    } else {
        0
    };
    let protocol_violation = if classes & CAN_ERR_PROT != 0 {
        (data[2], data[3])
    } else {
        (0, 0)
    };
    let error_counters = (classes & CAN_ERR_CNT != 0).then_some((data[6], data[7]));
    let new_state = if classes & CAN_ERR_BUSOFF != 0 {
        Some(BusState::BusOff)
    } else if controller_problems & (controller::RX_PASSIVE | controller::TX_PASSIVE) != 0 {
        Some(BusState::Passive)
    } else if controller_problems & (controller::RX_WARNING | controller::TX_WARNING) != 0 {
        Some(BusState::Warning)
    } else if controller_problems & controller::ACTIVE != 0 || classes & CAN_ERR_RESTARTED != 0 {
        Some(BusState::Active)
    } else {
        None
    };
    Some(ErrorReport {
        classes,
        controller_problems,
        protocol_violation,
        error_counters,
        new_state,
    })
}

/// A one-line human description of an error report, for `pneuma-can dump` and logs.
pub fn describe(report: &ErrorReport) -> String {
    let mut parts: Vec<String> = Vec::new();
    let names: [(u32, &str); 10] = [
        (CAN_ERR_TX_TIMEOUT, "tx-timeout"),
        (CAN_ERR_LOSTARB, "lost-arbitration"),
        (CAN_ERR_CRTL, "controller-problem"),
        (CAN_ERR_PROT, "protocol-violation"),
        (CAN_ERR_TRX, "transceiver"),
        (CAN_ERR_ACK, "no-ack"),
        (CAN_ERR_BUSOFF, "bus-off"),
        (CAN_ERR_BUSERROR, "bus-error"),
        (CAN_ERR_RESTARTED, "restarted"),
        (CAN_ERR_CNT, "counters"),
    ];
    for (bit, name) in names {
        if report.classes & bit != 0 {
            parts.push(name.to_string());
        }
    }
    let problems: [(u8, &str); 7] = [
        (controller::RX_OVERFLOW, "rx-overflow"),
        (controller::TX_OVERFLOW, "tx-overflow"),
        (controller::RX_WARNING, "rx-warning"),
        (controller::TX_WARNING, "tx-warning"),
        (controller::RX_PASSIVE, "rx-passive"),
        (controller::TX_PASSIVE, "tx-passive"),
        (controller::ACTIVE, "active"),
    ];
    for (bit, name) in problems {
        if report.controller_problems & bit != 0 {
            parts.push(name.to_string());
        }
    }
    if let Some((tx, rx)) = report.error_counters {
        parts.push(format!("tec={tx} rec={rx}"));
    }
    if let Some(state) = report.new_state {
        parts.push(format!("state={state}"));
    }
    parts.join(" ")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bus_off_is_reported() {
        let frame = CanFrame::new_error(CAN_ERR_BUSOFF, [0; 8]).unwrap();
        let report = decode_error_frame(&frame).unwrap();
        assert!(report.is_bus_off());
        assert_eq!(report.new_state, Some(BusState::BusOff));
        assert!(describe(&report).contains("bus-off"));
    }

    #[test]
    fn error_passive_and_counters_are_reported() {
        let data = [0, controller::TX_PASSIVE, 0, 0, 0, 0, 130, 5];
        let frame = CanFrame::new_error(CAN_ERR_CRTL | CAN_ERR_CNT, data).unwrap();
        let report = decode_error_frame(&frame).unwrap();
        assert!(report.is_error_passive());
        assert_eq!(report.new_state, Some(BusState::Passive));
        assert_eq!(report.error_counters, Some((130, 5)));
    }

    #[test]
    fn warning_overflow_and_recovery() {
        let warn = CanFrame::new_error(
            CAN_ERR_CRTL,
            [
                0,
                controller::RX_WARNING | controller::RX_OVERFLOW,
                0,
                0,
                0,
                0,
                0,
                0,
            ],
        )
        .unwrap();
        let report = decode_error_frame(&warn).unwrap();
        assert_eq!(report.new_state, Some(BusState::Warning));
        assert!(report.is_overflow());
        let restarted = CanFrame::new_error(CAN_ERR_RESTARTED, [0; 8]).unwrap();
        assert_eq!(
            decode_error_frame(&restarted).unwrap().new_state,
            Some(BusState::Active)
        );
        let data_frame = CanFrame::new_standard(0x100, &[1]).unwrap();
        assert!(decode_error_frame(&data_frame).is_none());
    }
}
