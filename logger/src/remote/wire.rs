//! The axis on zenoh, version 1 (docs/remote.md): key expressions, message envelopes and their
//! JSON schemas. The bridge publishes and answers these (`pneuma_bridge::remote`); remote
//! tools (`pneuma-logger record --remote`) and any zenoh client (PyPI `eclipse-zenoh`) read
//! them. JSON on purpose: language-neutral, self-describing, and the same messages as the MCAP
//! log's channels, so one schema serves the log, the Foxglove view and the network.
//!
//! Keys, under `pneuma/<site>/<axis>` ([`Keys`]):
//! - `state`, `diagnostics`, `events` (publications): the MCAP log's message of that channel
//!   with one more field, `seq`, the bridge's count of messages it published on that key since
//!   it started (1, 2, 3, ...: a receiver counts a gap where `seq` jumps, and a bridge restart
//!   where it goes back);
//! - `status` (query): [`Status`], what the bridge last saw of the daemon;
//! - `config` (query): [`EffectiveConfig`], the settings the daemon reports in effect;
//! - `schema/<name>` (query, `name` one of [`SCHEMA_NAMES`]): the JSON Schema of a message;
//! - `command/<kind>` (query, off unless `[zenoh.commands]` allows it): a command, JSON of
//!   `shm_schema::Command`, answered with the daemon's reply (`pneuma_bridge::remote::commands`).
//!
//! Each publication and reply carries the zenoh encoding `application/json` with the schema's
//! name ([`encoding_schema`]).

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use shm_schema::{Diagnostics, StateSample};

use crate::schemas;

/// The version of this layout: part of every schema name; a change that breaks readers bumps it.
pub const WIRE_VERSION: u32 = 1;

/// The site of an axis when the config names none.
pub const DEFAULT_SITE: &str = "site0";

/// The names `schema/<name>` answers.
pub const SCHEMA_NAMES: [&str; 5] = ["state", "diagnostics", "events", "status", "config"];

/// A site or axis name that cannot be a key-expression chunk.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("{what} must be 1-64 of [A-Za-z0-9_-], got {value:?}")]
pub struct BadName {
    /// "site" or "axis".
    pub what: &'static str,
    /// The name given.
    pub value: String,
}

fn check_chunk(what: &'static str, value: &str) -> Result<(), BadName> {
    let ok = (1..=64).contains(&value.len())
        && value
            .bytes()
            .all(|b| b.is_ascii_alphanumeric() || b == b'_' || b == b'-');
    if ok {
        Ok(())
    } else {
        Err(BadName {
            what,
            value: value.to_owned(),
        })
    }
}

/// The key expressions of one axis: `pneuma/<site>/<axis>/...`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Keys {
    prefix: String,
}

impl Keys {
    /// The keys of `axis` at `site` (each 1-64 of [A-Za-z0-9_-]: no `/`, `*`, `$`, `?`, `#`).
    pub fn new(site: &str, axis: &str) -> Result<Self, BadName> {
        check_chunk("site", site)?;
        check_chunk("axis", axis)?;
        Ok(Self {
            prefix: format!("pneuma/{site}/{axis}"),
        })
    }

    /// `pneuma/<site>/<axis>`.
    pub fn prefix(&self) -> &str {
        &self.prefix
    }

    /// The decimated state samples.
    pub fn state(&self) -> String {
        format!("{}/state", self.prefix)
    }

    /// The diagnostics records.
    pub fn diagnostics(&self) -> String {
        format!("{}/diagnostics", self.prefix)
    }

    /// The events.
    pub fn events(&self) -> String {
        format!("{}/events", self.prefix)
    }

    /// The status query.
    pub fn status(&self) -> String {
        format!("{}/status", self.prefix)
    }

    /// The config query.
    pub fn config(&self) -> String {
        format!("{}/config", self.prefix)
    }

    /// The schema query of `name` (one of [`SCHEMA_NAMES`]).
    pub fn schema(&self, name: &str) -> String {
        format!("{}/schema/{name}", self.prefix)
    }

    /// The command queries: `pneuma/<site>/<axis>/command/*` (docs/remote.md#commands).
    pub fn commands(&self) -> String {
        format!("{}/command/*", self.prefix)
    }

    /// The command query of `kind` (a command kind's name: `arm`, `set_gain`, ...).
    pub fn command(&self, kind: &str) -> String {
        format!("{}/command/{kind}", self.prefix)
    }

    /// All schema queries: `pneuma/<site>/<axis>/schema/*`.
    pub fn schemas(&self) -> String {
        format!("{}/schema/*", self.prefix)
    }
}

/// The schema name carried in the zenoh encoding of a message of `name`
/// (`application/json;pneuma.state.v1`).
pub fn encoding_schema(name: &str) -> String {
    format!("pneuma.{name}.v{WIRE_VERSION}")
}

/// A publication: the message and the bridge's sequence number on its key.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Envelope<T> {
    /// 1 for the first message on the key after the bridge started, then +1 each.
    pub seq: u64,
    /// The MCAP log's message of the channel, its fields at the top level.
    #[serde(flatten)]
    pub message: T,
}

/// Messages published on each key since the bridge started.
#[derive(Debug, Clone, Copy, Default, PartialEq, Eq, Serialize, Deserialize)]
pub struct Published {
    /// On `state`.
    pub state: u64,
    /// On `diagnostics`.
    pub diagnostics: u64,
    /// On `events`.
    pub events: u64,
}

/// The answer to `status`.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Status {
    /// [`WIRE_VERSION`].
    pub wire_version: u32,
    /// The site.
    pub site: String,
    /// The axis.
    pub axis: String,
    /// Whether the bridge is attached to a running daemon.
    pub daemon_connected: bool,
    /// State samples the bridge received from shared memory.
    pub state_received: u64,
    /// Messages published on each key.
    pub published: Published,
    /// State messages the bridge decimation passes per second at most.
    pub state_rate_hz: f64,
    /// The latest state sample received (null before the first).
    pub state: Option<StateSample>,
}

/// The answer to `config`: the settings the daemon reports in effect (its diagnostics record;
/// the daemon's TOML itself does not leave the machine).
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct EffectiveConfig {
    /// [`WIRE_VERSION`].
    pub wire_version: u32,
    /// The loop period [ns].
    pub period_ns: u64,
    /// Whether the loop runs with real-time scheduling.
    pub realtime: bool,
    /// Whether the flow adaptation is on.
    pub adaptation_on: bool,
    /// Proportional pressure gain K_p [1/s].
    pub kp: f64,
    /// Mechanical gain K_D [N s/m].
    pub kd: f64,
    /// Sliding-surface slope lambda [1/s].
    pub lambda: f64,
    /// Variable-structure gain k [Pa/s].
    pub k: f64,
    /// Variable-structure boundary layer Phi [Pa].
    pub phi: f64,
    /// Estimated flow maxima Q_hat [kg/s].
    pub q_hat: [f64; 4],
}

impl EffectiveConfig {
    /// From the daemon's diagnostics record (gains in `GainKey` code order kp, kd, lambda, k,
    /// phi).
    pub fn from_diagnostics(d: &Diagnostics) -> Self {
        let [kp, kd, lambda, k, phi] = d.gains;
        Self {
            wire_version: WIRE_VERSION,
            period_ns: d.period_ns,
            realtime: d.realtime != 0,
            adaptation_on: d.adaptation_on != 0,
            kp,
            kd,
            lambda,
            k,
            phi,
            q_hat: d.q_hat,
        }
    }
}

/// `schema` with the envelope's `seq` added (the MCAP schema's properties stay as they are).
fn with_seq(mut schema: Value, name: &str) -> Value {
    if let Some(object) = schema.as_object_mut() {
        object.insert("title".to_owned(), json!(encoding_schema(name)));
        if let Some(properties) = object.get_mut("properties").and_then(Value::as_object_mut) {
            properties.insert(
                "seq".to_owned(),
                json!({"type": "integer", "minimum": 1, "description": "the bridge's sequence number on this key: +1 per message, back to 1 when the bridge restarts"}),
            );
        }
        match object.get_mut("required").and_then(Value::as_array_mut) {
            Some(required) => required.push(json!("seq")),
            None => {
                object.insert("required".to_owned(), json!(["seq"]));
            }
        }
    }
    schema
}

/// The JSON Schema of the message `name` (one of [`SCHEMA_NAMES`]), or `None`.
pub fn schema(name: &str) -> Option<Value> {
    Some(match name {
        "state" => with_seq(schemas::state_schema(), name),
        "diagnostics" => with_seq(schemas::diagnostics_schema(), name),
        "events" => with_seq(schemas::events_schema(), name),
        "status" => json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": encoding_schema(name),
            "type": "object",
            "required": ["wire_version", "site", "axis", "daemon_connected", "state_received", "published", "state_rate_hz", "state"],
            "properties": {
                "wire_version": {"const": WIRE_VERSION},
                "site": {"type": "string"},
                "axis": {"type": "string"},
                "daemon_connected": {"type": "boolean"},
                "state_received": {"type": "integer", "minimum": 0},
                "published": {"type": "object", "required": ["state", "diagnostics", "events"],
                    "properties": {"state": {"type": "integer"}, "diagnostics": {"type": "integer"}, "events": {"type": "integer"}}},
                "state_rate_hz": {"type": "number"},
                "state": {"anyOf": [{"type": "null"}, schemas::state_schema()]}
            }
        }),
        "config" => json!({
            "$schema": "https://json-schema.org/draft/2020-12/schema",
            "title": encoding_schema(name),
            "type": "object",
            "required": ["wire_version", "period_ns", "realtime", "adaptation_on", "kp", "kd", "lambda", "k", "phi", "q_hat"],
            "properties": {
                "wire_version": {"const": WIRE_VERSION},
                "period_ns": {"type": "integer", "description": "loop period [ns]"},
                "realtime": {"type": "boolean"},
                "adaptation_on": {"type": "boolean"},
                "kp": {"type": "number", "description": "K_p [1/s]"},
                "kd": {"type": "number", "description": "K_D [N s/m]"},
                "lambda": {"type": "number", "description": "lambda [1/s]"},
                "k": {"type": "number", "description": "variable-structure gain k [Pa/s]"},
                "phi": {"type": "number", "description": "boundary layer Phi [Pa]"},
                "q_hat": {"type": "array", "items": {"type": "number"}, "minItems": 4, "maxItems": 4}
            }
        }),
        _ => return None,
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn keys_are_under_pneuma_site_axis() {
        let keys = Keys::new("lab-2", "axis0").unwrap();
        assert_eq!(keys.state(), "pneuma/lab-2/axis0/state");
        assert_eq!(keys.status(), "pneuma/lab-2/axis0/status");
        assert_eq!(keys.schema("state"), "pneuma/lab-2/axis0/schema/state");
        assert_eq!(Keys::new("a/b", "x").unwrap_err().what, "site");
        assert_eq!(Keys::new("lab", "**").unwrap_err().what, "axis");
        assert!(Keys::new("", "x").is_err());
    }

    #[test]
    fn a_state_envelope_is_the_log_message_plus_seq() {
        let sample = StateSample::default();
        let text = serde_json::to_string(&Envelope {
            seq: 7,
            message: sample,
        })
        .unwrap();
        let value: Value = serde_json::from_str(&text).unwrap();
        assert_eq!(value["seq"], 7);
        assert_eq!(value["cycle"], 0);
        let back: Envelope<StateSample> = serde_json::from_str(&text).unwrap();
        assert_eq!(back.seq, 7);
        assert_eq!(back.message, sample);
        // the schema lists every field the envelope has
        let schema = schema("state").unwrap();
        for key in value.as_object().unwrap().keys() {
            assert!(
                schema["properties"].get(key).is_some(),
                "{key} not in the schema"
            );
        }
        assert!(schema["required"]
            .as_array()
            .unwrap()
            .contains(&json!("seq")));
    }

    #[test]
    fn every_schema_name_has_a_schema() {
        for name in SCHEMA_NAMES {
            assert!(schema(name).is_some(), "{name}");
        }
        assert!(schema("nope").is_none());
        assert_eq!(encoding_schema("state"), "pneuma.state.v1");
    }
}
