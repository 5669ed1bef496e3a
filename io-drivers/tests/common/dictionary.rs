//! A small CiA 401-like object dictionary for the SDO tests and an [`SdoServer`] serving it
//! on a thread over any [`Bus`] end.

use std::collections::BTreeMap;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::thread::JoinHandle;
use std::time::Duration;

use io_drivers::canopen::od::MAX_OBJECT_LEN;
use io_drivers::canopen::{ObjectDictionary, SdoAbortCode, SdoServer};
use io_drivers::{Bus, NodeId};

/// The device name the sample dictionary holds at 0x1008 (28 bytes: 4 segments).
pub const DEVICE_NAME: &[u8] = b"pneuma emulated CiA 401 node";

/// A dictionary of byte values. 0x1000 is read only, 0x2000 write only; with `open`, a write
/// to a missing object creates it.
#[derive(Debug, Default, Clone)]
pub struct Dictionary {
    pub objects: BTreeMap<(u16, u8), Vec<u8>>,
    pub writes: usize,
    pub open: bool,
}

impl Dictionary {
    /// 0x1000 device type (CiA 401, analog in and out), 0x1001 error register, 0x1008 name,
    /// 0x1017 heartbeat time, 0x2000 (write only) and 0x2001 (empty).
    pub fn sample() -> Self {
        let mut od = Dictionary::default();
        od.objects
            .insert((0x1000, 0), 0x000C_0191u32.to_le_bytes().to_vec());
        od.objects.insert((0x1001, 0), vec![0x81]);
        od.objects.insert((0x1008, 0), DEVICE_NAME.to_vec());
        od.objects.insert((0x1017, 0), vec![0, 0]);
        od.objects.insert((0x2000, 0), vec![]);
        od.objects.insert((0x2001, 0), vec![]);
        od
    }
}

impl ObjectDictionary for Dictionary {
    fn read(
        &self,
        index: u16,
        sub: u8,
        out: &mut [u8; MAX_OBJECT_LEN],
    ) -> Result<usize, SdoAbortCode> {
        if index == 0x2000 {
            return Err(SdoAbortCode::WRITE_ONLY);
        }
        let value = self
            .objects
            .get(&(index, sub))
            .ok_or(SdoAbortCode::OBJECT_DOES_NOT_EXIST)?;
        out[..value.len()].copy_from_slice(value);
        Ok(value.len())
    }
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        if index == 0x1000 {
            return Err(SdoAbortCode::READ_ONLY);
        }
        if !self.open && !self.objects.contains_key(&(index, sub)) {
            return Err(SdoAbortCode::OBJECT_DOES_NOT_EXIST);
        }
        self.objects.insert((index, sub), data.to_vec());
        self.writes += 1;
        Ok(())
    }
}

/// An [`SdoServer`] answering on a thread until stopped.
pub struct ServedNode {
    stop: Arc<AtomicBool>,
    thread: JoinHandle<Dictionary>,
}

impl ServedNode {
    /// Serves `od` as `node` on `bus`.
    pub fn start(mut bus: impl Bus + 'static, node: NodeId, mut od: Dictionary) -> ServedNode {
        let stop = Arc::new(AtomicBool::new(false));
        let stopped = Arc::clone(&stop);
        let thread = std::thread::spawn(move || {
            let mut server = SdoServer::new(node);
            while !stopped.load(Ordering::Relaxed) {
                let Ok(Some(frame)) = bus.recv_timeout(Duration::from_millis(10)) else {
                    continue;
                };
                if let Some(answer) = server.on_frame(&frame, &mut od) {
                    bus.send(&answer).expect("the server sends its answer");
                }
            }
            od
        });
        ServedNode { stop, thread }
    }
    /// Stops the server; the dictionary as the transfers left it.
    pub fn stop(self) -> Dictionary {
        self.stop.store(true, Ordering::Relaxed);
        self.thread.join().expect("the server thread ends")
    }
}
