//! Dotted-key overrides of a simulation file (a sweep's `set` tables): each key is merged into
//! the TOML of the whole [`SimulationFile`] before it is parsed again, so any key of the
//! config works (also ones added after this module) and the config's own parser refuses an
//! unknown key or a bad value, which is reported naming the override's key.

use crate::config::SimulationFile;

/// One override: a dotted key (`controller.law`, `plant.friction.coulomb_n`) and its value.
pub type Override = (String, toml::Value);

/// The overrides of a `set` table: `{ "a.b" = 1 }` and `{ a.b = 1 }` (TOML's own dotted keys,
/// nested tables) alike, leaves in key order.
pub fn flatten(set: &toml::Table) -> Vec<Override> {
    fn walk(prefix: &str, table: &toml::Table, out: &mut Vec<Override>) {
        for (key, value) in table {
            let path = if prefix.is_empty() {
                key.clone()
            } else {
                format!("{prefix}.{key}")
            };
            match value {
                toml::Value::Table(inner) if !inner.is_empty() => walk(&path, inner, out),
                other => out.push((path, other.clone())),
            }
        }
    }
    let mut out = Vec::new();
    walk("", set, &mut out);
    out
}

/// Why overrides do not make a simulation file; `key` is the override at fault (or the
/// config's dotted key for a value out of range).
#[derive(Debug, Clone, PartialEq, thiserror::Error)]
#[error("\"{key}\": {reason}")]
pub struct OverrideError {
    /// The override's dotted key.
    pub key: String,
    /// What is wrong.
    pub reason: String,
}

/// The whole file as a TOML table (every key).
pub fn to_table(file: &SimulationFile) -> toml::Table {
    toml::from_str(&file.to_toml_string()).unwrap_or_default()
}

/// Whether the dotted `key` names an existing entry of `table`.
fn exists(table: &toml::Table, key: &str) -> bool {
    let mut current = table;
    let mut parts = key.split('.').peekable();
    while let Some(part) = parts.next() {
        match current.get(part) {
            Some(toml::Value::Table(inner)) if parts.peek().is_some() => current = inner,
            Some(_) => return parts.peek().is_none(),
            None => return false,
        }
    }
    false
}

/// Puts `value` at the dotted `key` of `table`, creating tables on the way.
fn insert(table: &mut toml::Table, key: &str, value: toml::Value) -> Result<(), OverrideError> {
    let bad = |reason: String| OverrideError {
        key: key.to_string(),
        reason,
    };
    let mut parts: Vec<&str> = key.split('.').collect();
    let leaf = parts
        .pop()
        .filter(|leaf| !leaf.is_empty())
        .ok_or_else(|| bad("empty key".into()))?;
    let mut current = table;
    for part in parts {
        if part.is_empty() {
            return Err(bad("empty part in the dotted key".into()));
        }
        current = current
            .entry(part.to_string())
            .or_insert_with(|| toml::Value::Table(toml::Table::new()))
            .as_table_mut()
            .ok_or_else(|| bad(format!("`{part}` is a value, not a table")))?;
    }
    current.insert(leaf.to_string(), value);
    Ok(())
}

fn parse(table: &toml::Table) -> Result<SimulationFile, String> {
    let text = toml::to_string(table).map_err(|e| e.to_string())?;
    SimulationFile::from_toml_str(&text).map_err(|e| e.to_string())
}

/// `base` (a whole file's table, [`to_table`]) with `overrides` applied, parsed and validated.
pub fn apply(base: &toml::Table, overrides: &[Override]) -> Result<SimulationFile, OverrideError> {
    let mut table = base.clone();
    for (key, value) in overrides {
        insert(&mut table, key, value.clone())?;
    }
    match parse(&table) {
        Ok(file) => Ok(file),
        Err(reason) => {
            // blame the first key the base does not have and that fails alone, else the value
            for (key, value) in overrides {
                if exists(base, key) {
                    continue;
                }
                let mut alone = base.clone();
                insert(&mut alone, key, value.clone())?;
                if let Err(reason) = parse(&alone) {
                    return Err(OverrideError {
                        key: key.clone(),
                        reason: format!("unknown key (not in the simulation config): {reason}"),
                    });
                }
            }
            let key = overrides
                .iter()
                .map(|(k, _)| k.as_str())
                .find(|k| reason.contains(&format!("`{k}`")))
                .or(overrides.first().map(|(k, _)| k.as_str()))
                .unwrap_or_default()
                .to_string();
            Err(OverrideError { key, reason })
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set(text: &str) -> Vec<Override> {
        flatten(&toml::from_str::<toml::Table>(text).unwrap())
    }

    #[test]
    fn quoted_and_bare_dotted_keys_are_the_same() {
        assert_eq!(
            set(r#""controller.law" = "proportional""#),
            set(r#"controller.law = "proportional""#)
        );
    }

    #[test]
    fn applies_and_names_bad_keys() {
        let base = to_table(&crate::sim::scenario("paper-vsc-under50").unwrap());
        let file = apply(&base, &set("controller.law = \"proportional\"")).unwrap();
        assert_eq!(
            file.daemon.controller.law,
            pneumatics::LawKind::Proportional
        );
        let e = apply(&base, &set("adaptation.nope = true")).unwrap_err();
        assert_eq!(e.key, "adaptation.nope");
        assert!(e.reason.contains("unknown key"), "{e}");
        let e = apply(&base, &set("controller.k_p_per_s = -1.0")).unwrap_err();
        assert_eq!(e.key, "controller.k_p_per_s");
        let e = apply(&base, &set("controller.law.x = 1")).unwrap_err();
        assert_eq!(e.key, "controller.law.x");
    }
}
