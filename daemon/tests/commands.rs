//! Property test of the loop's command application (daemon/src/command_harness.rs): random
//! command sequences with random waits between them, in simulated cycles, never break the
//! invariants (reference in the window and within the speed and acceleration limits, gains in
//! their ranges, following-error supervision never suspended past the grace after an arm).
//! The fuzz target `fuzz/fuzz_targets/loop_commands.rs` runs the same harness unbounded.

use pneuma_daemon::command_harness::{run, STEP_BYTES};
use proptest::prelude::*;

proptest! {
    #![proptest_config(ProptestConfig { cases: 64, ..ProptestConfig::default() })]

    #[test]
    fn command_sequences_keep_the_invariants(
        steps in proptest::collection::vec(proptest::array::uniform8(any::<u8>()), 1..24)
    ) {
        let bytes: Vec<u8> = steps.concat();
        prop_assert_eq!(bytes.len() % STEP_BYTES, 0);
        if let Err(broken) = run(&bytes) {
            prop_assert!(false, "{:?}", broken);
        }
    }
}

/// The scenario of the regression the harness guards: sine commands faster than the grace,
/// the sensor stuck at the sine's centre.
#[test]
fn repeated_sines_with_a_stuck_sensor_keep_supervision() {
    // wait 400 cycles, sine (kind 4) 0.3 m at 2 rad/s around 0.5 m, sensor stuck at 0.5 m
    let sine = [144u8, 1, 4, 128, 9, 128, 0, 0x80 | 64];
    let bytes: Vec<u8> = std::iter::repeat_n(sine, 10).flatten().collect();
    assert_eq!(run(&bytes), Ok(()));
}
