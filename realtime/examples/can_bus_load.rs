//! Prints the CAN bus load of pneuma's DAQ protocol (one control cycle: SYNC, TPDO1, TPDO2,
//! RPDO1, plus the DAQ's heartbeat) and the loop rates at which the bus saturates, for the
//! usual bitrates: `cargo run -p pneuma-rt --example can_bus_load`. The arithmetic is in
//! `pneuma_rt::bus_load` (and its tests); docs/performance.md quotes this output.

use pneuma_rt::bus_load::{
    background_bits_per_s, bits_of, bus_load, deadline_limited_period_s, saturation_period_s,
    FrameSpec, IdFormat, Stuffing, DAQ_CYCLE_FRAMES, DAQ_HEARTBEAT, DAQ_SAMPLE_FRAMES,
};

/// The daemon's default `bus.tpdo_deadline_fraction`.
const TPDO_DEADLINE_FRACTION: f64 = 0.4;

fn main() {
    println!(
        "Frames of one cycle (classical CAN, 11-bit identifiers; bits incl. 3-bit intermission):"
    );
    println!(
        "  {:<10} {:>5} {:>8} {:>11} {:>10}",
        "frame", "bytes", "nominal", "stuff bits", "worst case"
    );
    let heartbeat = DAQ_HEARTBEAT.frame;
    for frame in DAQ_CYCLE_FRAMES.iter().chain(std::iter::once(&heartbeat)) {
        print_frame(frame);
    }
    let worst = bits_of(&DAQ_CYCLE_FRAMES, Stuffing::WorstCase);
    let nominal = bits_of(&DAQ_CYCLE_FRAMES, Stuffing::None);
    println!(
        "  one cycle: {nominal} bits nominal, {worst} bits worst case; heartbeat {:.0} bit/s (1 byte / {} ms)",
        background_bits_per_s(&[DAQ_HEARTBEAT], Stuffing::WorstCase),
        DAQ_HEARTBEAT.period_s * 1e3
    );
    println!();
    println!("Bus load (worst-case stuffing; nominal in brackets), % of the bit time:");
    let periods_us = [2000.0, 1000.0, 500.0, 250.0];
    print!("  {:>11}", "bitrate");
    for period in periods_us {
        print!(" {:>16}", format!("T = {period} us"));
    }
    println!();
    for bitrate in [125e3, 250e3, 500e3, 1e6] {
        print!("  {:>11}", format!("{} kbit/s", bitrate / 1e3));
        for period in periods_us {
            let load = |stuffing| {
                100.0
                    * bus_load(
                        bitrate,
                        period * 1e-6,
                        &DAQ_CYCLE_FRAMES,
                        &[DAQ_HEARTBEAT],
                        stuffing,
                    )
            };
            print!(
                " {:>16}",
                format!(
                    "{:.1} ({:.1})",
                    load(Stuffing::WorstCase),
                    load(Stuffing::None)
                )
            );
        }
        println!();
    }
    println!();
    println!(
        "Limits (worst case): saturation = 100 % load; deadline = SYNC + TPDO1 + TPDO2 ({} bits) within {} T:",
        bits_of(&DAQ_SAMPLE_FRAMES, Stuffing::WorstCase),
        TPDO_DEADLINE_FRACTION
    );
    for bitrate in [125e3, 250e3, 500e3, 1e6] {
        let saturation = saturation_period_s(
            bitrate,
            &DAQ_CYCLE_FRAMES,
            &[DAQ_HEARTBEAT],
            Stuffing::WorstCase,
        );
        let deadline = deadline_limited_period_s(
            bitrate,
            &DAQ_SAMPLE_FRAMES,
            TPDO_DEADLINE_FRACTION,
            Stuffing::WorstCase,
        );
        println!(
            "  {:>11}: saturates at T = {:7.1} us ({:6.0} Hz); deadline needs T >= {:7.1} us ({:6.0} Hz)",
            format!("{} kbit/s", bitrate / 1e3),
            saturation * 1e6,
            1.0 / saturation,
            deadline * 1e6,
            1.0 / deadline
        );
    }
}

fn print_frame(frame: &FrameSpec) {
    let nominal = frame.bits(Stuffing::None);
    let worst = frame.bits(Stuffing::WorstCase);
    let format = match frame.format {
        IdFormat::Standard => "",
        IdFormat::Extended => " (29-bit id)",
    };
    println!(
        "  {:<10} {:>5} {:>8} {:>11} {:>10}{format}",
        frame.name,
        frame.data_bytes,
        nominal,
        worst - nominal,
        worst
    );
}
