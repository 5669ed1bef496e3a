//! Fuzz target `loop_commands`: random command sequences with random waits between them fed
//! into the control loop's command application (`ControlLoop::apply_command`) in simulated
//! cycles, through pneuma-daemon's `command_harness` (the property test daemon/tests/commands.rs
//! runs the same harness in `cargo test`).
//!
//! Input: steps of 8 bytes: u16 wait in cycles (mod 1500), command kind, four argument bytes
//! (values reach past every limit), and the position sensor's mode (following the reference,
//! or stuck somewhere in the window).
//!
//! Checked every cycle, besides "never panics":
//! - while Running, the reference is inside the window and within `limits.max_speed_mps` and
//!   `limits.max_acceleration_mps2`;
//! - the controller's gains are inside their ranges (`limits.gains`), through every ramp;
//! - following-error supervision's origin is the last arm, and a Running cycle past the grace
//!   with |y - y_d| above `limits.max_following_error_m` latches `following_error`.
#![no_main]

use libfuzzer_sys::fuzz_target;
use pneuma_daemon::command_harness::{run, STEP_BYTES};

/// Steps per input at most (each up to 1500 cycles): keeps one execution short.
const MAX_STEPS: usize = 64;

fuzz_target!(|input: &[u8]| {
    let input = &input[..input.len().min(MAX_STEPS * STEP_BYTES)];
    if let Err(broken) = run(input) {
        panic!("invariant broken: {broken:?}");
    }
});
