//! The CANopen parts that run on a node's or the daemon's cycle allocate nothing: the SDO
//! server's transfers (frame in, frame out, over a fixed-array dictionary) and the PDO field
//! decode and encode. A counting global allocator watches this thread.

use io_drivers::canopen::od::MAX_OBJECT_LEN;
use io_drivers::canopen::sdo::{SdoRequest, SdoResponse};
use io_drivers::canopen::{MappedObject, ObjectDictionary, PdoMapping, SdoAbortCode, SdoServer};
use io_drivers::NodeId;
use testkit::alloc::allocations_during;

#[global_allocator]
static GLOBAL: testkit::alloc::CountingAllocator = testkit::alloc::CountingAllocator;

/// One object 0x1008:00 in a fixed buffer.
struct OneObject {
    value: [u8; MAX_OBJECT_LEN],
    len: usize,
}

impl ObjectDictionary for OneObject {
    fn read(
        &self,
        index: u16,
        sub: u8,
        out: &mut [u8; MAX_OBJECT_LEN],
    ) -> Result<usize, SdoAbortCode> {
        if (index, sub) != (0x1008, 0) {
            return Err(SdoAbortCode::OBJECT_DOES_NOT_EXIST);
        }
        out[..self.len].copy_from_slice(&self.value[..self.len]);
        Ok(self.len)
    }
    fn write(&mut self, index: u16, sub: u8, data: &[u8]) -> Result<(), SdoAbortCode> {
        if (index, sub) != (0x1008, 0) {
            return Err(SdoAbortCode::OBJECT_DOES_NOT_EXIST);
        }
        self.value[..data.len()].copy_from_slice(data);
        self.len = data.len();
        Ok(())
    }
}

/// A segmented download of 20 bytes, then a segmented upload of them and a failed upload.
fn transfers(server: &mut SdoServer, od: &mut OneObject, node: NodeId) -> usize {
    let mut answers = 0;
    let mut ask = |request: SdoRequest| {
        let frame = server
            .on_frame(&request.encode(node), od)
            .expect("an answer");
        answers += usize::from(SdoResponse::decode(frame.data()).is_ok());
    };
    ask(SdoRequest::InitiateDownload {
        index: 0x1008,
        sub: 0,
        expedited: None,
        size: Some(20),
    });
    for (i, len) in [7u8, 7, 6].into_iter().enumerate() {
        ask(SdoRequest::DownloadSegment {
            toggle: i % 2 == 1,
            data: [i as u8; 7],
            len,
            last: i == 2,
        });
    }
    ask(SdoRequest::InitiateUpload {
        index: 0x1008,
        sub: 0,
    });
    for i in 0..3 {
        ask(SdoRequest::UploadSegment { toggle: i % 2 == 1 });
    }
    ask(SdoRequest::InitiateUpload {
        index: 0x1009,
        sub: 0,
    });
    answers
}

#[test]
fn sdo_server_transfers_do_not_allocate() {
    let node = NodeId::new(5).unwrap();
    let mut server = SdoServer::new(node);
    let mut od = OneObject {
        value: [0; MAX_OBJECT_LEN],
        len: 0,
    };
    let mut answers = 0;
    let allocations = allocations_during(|| {
        for _ in 0..100 {
            answers += transfers(&mut server, &mut od, node);
        }
    });
    assert_eq!(allocations, 0);
    assert_eq!(answers, 100 * 9);
    assert_eq!(od.len, 20);
}

#[test]
fn pdo_field_decode_and_encode_do_not_allocate() {
    let objects = [
        MappedObject {
            index: 0x6401,
            sub: 1,
            bits: 16,
        },
        MappedObject {
            index: 0x6401,
            sub: 2,
            bits: 16,
        },
        MappedObject {
            index: 0x6444,
            sub: 1,
            bits: 32,
        },
    ];
    let mapping = PdoMapping::new(&objects).unwrap();
    let fields = [
        mapping.field(0x6401, 1).unwrap(),
        mapping.field(0x6401, 2).unwrap(),
        mapping.field(0x6444, 1).unwrap(),
    ];
    let mut pdo = [0u8; 8];
    let mut sum = 0i64;
    let allocations = allocations_during(|| {
        for i in 0..1000i16 {
            fields[0].write_i16(&mut pdo, i);
            fields[1].write_i16(&mut pdo, -i);
            fields[2].write_i32(&mut pdo, i32::from(i) * 1000);
            sum += i64::from(fields[0].read_i16(&pdo).unwrap_or(0))
                + i64::from(fields[1].read_i16(&pdo).unwrap_or(0))
                + i64::from(fields[2].read_i32(&pdo).unwrap_or(0));
        }
    });
    assert_eq!(allocations, 0);
    assert_eq!(sum, (0..1000i64).map(|i| i * 1000).sum::<i64>());
}
