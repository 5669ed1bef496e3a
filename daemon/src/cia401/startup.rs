//! Start-up of a CiA 401 module (`bus.profile = "cia401"`), before the loop and never on the
//! RT path (it allocates, waits and logs):
//! 1. NMT reset communication to the module, then wait for its boot-up (`0x700 + node`, state
//!    0x00) within `cia401.boot_timeout_ms`;
//! 2. read 0x1000 (device type: CiA 401 with analog inputs and outputs, else refused quoting
//!    the value read) and, when configured, 0x1018:1 / 0x1018:2 (vendor id, product code);
//! 3. configure the TPDO (the four inputs of 0x6401 in the order of `[cia401.inputs]`) and
//!    the RPDO (the valve's 0x6411 sub) with [`PdoMapping::configure_writes`];
//! 4. write 0x1017 (the module's heartbeat), 0x1016:1 (its consumer heartbeat watching the
//!    daemon), 0x1029:1 (error behaviour), 0x6443 (error mode: go to the error value) and
//!    0x6444 (the error value, the closed centre);
//! 5. every value written is read back and compared (a mismatch names the object);
//! 6. NMT start. The loop then SYNCs ([`super::Cia401Daq`]).
//!
//! The result, [`Cia401Layout`], holds where each value sits in the PDOs, resolved here so
//! the cyclic code only shifts bytes.

use std::time::{Duration, Instant};

use io_drivers::canopen::objects::{
    ANALOG_INPUT_16, ANALOG_OUTPUT_16, ANALOG_OUTPUT_ERROR_MODE, ANALOG_OUTPUT_ERROR_VALUE,
    CONSUMER_HEARTBEAT_TIME, DEVICE_TYPE, DEVICE_TYPE_ANALOG_INPUT, DEVICE_TYPE_ANALOG_OUTPUT,
    ERROR_BEHAVIOUR, IDENTITY, PRODUCER_HEARTBEAT_TIME, PROFILE_CIA401, RPDO_COMMUNICATION_BASE,
    TPDO_COMMUNICATION_BASE,
};
use io_drivers::canopen::pdo::{PdoMappingError, SdoWrite};
use io_drivers::canopen::{MappedObject, PdoDirection, PdoField, PdoMapping, SdoClient, SdoError};
use io_drivers::protocol::{Nmt, NmtCommand, COB_HEARTBEAT_BASE};
use io_drivers::{Bus, BusError, NodeId};

use crate::config::DaemonConfig;

/// Bit 30 of a PDO COB-ID: "no RTR allowed", which a module may set on its own.
const PDO_COB_ID_NO_RTR: u32 = 1 << 30;

/// Where the loop's values sit in the module's PDOs, as configured at start-up. `Copy`.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct Cia401Layout {
    /// COB-ID of the TPDO carrying the inputs.
    pub tpdo_cob_id: u32,
    /// The TPDO's length, bytes.
    pub tpdo_len: usize,
    /// Position, p1, p2, supply in the TPDO.
    pub inputs: [PdoField; 4],
    /// COB-ID of the RPDO carrying the valve output.
    pub rpdo_cob_id: u32,
    /// The RPDO's length, bytes.
    pub rpdo_len: usize,
    /// The valve output in the RPDO.
    pub valve: PdoField,
}

/// Why the module could not be started; each names the step or the object.
#[derive(Debug, thiserror::Error)]
pub enum StartupError {
    #[error("CiA 401 start-up, {step}: bus: {source}")]
    Bus {
        step: &'static str,
        #[source]
        source: BusError,
    },
    #[error("CiA 401 start-up: no boot-up from node {node} within {timeout:?} after NMT reset communication")]
    NoBootUp { node: u8, timeout: Duration },
    #[error("CiA 401 start-up: {0}")]
    Sdo(#[from] SdoError),
    #[error("CiA 401 start-up: node {node}'s device type 0x1000 reads {value:#010X}: {reason}")]
    DeviceType {
        node: u8,
        value: u32,
        reason: &'static str,
    },
    #[error("CiA 401 start-up: node {node}'s 0x1018:{sub} ({what}) reads {read:#010X}, expected {expected:#010X} (cia401.expected_{what})")]
    Identity {
        node: u8,
        sub: u8,
        what: &'static str,
        read: u32,
        expected: u32,
    },
    #[error("CiA 401 start-up: object {index:#06X}:{sub} reads back {read:#X} after writing {written:#X}")]
    ReadBack {
        index: u16,
        sub: u8,
        written: u32,
        read: u32,
    },
    #[error("CiA 401 start-up: PDO mapping: {0}")]
    Mapping(#[from] PdoMappingError),
    #[error("CiA 401 start-up: object {index:#06X}:{sub} is not in the configured {pdo} mapping")]
    NotMapped {
        pdo: &'static str,
        index: u16,
        sub: u8,
    },
}

/// The predefined COB-ID of PDO `number` (1..=4; CiA 301's pre-defined connection set), or
/// `None` above 4 (then the module's own COB-ID is kept).
fn predefined_cob_id(direction: PdoDirection, number: u16, node: NodeId) -> Option<u32> {
    let base = match direction {
        PdoDirection::Tpdo => 0x180,
        PdoDirection::Rpdo => 0x200,
    };
    (1..=4)
        .contains(&number)
        .then(|| base + 0x100 * (u32::from(number) - 1) + u32::from(node.get()))
}

/// Checks 0x1000: CiA 401 (low 16 bits 0x0191) with analog inputs and outputs.
pub fn check_device_type(node: NodeId, value: u32) -> Result<(), StartupError> {
    let reason = if value & 0xFFFF != u32::from(PROFILE_CIA401) {
        "not a CiA 401 device (low 16 bits must be 0x0191)"
    } else if value & DEVICE_TYPE_ANALOG_INPUT == 0 {
        "a CiA 401 device without analog inputs (bit 18)"
    } else if value & DEVICE_TYPE_ANALOG_OUTPUT == 0 {
        "a CiA 401 device without analog outputs (bit 19)"
    } else {
        return Ok(());
    };
    Err(StartupError::DeviceType {
        node: node.get(),
        value,
        reason,
    })
}

/// NMT reset communication, then the boot-up within `timeout`.
fn reset_communication(
    bus: &mut dyn Bus,
    node: NodeId,
    timeout: Duration,
) -> Result<(), StartupError> {
    let reset = Nmt {
        command: NmtCommand::ResetCommunication,
        target_node: node.get(),
    };
    bus.send(&reset.encode())
        .map_err(|source| StartupError::Bus {
            step: "NMT reset communication",
            source,
        })?;
    tracing::info!(
        node = node.get(),
        "CiA 401: NMT reset communication sent, waiting for boot-up"
    );
    let deadline = Instant::now() + timeout;
    let boot_up_id = COB_HEARTBEAT_BASE + u32::from(node.get());
    while Instant::now() < deadline {
        match bus.recv_deadline(deadline) {
            Ok(Some(frame))
                if !frame.is_error()
                    && frame.id() == boot_up_id
                    && frame.data().first() == Some(&0) =>
            {
                tracing::info!(node = node.get(), "CiA 401: boot-up received");
                return Ok(());
            }
            Ok(Some(_)) => {}
            Ok(None) => break,
            Err(source) => {
                return Err(StartupError::Bus {
                    step: "waiting for the boot-up",
                    source,
                })
            }
        }
    }
    Err(StartupError::NoBootUp {
        node: node.get(),
        timeout,
    })
}

/// Writes `value` (`len` bytes) to `index:sub`, reads it back and compares (`mask`: the bits
/// compared).
fn write_checked(sdo: &mut SdoClient<'_>, write: SdoWrite, mask: u32) -> Result<(), StartupError> {
    let bytes = write.value.to_le_bytes();
    let len = usize::from(write.len).clamp(1, 4);
    sdo.download(write.index, write.sub, &bytes[..len])?;
    let read = sdo.upload_u32(write.index, write.sub)?;
    let value_mask = if len == 4 {
        u32::MAX
    } else {
        (1u32 << (8 * len)) - 1
    };
    if read & mask & value_mask != write.value & mask & value_mask {
        return Err(StartupError::ReadBack {
            index: write.index,
            sub: write.sub,
            written: write.value,
            read,
        });
    }
    tracing::debug!(
        index = write.index,
        sub = write.sub,
        value = write.value,
        "CiA 401: written and read back"
    );
    Ok(())
}

/// The bits of a configuration write that must read back as written.
fn compare_mask(write: &SdoWrite) -> u32 {
    let communication = (RPDO_COMMUNICATION_BASE..RPDO_COMMUNICATION_BASE + 0x200)
        .contains(&write.index)
        || (TPDO_COMMUNICATION_BASE..TPDO_COMMUNICATION_BASE + 0x200).contains(&write.index);
    if communication && write.sub == 1 {
        !PDO_COB_ID_NO_RTR
    } else {
        u32::MAX
    }
}

/// Configures PDO `number` to `mapping`; returns its COB-ID.
fn configure_pdo(
    sdo: &mut SdoClient<'_>,
    node: NodeId,
    direction: PdoDirection,
    number: u16,
    transmission_type: u8,
    mapping: &PdoMapping,
) -> Result<u32, StartupError> {
    let cob_id = match predefined_cob_id(direction, number, node) {
        Some(id) => id,
        None => {
            let base = match direction {
                PdoDirection::Tpdo => TPDO_COMMUNICATION_BASE,
                PdoDirection::Rpdo => RPDO_COMMUNICATION_BASE,
            };
            sdo.upload_u32(base + (number - 1), 1)? & 0x7FF
        }
    };
    for write in mapping.configure_writes(direction, number, cob_id, transmission_type) {
        write_checked(sdo, write, compare_mask(&write))?;
    }
    tracing::info!(
        ?direction,
        number,
        cob_id = format_args!("{cob_id:#05X}"),
        transmission_type,
        "CiA 401: PDO configured"
    );
    Ok(cob_id)
}

/// Runs the start-up on `bus` for the `[cia401]` settings of `config` (which must be valid).
/// Sets no receive filters of its own: call it before [`super::Cia401Daq::new`] sets them.
pub fn start_module(
    bus: &mut dyn Bus,
    config: &DaemonConfig,
) -> Result<Cia401Layout, StartupError> {
    let c = &config.cia401;
    let node = config.bus.node_id;
    bus.set_filters(&[]).map_err(|source| StartupError::Bus {
        step: "receive filters",
        source,
    })?;
    reset_communication(
        bus,
        node,
        Duration::from_millis(u64::from(c.boot_timeout_ms)),
    )?;

    let timeout = Duration::from_millis(u64::from(c.sdo_timeout_ms));
    let mut sdo = SdoClient::new(bus, node, timeout);
    let device_type = sdo.upload_u32(DEVICE_TYPE, 0)?;
    check_device_type(node, device_type)?;
    tracing::info!(
        node = node.get(),
        device_type = format_args!("{device_type:#010X}"),
        "CiA 401: device type checked"
    );
    for (sub, what, expected) in [
        (1, "vendor_id", c.expected_vendor_id),
        (2, "product_code", c.expected_product_code),
    ] {
        let Some(expected) = expected else { continue };
        let read = sdo.upload_u32(IDENTITY, sub)?;
        if read != expected {
            return Err(StartupError::Identity {
                node: node.get(),
                sub,
                what,
                read,
                expected,
            });
        }
        tracing::info!(
            node = node.get(),
            what,
            value = read,
            "CiA 401: identity checked"
        );
    }

    let inputs = c.inputs.in_order().map(|(_, sub)| MappedObject {
        index: ANALOG_INPUT_16,
        sub,
        bits: 16,
    });
    let tpdo = PdoMapping::new(&inputs)?;
    let valve_object = MappedObject {
        index: ANALOG_OUTPUT_16,
        sub: c.valve_output,
        bits: 16,
    };
    let rpdo = PdoMapping::new(&[valve_object])?;
    let tpdo_cob_id = configure_pdo(
        &mut sdo,
        node,
        PdoDirection::Tpdo,
        c.tpdo,
        c.tpdo_transmission_type,
        &tpdo,
    )?;
    let rpdo_cob_id = configure_pdo(
        &mut sdo,
        node,
        PdoDirection::Rpdo,
        c.rpdo,
        c.rpdo_transmission_type,
        &rpdo,
    )?;

    let consumer =
        (u32::from(c.master_node_id.get()) << 16) | u32::from(c.module_consumer_heartbeat_ms);
    let error_value = config.cia401_valve_error_value();
    for (index, sub, value, len) in [
        (
            PRODUCER_HEARTBEAT_TIME,
            0,
            u32::from(c.module_heartbeat_ms),
            2,
        ),
        (CONSUMER_HEARTBEAT_TIME, 1, consumer, 4),
        (ERROR_BEHAVIOUR, 1, u32::from(c.error_behaviour), 1),
        (ANALOG_OUTPUT_ERROR_MODE, c.valve_output, 1, 1),
        (
            ANALOG_OUTPUT_ERROR_VALUE,
            c.valve_output,
            error_value as u32,
            4,
        ),
    ] {
        write_checked(
            &mut sdo,
            SdoWrite {
                index,
                sub,
                value,
                len,
            },
            u32::MAX,
        )?;
        tracing::info!(
            index = format_args!("{index:#06X}"),
            sub,
            value,
            "CiA 401: written and read back"
        );
    }

    let field = |mapping: &PdoMapping, pdo, object: MappedObject| {
        mapping
            .field(object.index, object.sub)
            .ok_or(StartupError::NotMapped {
                pdo,
                index: object.index,
                sub: object.sub,
            })
    };
    let layout = Cia401Layout {
        tpdo_cob_id,
        tpdo_len: tpdo.byte_len(),
        inputs: [
            field(&tpdo, "TPDO", inputs[0])?,
            field(&tpdo, "TPDO", inputs[1])?,
            field(&tpdo, "TPDO", inputs[2])?,
            field(&tpdo, "TPDO", inputs[3])?,
        ],
        rpdo_cob_id,
        rpdo_len: rpdo.byte_len(),
        valve: field(&rpdo, "RPDO", valve_object)?,
    };
    let start = Nmt {
        command: NmtCommand::Start,
        target_node: node.get(),
    };
    bus.send(&start.encode())
        .map_err(|source| StartupError::Bus {
            step: "NMT start",
            source,
        })?;
    tracing::info!(
        node = node.get(),
        ?layout,
        "CiA 401: configured, NMT start sent"
    );
    Ok(layout)
}

#[cfg(test)]
#[path = "startup_tests.rs"]
mod tests;
