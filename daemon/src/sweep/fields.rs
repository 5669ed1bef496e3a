//! Reading the values of a sweep file's TOML, each error naming its field
//! (`grid.mass_kg[1]: must be > 0, got -3`).

use super::spec::{bad, SpecError};

/// Whether `name` is 1-64 of `[A-Za-z0-9_-]` (variant and grid names: used in file names).
pub fn name_ok(name: &str) -> bool {
    !name.is_empty()
        && name.len() <= 64
        && name
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || c == '-' || c == '_')
}

/// An integer or a float.
pub fn number(value: &toml::Value) -> Option<f64> {
    match value {
        toml::Value::Integer(i) => Some(*i as f64),
        toml::Value::Float(f) => Some(*f),
        _ => None,
    }
}

/// A finite number > 0.
pub fn positive(field: &str, value: &toml::Value) -> Result<f64, SpecError> {
    let v = number(value).ok_or_else(|| bad(field, format!("must be a number, got {value}")))?;
    if !(v.is_finite() && v > 0.0) {
        return Err(bad(field, format!("must be > 0, got {v}")));
    }
    Ok(v)
}

/// A table.
pub fn table<'a>(field: &str, value: &'a toml::Value) -> Result<&'a toml::Table, SpecError> {
    value
        .as_table()
        .ok_or_else(|| bad(field, format!("must be a table, got {value}")))
}

/// Refuses a key of `t` not in `known`, naming it under `field`.
pub fn check_keys(field: &str, t: &toml::Table, known: &[&str]) -> Result<(), SpecError> {
    match t.keys().find(|k| !known.contains(&k.as_str())) {
        Some(key) => {
            let at = if field.is_empty() {
                key.clone()
            } else {
                format!("{field}.{key}")
            };
            Err(bad(
                at,
                format!("unknown key (known: {})", known.join(", ")),
            ))
        }
        None => Ok(()),
    }
}

/// A list of names, each one of `known` (their indices, repeats dropped); `None`: all.
pub fn name_list(
    field: &str,
    value: Option<&toml::Value>,
    known: &[&str],
    what: &str,
) -> Result<Vec<usize>, SpecError> {
    let names = match value {
        None => return Ok((0..known.len()).collect()),
        Some(toml::Value::Array(names)) if !names.is_empty() => names,
        Some(other) => {
            return Err(bad(
                field,
                format!("must be a non-empty list of {what} names, got {other}"),
            ))
        }
    };
    let mut out = Vec::new();
    for (j, name) in names.iter().enumerate() {
        let i = known
            .iter()
            .position(|k| Some(*k) == name.as_str())
            .ok_or_else(|| {
                bad(
                    format!("{field}[{j}]"),
                    format!("no {what} named {name} (known: {})", known.join(", ")),
                )
            })?;
        if !out.contains(&i) {
            out.push(i);
        }
    }
    Ok(out)
}
