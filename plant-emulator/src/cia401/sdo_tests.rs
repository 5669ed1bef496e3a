//! Unit tests of the CiA 401 node's SDO service over frames (io-drivers' SDO codec and
//! server): expedited and segmented uploads, downloads that take effect (0x1017, 0x1016), the
//! PDO parameters' state rule, and no answer in stopped.

use io_drivers::canopen::sdo::{SdoRequest, SdoResponse};
use io_drivers::canopen::SdoAbortCode;
use io_drivers::CanFrame;

use super::*;
use crate::config::PlantConfig;
use crate::daq::NodeSettings;
use crate::plant::Plant;

const MS: u64 = 1_000_000;

fn booted() -> Cia401Node {
    let plant = Plant::new(PlantConfig::default()).unwrap();
    let mut node = Cia401Node::new(plant, NodeSettings::default(), Cia401Config::default(), &[]);
    node.boot(0);
    node
}

/// Sends `request`, returns the node's SDO response (the only frame on 0x590).
fn sdo(node: &mut Cia401Node, request: SdoRequest, now_ns: u64) -> Option<SdoResponse> {
    let frame = request.encode(node.settings().node_id);
    let out = node.on_frame(&frame, now_ns);
    let responses: Vec<&CanFrame> = out.frames().filter(|f| f.id() == 0x590).collect();
    assert!(responses.len() <= 1);
    responses
        .first()
        .map(|f| SdoResponse::decode(f.data()).unwrap())
}

fn upload(node: &mut Cia401Node, index: u16, sub: u8) -> Result<Vec<u8>, SdoAbortCode> {
    match sdo(node, SdoRequest::InitiateUpload { index, sub }, 0).unwrap() {
        SdoResponse::InitiateUpload {
            expedited: Some((data, len)),
            ..
        } => Ok(data[..usize::from(len)].to_vec()),
        SdoResponse::InitiateUpload {
            expedited: None, ..
        } => {
            let mut value = Vec::new();
            let mut toggle = false;
            loop {
                match sdo(node, SdoRequest::UploadSegment { toggle }, 0).unwrap() {
                    SdoResponse::UploadSegment {
                        data, len, last, ..
                    } => {
                        value.extend_from_slice(&data[..usize::from(len)]);
                        if last {
                            return Ok(value);
                        }
                    }
                    other => panic!("unexpected {other:?}"),
                }
                toggle = !toggle;
            }
        }
        SdoResponse::Abort { code, .. } => Err(code),
        other => panic!("unexpected {other:?}"),
    }
}

fn download(
    node: &mut Cia401Node,
    index: u16,
    sub: u8,
    bytes: &[u8],
    now_ns: u64,
) -> Result<(), SdoAbortCode> {
    let mut data = [0u8; 4];
    data[..bytes.len()].copy_from_slice(bytes);
    let request = SdoRequest::InitiateDownload {
        index,
        sub,
        expedited: Some((data, bytes.len() as u8)),
        size: Some(bytes.len() as u32),
    };
    match sdo(node, request, now_ns).unwrap() {
        SdoResponse::DownloadAck { .. } => Ok(()),
        SdoResponse::Abort { code, .. } => Err(code),
        other => panic!("unexpected {other:?}"),
    }
}

#[test]
fn expedited_and_segmented_uploads() {
    let mut node = booted();
    assert_eq!(
        upload(&mut node, 0x1000, 0),
        Ok(0x000C_0191u32.to_le_bytes().to_vec())
    );
    assert_eq!(
        upload(&mut node, 0x1008, 0),
        Ok(b"pneuma-plant CiA 401 emulator".to_vec())
    );
    assert_eq!(
        upload(&mut node, 0x1234, 0),
        Err(SdoAbortCode::OBJECT_DOES_NOT_EXIST)
    );
    assert_eq!(upload(&mut node, 0x1017, 0), Ok(vec![100, 0]));
}

#[test]
fn downloads_take_effect_and_pdo_parameters_need_pre_operational() {
    let mut node = booted();
    download(&mut node, 0x1017, 0, &20u16.to_le_bytes(), 5 * MS).unwrap();
    assert_eq!(node.next_wakeup_ns(), 25 * MS);
    download(
        &mut node,
        0x1016,
        1,
        &((1u32 << 16) | 30).to_le_bytes(),
        5 * MS,
    )
    .unwrap();
    assert_eq!(node.consumer.watched, Some((1, 30 * MS)));
    node.on_frame(
        &CanFrame::new_standard(0x000, &[0x01, 0x10]).unwrap(),
        6 * MS,
    );
    assert_eq!(
        download(&mut node, 0x1800, 2, &[1], 7 * MS),
        Err(SdoAbortCode::CANNOT_STORE_DEVICE_STATE)
    );
    download(&mut node, 0x6411, 1, &20000i16.to_le_bytes(), 7 * MS).unwrap();
    assert_eq!(node.od().output, 20000);
    // stopped: no answer
    node.on_frame(
        &CanFrame::new_standard(0x000, &[0x02, 0x10]).unwrap(),
        8 * MS,
    );
    assert_eq!(
        sdo(
            &mut node,
            SdoRequest::InitiateUpload {
                index: 0x1000,
                sub: 0
            },
            9 * MS
        ),
        None
    );
}
