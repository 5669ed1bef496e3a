//! Fuzz target `can_text`: the text parsers a user (command line, config file) feeds io-drivers:
//! the can-utils frame syntax (`CanFrame: FromStr`, as `pneuma-can send/decode` read it) and bus
//! addresses (`BusAddress: FromStr`, the `--bus` argument and `[bus] address`).
//!
//! Input: text (seeds: frames as `candump -L`/`pneuma-can encode` print them, every address form).
//!
//! Checked, besides "never panics": whatever parses prints (`Display`) to a text that parses back
//! to the same value.
#![no_main]

use io_drivers::{BusAddress, CanFrame};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|input: &[u8]| {
    let Ok(text) = std::str::from_utf8(input) else {
        return;
    };
    if let Ok(frame) = text.parse::<CanFrame>() {
        let printed = frame.to_string();
        let reparsed: CanFrame = printed
            .parse()
            .unwrap_or_else(|e| panic!("{printed:?} (printed from {text:?}) does not parse: {e}"));
        assert_eq!(reparsed, frame, "{text:?} printed as {printed:?}");
    }
    if let Ok(address) = text.parse::<BusAddress>() {
        let printed = address.to_string();
        let reparsed: BusAddress = printed
            .parse()
            .unwrap_or_else(|e| panic!("{printed:?} (printed from {text:?}) does not parse: {e}"));
        assert_eq!(reparsed, address, "{text:?} printed as {printed:?}");
    }
});
