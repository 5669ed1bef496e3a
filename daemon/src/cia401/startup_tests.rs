//! [`start_module`] against a module thread: an [`SdoServer`] over a small object dictionary
//! on an in-memory bus, answering NMT reset communication with its boot-up. Faults injected:
//! the device type, an object that keeps another value than written, an object never
//! answered, a missing boot-up.

use std::collections::HashMap;
use std::sync::{Arc, Mutex};

use io_drivers::canopen::od::MAX_OBJECT_LEN;
use io_drivers::canopen::{ObjectDictionary, SdoAbortCode, SdoServer};
use io_drivers::{CanFrame, MemoryBus};

use super::*;
use crate::config::BusProfile;

/// The module's object dictionary: every object readable and writable as bytes.
#[derive(Default)]
struct Dictionary {
    objects: HashMap<(u16, u8), Vec<u8>>,
    /// Writes to this object store another value (a module that does not take it).
    sticky: Option<(u16, u8)>,
}

impl ObjectDictionary for Dictionary {
    fn read(
        &self,
        index: u16,
        sub: u8,
        out: &mut [u8; MAX_OBJECT_LEN],
    ) -> Result<usize, SdoAbortCode> {
        let value = self
            .objects
            .get(&(index, sub))
            .ok_or(SdoAbortCode::OBJECT_DOES_NOT_EXIST)?;
        out[..value.len()].copy_from_slice(value);
        Ok(value.len())
    }
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        let mut data = data.to_vec();
        if self.sticky == Some((index, sub)) {
            data[0] = data[0].wrapping_add(1);
        }
        self.objects.insert((index, sub), data);
        Ok(())
    }
}

/// What the module thread does wrong.
#[derive(Default, Clone)]
struct Faults {
    device_type: Option<u32>,
    sticky: Option<(u16, u8)>,
    /// SDO requests for this index are never answered.
    silent_index: Option<u16>,
    no_boot_up: bool,
}

const NODE: u8 = 0x10;

/// The module's dictionary and the NMT commands it received.
type Module = (Arc<Mutex<Dictionary>>, Arc<Mutex<Vec<[u8; 2]>>>);

/// The module stops after this long without a frame (every start-up here is over sooner).
const MODULE_IDLE_EXIT: std::time::Duration = std::time::Duration::from_secs(2);

/// Runs the module on `bus` until it has heard nothing for [`MODULE_IDLE_EXIT`]; its
/// dictionary and the NMT commands it received.
fn spawn_module(mut bus: MemoryBus, faults: Faults) -> Module {
    let mut od = Dictionary {
        sticky: faults.sticky,
        ..Dictionary::default()
    };
    let device_type = faults.device_type.unwrap_or(0x000C_0191);
    od.objects
        .insert((0x1000, 0), device_type.to_le_bytes().to_vec());
    od.objects
        .insert((0x1018, 1), 0x0000_0A0Bu32.to_le_bytes().to_vec());
    od.objects
        .insert((0x1018, 2), 0x0000_0401u32.to_le_bytes().to_vec());
    let od = Arc::new(Mutex::new(od));
    let nmt = Arc::new(Mutex::new(Vec::new()));
    let (od_thread, nmt_thread) = (Arc::clone(&od), Arc::clone(&nmt));
    std::thread::spawn(move || {
        let node = NodeId::new(NODE).unwrap();
        let mut server = SdoServer::new(node);
        while let Ok(Some(frame)) = bus.recv_timeout(MODULE_IDLE_EXIT) {
            if frame.id() == 0 && frame.len() == 2 {
                nmt_thread
                    .lock()
                    .unwrap()
                    .push([frame.data()[0], frame.data()[1]]);
                if frame.data()[0] == 0x82 && !faults.no_boot_up {
                    let boot_up = CanFrame::new_standard(0x700 + u32::from(NODE), &[0]).unwrap();
                    let _ = bus.send(&boot_up);
                }
                continue;
            }
            let index = frame
                .data()
                .get(1..3)
                .map(|b| u16::from_le_bytes([b[0], b[1]]));
            if faults.silent_index.is_some() && index == faults.silent_index {
                continue;
            }
            let answer = server.on_frame(&frame, &mut *od_thread.lock().unwrap());
            if let Some(answer) = answer {
                let _ = bus.send(&answer);
            }
        }
    });
    (od, nmt)
}

fn config() -> DaemonConfig {
    let mut config = DaemonConfig::default();
    config.bus.profile = BusProfile::Cia401;
    config.cia401.sdo_timeout_ms = 100;
    config.cia401.boot_timeout_ms = 200;
    config
}

/// The start-up's result, the module's dictionary and the NMT commands it received.
type Started = (Result<Cia401Layout, StartupError>, Module);

fn start(faults: Faults, config: &DaemonConfig) -> Started {
    let (mut daemon, module) = MemoryBus::pair();
    let module = spawn_module(module, faults);
    (start_module(&mut daemon, config), module)
}

fn object_u32(od: &Dictionary, index: u16, sub: u8) -> u32 {
    let bytes = &od.objects[&(index, sub)];
    let mut word = [0u8; 4];
    word[..bytes.len()].copy_from_slice(bytes);
    u32::from_le_bytes(word)
}

#[test]
fn start_up_maps_the_pdos_writes_the_safety_objects_and_starts_the_module() {
    let (result, (od, nmt)) = start(Faults::default(), &config());
    let layout = result.expect("start-up");
    let od = od.lock().unwrap();
    // TPDO1: the four inputs in the config's order, synchronous every SYNC, enabled
    assert_eq!(object_u32(&od, 0x1A00, 0), 4);
    for (sub, entry) in [
        (1, 0x6401_0110),
        (2, 0x6401_0210),
        (3, 0x6401_0310),
        (4, 0x6401_0410),
    ] {
        assert_eq!(object_u32(&od, 0x1A00, sub), entry, "0x1A00:{sub}");
    }
    assert_eq!(object_u32(&od, 0x1800, 1), 0x190);
    assert_eq!(object_u32(&od, 0x1800, 2), 1);
    // RPDO1: the valve output, on reception
    assert_eq!(object_u32(&od, 0x1600, 0), 1);
    assert_eq!(object_u32(&od, 0x1600, 1), 0x6411_0110);
    assert_eq!(object_u32(&od, 0x1400, 1), 0x210);
    assert_eq!(object_u32(&od, 0x1400, 2), 255);
    // heartbeats, error behaviour, the output's error mode and value (the closed centre)
    assert_eq!(object_u32(&od, 0x1017, 0), 50);
    assert_eq!(object_u32(&od, 0x1016, 1), (1 << 16) | 100);
    assert_eq!(object_u32(&od, 0x1029, 1), 0);
    assert_eq!(object_u32(&od, 0x6443, 1), 1);
    assert_eq!(object_u32(&od, 0x6444, 1), 16384);
    // the layout the port decodes with
    assert_eq!((layout.tpdo_cob_id, layout.tpdo_len), (0x190, 8));
    assert_eq!(layout.inputs.map(|f| f.byte_offset), [0, 2, 4, 6]);
    assert_eq!((layout.rpdo_cob_id, layout.rpdo_len), (0x210, 2));
    // NMT: reset communication first, start last (the start goes out as the start-up
    // returns: wait for the module's thread to take it in, without a time verdict)
    for _ in 0..1000 {
        if nmt.lock().unwrap().len() >= 2 {
            break;
        }
        std::thread::sleep(std::time::Duration::from_millis(5));
    }
    assert_eq!(*nmt.lock().unwrap(), [[0x82, NODE], [0x01, NODE]]);
}

#[test]
fn the_inputs_are_mapped_in_the_configured_order() {
    let mut config = config();
    config.cia401.inputs.position = 4;
    config.cia401.inputs.supply = 1;
    config.cia401.tpdo = 3;
    let (result, (od, _)) = start(Faults::default(), &config);
    result.expect("start-up");
    let od = od.lock().unwrap();
    assert_eq!(object_u32(&od, 0x1A02, 1), 0x6401_0410);
    assert_eq!(object_u32(&od, 0x1A02, 4), 0x6401_0110);
    assert_eq!(object_u32(&od, 0x1802, 1), 0x390);
}

#[test]
fn a_wrong_device_type_is_refused_quoting_the_value_read() {
    for (value, says) in [
        (0x000C_0192, "0x0191"),
        (0x0004_0191, "analog outputs"),
        (0x0008_0191, "analog inputs"),
    ] {
        let faults = Faults {
            device_type: Some(value),
            ..Faults::default()
        };
        let (result, (od, nmt)) = start(faults, &config());
        let text = result.expect_err("refused").to_string();
        assert!(text.contains(&format!("{value:#010X}")), "{text}");
        assert!(text.contains(says), "{text}");
        assert!(text.contains("0x1000"), "{text}");
        // nothing written, never started
        assert!(!od.lock().unwrap().objects.contains_key(&(0x1A00, 0)));
        assert_eq!(nmt.lock().unwrap().len(), 1, "only the reset");
    }
}

#[test]
fn a_value_that_does_not_read_back_is_refused_naming_the_object() {
    let faults = Faults {
        sticky: Some((0x1017, 0)),
        ..Faults::default()
    };
    let (result, (_, nmt)) = start(faults, &config());
    let error = result.expect_err("refused");
    assert!(
        matches!(
            error,
            StartupError::ReadBack {
                index: 0x1017,
                sub: 0,
                written: 50,
                read: 51
            }
        ),
        "{error}"
    );
    assert!(error.to_string().contains("0x1017:0"), "{error}");
    assert!(
        !nmt.lock().unwrap().contains(&[0x01, NODE]),
        "never started"
    );
}

#[test]
fn an_sdo_timeout_names_the_object() {
    let faults = Faults {
        silent_index: Some(0x1016),
        ..Faults::default()
    };
    let (result, (_, nmt)) = start(faults, &config());
    let text = result.expect_err("timeout").to_string();
    assert!(text.contains("0x1016:1"), "{text}");
    assert!(text.contains("no answer"), "{text}");
    assert!(!nmt.lock().unwrap().contains(&[0x01, NODE]));
}

#[test]
fn a_missing_boot_up_and_a_wrong_identity_are_refused() {
    let faults = Faults {
        no_boot_up: true,
        ..Faults::default()
    };
    let (result, (_, _)) = start(faults, &config());
    assert!(
        matches!(result, Err(StartupError::NoBootUp { node: NODE, .. })),
        "{result:?}"
    );

    let mut config = config();
    config.cia401.expected_vendor_id = Some(0x0A0B);
    config.cia401.expected_product_code = Some(0x0402);
    let (result, (_, _)) = start(Faults::default(), &config);
    let text = result.expect_err("wrong product").to_string();
    assert!(
        text.contains("product_code") && text.contains("0x00000401"),
        "{text}"
    );
}
