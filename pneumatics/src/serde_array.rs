//! Serde for `[f64; N]` of any `N` (serde's own impls stop at 32 and do not cover a const
//! generic): a sequence of exactly `N` numbers. Used by the keyframes of the controller's state.

use serde::de::Error as _;
use serde::{Deserialize, Deserializer, Serializer};

/// Serializes the array as a sequence.
pub fn serialize<S: Serializer, const N: usize>(
    values: &[f64; N],
    s: S,
) -> Result<S::Ok, S::Error> {
    s.collect_seq(values.iter())
}

/// Deserializes a sequence of exactly `N` numbers.
pub fn deserialize<'de, D: Deserializer<'de>, const N: usize>(d: D) -> Result<[f64; N], D::Error> {
    let values = Vec::<f64>::deserialize(d)?;
    let len = values.len();
    values
        .try_into()
        .map_err(|_| D::Error::invalid_length(len, &"the filter's channel count"))
}
