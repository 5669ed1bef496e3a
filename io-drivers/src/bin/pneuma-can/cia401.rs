//! `pneuma-can dump --profile cia401`: each frame as CiA 301 traffic (NMT, SYNC, EMCY,
//! heartbeat, SDO) and PDOs decoded by the mappings given with `--tpdo` / `--rpdo`
//! (`COBID=ENTRY,ENTRY,...`, entries as in a mapping object: 0x64010110 = 0x6401 sub 1,
//! 16 bits).

use io_drivers::canopen::{Cia301Frame, PdoDirection, PdoMapping};
use io_drivers::CanFrame;

/// A PDO's mapping for the dump, by its COB-ID.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct PdoSpec {
    pub cob_id: u32,
    pub direction: PdoDirection,
    pub mapping: PdoMapping,
}

/// `COBID=ENTRY,ENTRY,...` (hex numbers, 0x optional).
pub fn parse_pdo_spec(text: &str, direction: PdoDirection) -> Result<PdoSpec, String> {
    let hex = |t: &str| {
        let digits = t.trim().trim_start_matches("0x").trim_start_matches("0X");
        u32::from_str_radix(digits, 16).map_err(|_| format!("{t:?} is not a hex number"))
    };
    let (cob_id, entries) = text
        .split_once('=')
        .ok_or_else(|| format!("{text:?} is not COBID=ENTRY,..."))?;
    let cob_id = hex(cob_id)?;
    if cob_id > 0x7FF {
        return Err(format!("COB-ID 0x{cob_id:X} is not an 11-bit identifier"));
    }
    let entries = entries
        .split(',')
        .map(hex)
        .collect::<Result<Vec<u32>, String>>()?;
    let mapping = PdoMapping::from_entries(&entries).map_err(|e| e.to_string())?;
    Ok(PdoSpec {
        cob_id,
        direction,
        mapping,
    })
}

/// `parse_pdo_spec` for `--tpdo`.
pub fn parse_tpdo(text: &str) -> Result<PdoSpec, String> {
    parse_pdo_spec(text, PdoDirection::Tpdo)
}

/// `parse_pdo_spec` for `--rpdo`.
pub fn parse_rpdo(text: &str) -> Result<PdoSpec, String> {
    parse_pdo_spec(text, PdoDirection::Rpdo)
}

/// The decoded part of a dump line.
pub fn describe(frame: &CanFrame, pdos: &[PdoSpec]) -> String {
    let mapped = (!frame.is_extended() && frame.kind() == io_drivers::frame::FrameKind::Data)
        .then(|| pdos.iter().find(|pdo| pdo.cob_id == frame.id()))
        .flatten();
    let Some(pdo) = mapped else {
        return Cia301Frame::classify(frame).to_string();
    };
    let name = match Cia301Frame::classify(frame) {
        pdo_frame @ Cia301Frame::Pdo { .. } => pdo_frame.to_string(),
        _ if pdo.direction == PdoDirection::Tpdo => "TPDO".to_string(),
        _ => "RPDO".to_string(),
    };
    let data = frame.data();
    let mut values = Vec::new();
    for (object, field) in pdo.mapping.fields() {
        let value = if (0x6400..=0x64FF).contains(&object.index) {
            // CiA 401's analog objects are signed integers
            field.read_i32(data).map(|v| v.to_string())
        } else {
            field
                .read_u32(data)
                .map(|v| format!("0x{v:0width$X}", width = usize::from(object.bits / 4)))
        };
        let value = value.unwrap_or_else(|| "missing".to_string());
        values.push(format!("0x{:04X}:{}={value}", object.index, object.sub));
    }
    let mut line = format!("{name} {}", values.join(" "));
    if data.len() != pdo.mapping.byte_len() {
        line.push_str(&format!(
            " (length {}, mapping {})",
            data.len(),
            pdo.mapping.byte_len()
        ));
    }
    line
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn mapped_pdos_print_each_object() {
        let tpdo = parse_tpdo("0x185=0x64010110,0x64010210,0x60000108").unwrap();
        let rpdo = parse_rpdo("205=64110110").unwrap();
        let pdos = [tpdo, rpdo];
        let frame = CanFrame::new_standard(0x185, &[0x18, 0xFC, 0xFA, 0x00, 0x0F]).unwrap();
        assert_eq!(
            describe(&frame, &pdos),
            "TPDO1 node 5 0x6401:1=-1000 0x6401:2=250 0x6000:1=0x0F"
        );
        let short = CanFrame::new_standard(0x185, &[0x18, 0xFC]).unwrap();
        assert_eq!(
            describe(&short, &pdos),
            "TPDO1 node 5 0x6401:1=-1000 0x6401:2=missing 0x6000:1=missing (length 2, mapping 5)"
        );
        let frame = CanFrame::new_standard(0x205, &[0x00, 0x80]).unwrap();
        assert_eq!(describe(&frame, &pdos), "RPDO1 node 5 0x6411:1=-32768");
        let frame = CanFrame::new_standard(0x705, &[0x7F]).unwrap();
        assert_eq!(describe(&frame, &pdos), "HEARTBEAT node 5 pre-operational");
    }

    #[test]
    fn bad_specs_are_refused() {
        assert!(parse_tpdo("0x185").is_err());
        assert!(parse_tpdo("0x185=zz").is_err());
        assert!(parse_tpdo("0x185=0x64010111").is_err());
        assert!(parse_tpdo("0x800=0x64010110").is_err());
        assert!(parse_tpdo("0x185=0x64010120,0x64010220,0x64010308").is_err());
    }
}
