//! The SYNC counter sequence (1..=240, wrapping to 1) that SYNC carries and every E2E-protected
//! frame echoes.

/// Smallest SYNC counter value.
pub const COUNTER_MIN: u8 = 1;
/// Largest SYNC counter value; the next one is [`COUNTER_MIN`] again.
pub const COUNTER_MAX: u8 = 240;

/// The next SYNC counter after `counter` (1..=240, wrapping to 1).
pub fn next_counter(counter: u8) -> u8 {
    if (COUNTER_MIN..COUNTER_MAX).contains(&counter) {
        counter + 1
    } else {
        COUNTER_MIN
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn counter_wraps_from_240_to_1() {
        assert_eq!(next_counter(1), 2);
        assert_eq!(next_counter(239), 240);
        assert_eq!(next_counter(240), 1);
        assert_eq!(next_counter(0), 1);
        assert_eq!(next_counter(255), 1);
    }
}
