//! CAN bus load of one control cycle, and the loop rate at which the bus saturates: the
//! physical limit of the DAQ protocol, from bit counts alone (classical CAN 2.0A data frames,
//! 11-bit identifiers). Pure arithmetic; no I/O.
//!
//! Bits of a data frame with `n` data bytes (ISO 11898-1), counted on the wire:
//!
//! | field | bits | stuffed? |
//! |---|---|---|
//! | SOF, identifier 11, RTR, IDE, r0, DLC 4 | 19 | yes |
//! | data | 8 n | yes |
//! | CRC sequence | 15 | yes |
//! | CRC delimiter, ACK slot, ACK delimiter, EOF 7 | 10 | no |
//! | intermission (interframe space) | 3 | no |
//!
//! so `47 + 8n` bits without stuffing. A stuff bit follows every 5 equal bits in the stuffed
//! region (`g + 8n` bits, `g = 34`); in the worst case the first stuff bit comes after 5 bits
//! and each further one after 4 (a stuff bit starts the next run), which gives at most
//! `floor((g + 8n - 1) / 4)` stuff bits (Davis, Burns, Bril, Lukkien, "Controller Area
//! Network (CAN) schedulability analysis: refuted, revisited and revised", Real-Time Systems
//! 35, 2007, eq. 1). An 8-byte frame is 111 bits nominal and 135 bits worst case.

/// Identifier length of the frames on the bus. pneuma's DAQ protocol uses standard frames.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum IdFormat {
    /// CAN 2.0A, 11-bit identifier (`g = 34` stuffed header + CRC bits).
    Standard,
    /// CAN 2.0B, 29-bit identifier (`g = 54`).
    Extended,
}

impl IdFormat {
    /// Header and CRC bits that bit stuffing applies to, without the data: `g`.
    pub const fn stuffed_overhead_bits(self) -> u32 {
        match self {
            IdFormat::Standard => 34,
            IdFormat::Extended => 54,
        }
    }
}

/// Bits after the CRC sequence that are never stuffed: CRC delimiter, ACK slot and delimiter,
/// end of frame (7), and the 3-bit intermission before the next frame.
pub const UNSTUFFED_TRAILER_BITS: u32 = 1 + 1 + 1 + 7 + 3;

/// Bits of one data frame of `data_bytes` (0..=8, clamped) on the wire, intermission included,
/// without stuff bits.
pub const fn frame_bits_nominal(format: IdFormat, data_bytes: u8) -> u32 {
    let n = if data_bytes > 8 { 8 } else { data_bytes } as u32;
    format.stuffed_overhead_bits() + 8 * n + UNSTUFFED_TRAILER_BITS
}

/// The most stuff bits a frame of `data_bytes` (0..=8, clamped) can carry:
/// `floor((g + 8n - 1) / 4)`.
pub const fn worst_case_stuff_bits(format: IdFormat, data_bytes: u8) -> u32 {
    let n = if data_bytes > 8 { 8 } else { data_bytes } as u32;
    (format.stuffed_overhead_bits() + 8 * n - 1) / 4
}

/// Bits of one data frame of `data_bytes` (0..=8, clamped) in the worst case of bit stuffing,
/// intermission included.
pub const fn frame_bits_worst_case(format: IdFormat, data_bytes: u8) -> u32 {
    frame_bits_nominal(format, data_bytes) + worst_case_stuff_bits(format, data_bytes)
}

/// Whether a bit count assumes no stuff bits or the worst case.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Stuffing {
    /// No stuff bits (a lower bound; real frames carry a few).
    None,
    /// Every frame with the most stuff bits it can carry (the bound to design for).
    WorstCase,
}

/// One frame of a schedule: its name (for tables), data length and identifier format.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub struct FrameSpec {
    /// Name, e.g. `"TPDO1"`.
    pub name: &'static str,
    /// Data bytes (DLC), 0..=8.
    pub data_bytes: u8,
    /// Identifier format.
    pub format: IdFormat,
}

impl FrameSpec {
    /// Bits of this frame on the wire, intermission included.
    pub const fn bits(&self, stuffing: Stuffing) -> u32 {
        match stuffing {
            Stuffing::None => frame_bits_nominal(self.format, self.data_bytes),
            Stuffing::WorstCase => frame_bits_worst_case(self.format, self.data_bytes),
        }
    }
}

/// A frame sent on its own period, independent of the control cycle (e.g. the heartbeat).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct PeriodicFrame {
    /// The frame.
    pub frame: FrameSpec,
    /// Its period, s.
    pub period_s: f64,
}

const fn standard(name: &'static str, data_bytes: u8) -> FrameSpec {
    FrameSpec {
        name,
        data_bytes,
        format: IdFormat::Standard,
    }
}

/// The frames of one control cycle of pneuma's DAQ protocol, with the lengths of
/// `io-drivers/pneuma-daq.dbc` (its source of truth): SYNC (1 byte), TPDO1 (8), TPDO2 (8),
/// RPDO1 (6).
pub const DAQ_CYCLE_FRAMES: [FrameSpec; 4] = [
    standard("SYNC", 1),
    standard("TPDO1", 8),
    standard("TPDO2", 8),
    standard("RPDO1", 6),
];

/// The frames that must be on the bus before the daemon's in-cycle TPDO deadline: SYNC and the
/// DAQ's two answers.
pub const DAQ_SAMPLE_FRAMES: [FrameSpec; 3] = [
    DAQ_CYCLE_FRAMES[0],
    DAQ_CYCLE_FRAMES[1],
    DAQ_CYCLE_FRAMES[2],
];

/// The DAQ's heartbeat (1 byte every 100 ms).
pub const DAQ_HEARTBEAT: PeriodicFrame = PeriodicFrame {
    frame: standard("HEARTBEAT", 1),
    period_s: 0.1,
};

/// Bits of a list of frames.
pub fn bits_of(frames: &[FrameSpec], stuffing: Stuffing) -> u32 {
    frames.iter().map(|frame| frame.bits(stuffing)).sum()
}

/// Bits per second of the periodic frames.
pub fn background_bits_per_s(background: &[PeriodicFrame], stuffing: Stuffing) -> f64 {
    background
        .iter()
        .map(|p| f64::from(p.frame.bits(stuffing)) / p.period_s)
        .sum()
}

/// The bus load (fraction of the bit time in use, 1.0 = saturated) of `cycle_frames` sent once
/// every `period_s` plus `background`, at `bitrate_bps`.
pub fn bus_load(
    bitrate_bps: f64,
    period_s: f64,
    cycle_frames: &[FrameSpec],
    background: &[PeriodicFrame],
    stuffing: Stuffing,
) -> f64 {
    let bits_per_s = f64::from(bits_of(cycle_frames, stuffing)) / period_s
        + background_bits_per_s(background, stuffing);
    bits_per_s / bitrate_bps
}

/// The shortest period at which `cycle_frames` every period plus `background` fit on the bus
/// (load exactly 1): `cycle_bits / (bitrate - background_bits_per_s)`, s. Infinite when the
/// background alone fills the bus.
pub fn saturation_period_s(
    bitrate_bps: f64,
    cycle_frames: &[FrameSpec],
    background: &[PeriodicFrame],
    stuffing: Stuffing,
) -> f64 {
    let spare_bits_per_s = bitrate_bps - background_bits_per_s(background, stuffing);
    if spare_bits_per_s <= 0.0 {
        return f64::INFINITY;
    }
    f64::from(bits_of(cycle_frames, stuffing)) / spare_bits_per_s
}

/// The shortest period whose in-cycle deadline (`deadline_fraction` of the period, the
/// daemon's `tpdo_deadline_fraction`) leaves room for `sample_frames` back to back on the bus
/// (the DAQ answering in zero time): `sample_bits / bitrate / deadline_fraction`, s.
pub fn deadline_limited_period_s(
    bitrate_bps: f64,
    sample_frames: &[FrameSpec],
    deadline_fraction: f64,
    stuffing: Stuffing,
) -> f64 {
    f64::from(bits_of(sample_frames, stuffing)) / bitrate_bps / deadline_fraction
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Stuff bits counted the long way, bit by bit, for the worst case: every source bit of the
    /// stuffed region equal to the one before it. After 5 equal bits comes a stuff bit of the
    /// other level (also after the last CRC bit), and since the following source bit equals
    /// that stuff bit, the stuff bit is the first of the next run.
    fn stuff_bits_by_walking(stuffed_bits: u32) -> u32 {
        let mut run = 0u32;
        let mut stuff_bits = 0u32;
        for _ in 0..stuffed_bits {
            run += 1;
            if run == 5 {
                stuff_bits += 1;
                run = 1;
            }
        }
        stuff_bits
    }

    #[test]
    fn classical_frame_bit_counts() {
        // well-known figures: 0 bytes 47 / 55, 8 bytes 111 / 135 (standard frames)
        assert_eq!(frame_bits_nominal(IdFormat::Standard, 0), 47);
        assert_eq!(frame_bits_worst_case(IdFormat::Standard, 0), 55);
        assert_eq!(frame_bits_nominal(IdFormat::Standard, 8), 111);
        assert_eq!(frame_bits_worst_case(IdFormat::Standard, 8), 135);
        // the 55 + 10 n rule of thumb holds exactly at 0 and 8 bytes for standard frames
        for n in 0..=8u8 {
            let worst = frame_bits_worst_case(IdFormat::Standard, n);
            assert!(worst <= 55 + 10 * u32::from(n), "{n} bytes: {worst}");
        }
        assert_eq!(frame_bits_worst_case(IdFormat::Extended, 8), 160);
        // lengths beyond 8 are clamped (classical CAN)
        assert_eq!(frame_bits_worst_case(IdFormat::Standard, 15), 135);
    }

    #[test]
    fn worst_case_stuffing_matches_a_walk_over_equal_bits() {
        for format in [IdFormat::Standard, IdFormat::Extended] {
            for n in 0..=8u8 {
                let stuffed = format.stuffed_overhead_bits() + 8 * u32::from(n);
                assert_eq!(
                    worst_case_stuff_bits(format, n),
                    stuff_bits_by_walking(stuffed),
                    "{format:?} {n} bytes"
                );
            }
        }
    }

    #[test]
    fn daq_cycle_at_1_mbit_per_s() {
        // 65 + 135 + 135 + 115 bits worst case; 55 + 111 + 111 + 95 nominal
        assert_eq!(bits_of(&DAQ_CYCLE_FRAMES, Stuffing::WorstCase), 450);
        assert_eq!(bits_of(&DAQ_CYCLE_FRAMES, Stuffing::None), 372);
        let load = bus_load(
            1e6,
            1e-3,
            &DAQ_CYCLE_FRAMES,
            &[DAQ_HEARTBEAT],
            Stuffing::WorstCase,
        );
        // 450 bits/ms + 65 bits/100 ms = 450.65 kbit/s
        assert!((load - 0.45065).abs() < 1e-12, "{load}");
        let saturation = saturation_period_s(
            1e6,
            &DAQ_CYCLE_FRAMES,
            &[DAQ_HEARTBEAT],
            Stuffing::WorstCase,
        );
        assert!((saturation - 450.0 / (1e6 - 650.0)).abs() < 1e-15);
        // at the saturation period the load is 1
        let at_saturation = bus_load(
            1e6,
            saturation,
            &DAQ_CYCLE_FRAMES,
            &[DAQ_HEARTBEAT],
            Stuffing::WorstCase,
        );
        assert!((at_saturation - 1.0).abs() < 1e-12);
        // SYNC + TPDO1 + TPDO2 = 335 bits within 0.4 T: T >= 837.5 us
        let deadline_period =
            deadline_limited_period_s(1e6, &DAQ_SAMPLE_FRAMES, 0.4, Stuffing::WorstCase);
        assert!(
            (deadline_period - 837.5e-6).abs() < 1e-12,
            "{deadline_period}"
        );
    }

    #[test]
    fn load_scales_with_rate_and_inversely_with_bitrate() {
        let at = |bitrate, period| {
            bus_load(bitrate, period, &DAQ_CYCLE_FRAMES, &[], Stuffing::WorstCase)
        };
        assert!((at(1e6, 0.5e-3) - 2.0 * at(1e6, 1e-3)).abs() < 1e-12);
        assert!((at(500e3, 1e-3) - 2.0 * at(1e6, 1e-3)).abs() < 1e-12);
        assert!(at(1e6, 1e-3) < 1.0 && at(250e3, 1e-3) > 1.0);
    }

    #[test]
    fn a_bus_full_of_background_never_fits_a_cycle() {
        let flood = PeriodicFrame {
            frame: standard("FLOOD", 8),
            period_s: 100e-6, // 135 bits per 100 us > 1 Mbit/s
        };
        assert!(
            saturation_period_s(1e6, &DAQ_CYCLE_FRAMES, &[flood], Stuffing::WorstCase)
                .is_infinite()
        );
    }
}
