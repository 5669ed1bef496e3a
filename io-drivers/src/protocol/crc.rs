//! The E2E CRC: CRC-8/SAE-J1850 (poly 0x1D, init 0xFF, xorout 0xFF, as AUTOSAR E2E profile 1)
//! over the COB-ID as two bytes little endian, then the payload bytes before the CRC, so a frame
//! on the wrong identifier fails its CRC. What it catches: every error burst of up to 8 bits
//! (e.g. any change within one byte); a corruption spread over more bytes passes it with
//! probability 1/256 (then the counter, the value's plausibility in the loop and, on a real bus,
//! CAN's own CRC-15 remain: E2E guards the path above the controller, not the wire).

/// CRC-8/SAE-J1850: poly 0x1D, init 0xFF, xorout 0xFF, not reflected (check value of
/// "123456789" is 0x4B).
pub fn crc8_sae_j1850(bytes: &[u8]) -> u8 {
    crc8_update(0xFF, bytes) ^ 0xFF
}

fn crc8_update(mut crc: u8, bytes: &[u8]) -> u8 {
    for byte in bytes {
        crc ^= byte;
        for _ in 0..8 {
            crc = if crc & 0x80 != 0 {
                (crc << 1) ^ 0x1D
            } else {
                crc << 1
            };
        }
    }
    crc
}

/// The E2E CRC of a frame: over the COB-ID (2 bytes, little endian) then `payload_before_crc`.
pub fn e2e_crc(cob_id: u32, payload_before_crc: &[u8]) -> u8 {
    let id_bytes = (cob_id as u16).to_le_bytes();
    crc8_update(crc8_update(0xFF, &id_bytes), payload_before_crc) ^ 0xFF
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn crc8_sae_j1850_check_value() {
        assert_eq!(crc8_sae_j1850(b"123456789"), 0x4B);
        assert_eq!(
            e2e_crc(0x190, &[1, 2, 3]),
            crc8_sae_j1850(&[0x90, 0x01, 1, 2, 3])
        );
    }

    /// The claim of the module doc: any change confined to one byte of an RPDO1 payload (all
    /// 5 bytes before the CRC, all 255 other values) fails the CRC; two-byte changes do not
    /// always (about 1 in 256 passes).
    #[test]
    fn crc8_detects_every_single_byte_change_but_not_every_two_byte_change() {
        let payload = [0x32, 0x10, 0x01, 0x00, 0x2A];
        let crc = e2e_crc(0x210, &payload);
        for position in 0..payload.len() {
            for value in 0..=255u8 {
                let mut changed = payload;
                if changed[position] == value {
                    continue;
                }
                changed[position] = value;
                assert_ne!(
                    e2e_crc(0x210, &changed),
                    crc,
                    "byte {position} = {value:#04x}"
                );
            }
        }
        let mut passing = 0u32;
        for high in 0..=255u8 {
            for low in 0..=255u8 {
                let mut changed = payload;
                changed[0] = low;
                changed[1] = high;
                if changed != payload && e2e_crc(0x210, &changed) == crc {
                    passing += 1;
                }
            }
        }
        // 65535 two-byte changes, each CRC value equally often: 255 of them collide
        assert_eq!(passing, 255);
    }
}
