//! Remote commands over zenoh (`[zenoh.commands]`, off by default; docs/remote.md#commands).
//!
//! A command is a query on `pneuma/<site>/<axis>/command/<kind>` (`kind` a
//! [`CommandKind::name`]: `arm`, `set_gain`, ...) whose payload is the JSON of a
//! [`shm_schema::Command`] of that kind (`"Arm"`, `{"SetGain": {"key": "Kd", "value": 120}}`).
//! It goes through the daemon's validated command path (the `command` service, as
//! `pneuma-supervisor`'s) and the query is answered with the daemon's reply
//! ([`CommandReply`]). Who may send what:
//! - every node must authenticate (zenoh user/password): commands need
//!   `[zenoh.auth] dictionary_file`, and only direct connections (a router would hide who sent
//!   a query), so `connect` must be empty;
//! - per kind, the users of the dictionary allowed to send it (`[zenoh.commands.allow] <kind>
//!   = ["user", ...]`), enforced by zenoh's access control at the bridge ([`access_control`]
//!   denies every other user's query on that key at ingress: it never reaches the bridge, the
//!   sender gets no reply);
//! - a kind nobody is listed for is refused by the bridge with its reason; `arm` is refused
//!   remotely unless users are listed for it explicitly (the default lists nobody for any
//!   kind);
//! - when commands are off, every command query is answered with a refusal.
//!
//! Every remote command is logged (journald via `tracing`) with its origin as the sender claims
//! it (the query's attachment); the daemon logs it as an event (`command_accepted` /
//! `command_rejected`), as for any client. The same access control makes every remote node
//! read-only on the rest ([`access_control`]).

use std::collections::BTreeMap;
use std::path::Path;
use std::time::Duration;

use serde::{Deserialize, Serialize};
use serde_json::{json, Value};
use shm_schema::{Command, CommandClient, CommandKind, MachineState};

use crate::error::BridgeError;

/// `[zenoh.commands]`.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct CommandsConfig {
    /// Answer command queries (true) or refuse them all (false). Default false.
    pub enabled: bool,
    /// How long a command waits for the daemon's answer [ms, 1..=10000]. Default 500.
    pub timeout_ms: u64,
    /// Per command kind, the users allowed to send it. Default: nobody for any kind.
    pub allow: BTreeMap<String, Vec<String>>,
}

impl Default for CommandsConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            timeout_ms: 500,
            allow: BTreeMap::new(),
        }
    }
}

/// The checked `[zenoh.commands]`.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct CommandPolicy {
    /// Commands answered at all.
    pub enabled: bool,
    /// The daemon's answer timeout.
    pub timeout: Duration,
    /// Per kind (its [`CommandKind::name`]), the users allowed (kinds not listed: nobody).
    pub allow: BTreeMap<&'static str, Vec<String>>,
    /// Every user of the dictionary (empty without one).
    pub users: Vec<String>,
}

fn invalid(field: &'static str, reason: impl Into<String>) -> BridgeError {
    BridgeError::Invalid {
        field,
        reason: reason.into(),
    }
}

/// The users of a zenoh `user:password` dictionary file.
pub fn dictionary_users(path: &Path) -> Result<Vec<String>, BridgeError> {
    let text = std::fs::read_to_string(path).map_err(|e| {
        invalid(
            "zenoh.auth.dictionary_file",
            format!("{}: {e}", path.display()),
        )
    })?;
    Ok(text
        .lines()
        .filter_map(|line| line.split_once(':').map(|(user, _)| user.trim().to_owned()))
        .filter(|user| !user.is_empty())
        .collect())
}

impl CommandsConfig {
    /// Checks the section against the dictionary (`None`: no authentication), whether the
    /// bridge connects out, and whether it is a peer (not a client or router).
    pub fn policy(
        &self,
        dictionary: Option<&Path>,
        connects_out: bool,
        peer: bool,
    ) -> Result<CommandPolicy, BridgeError> {
        if !(1..=10_000).contains(&self.timeout_ms) {
            return Err(invalid(
                "zenoh.commands.timeout_ms",
                format!("{} is outside 1..=10000", self.timeout_ms),
            ));
        }
        let mut allow = BTreeMap::new();
        for (name, users) in &self.allow {
            let Some(kind) = CommandKind::ALL.into_iter().find(|k| k.name() == name) else {
                let names: Vec<&str> = CommandKind::ALL.iter().map(|k| k.name()).collect();
                return Err(invalid(
                    "zenoh.commands.allow",
                    format!("unknown command kind {name:?}; one of {names:?}"),
                ));
            };
            allow.insert(kind.name(), users.clone());
        }
        let users = match dictionary {
            Some(path) => dictionary_users(path)?,
            None => vec![],
        };
        if !self.enabled {
            return Ok(CommandPolicy {
                enabled: false,
                timeout: Duration::from_millis(self.timeout_ms),
                allow,
                users,
            });
        }
        let Some(_) = dictionary else {
            return Err(invalid(
                "zenoh.commands.enabled",
                "remote commands need authentication: set zenoh.auth.dictionary_file",
            ));
        };
        if connects_out || !peer {
            return Err(invalid(
                "zenoh.commands.enabled",
                "remote commands need direct connections to the bridge (zenoh.mode = \"peer\", \
                 zenoh.connect empty): through a router the bridge's access control would see \
                 the router, not the sender",
            ));
        }
        for (kind, allowed) in &allow {
            if let Some(unknown) = allowed.iter().find(|u| !users.contains(u)) {
                return Err(invalid(
                    "zenoh.commands.allow",
                    format!("{kind}: user {unknown:?} is not in zenoh.auth.dictionary_file"),
                ));
            }
        }
        Ok(CommandPolicy {
            enabled: true,
            timeout: Duration::from_millis(self.timeout_ms),
            allow,
            users,
        })
    }
}

impl CommandPolicy {
    /// Whether `user` may send `kind`.
    pub fn allows(&self, kind: CommandKind, user: &str) -> bool {
        self.allow
            .get(kind.name())
            .is_some_and(|users| users.iter().any(|u| u == user))
    }

    /// Whether anybody may send `kind`.
    pub fn anybody(&self, kind: CommandKind) -> bool {
        self.allow
            .get(kind.name())
            .is_some_and(|users| !users.is_empty())
    }
}

/// zenoh's `access_control` config (JSON) for the bridge's session: read-only for every node
/// that connects in, and `policy` on the command keys.
///
/// One subject per user of the dictionary (`policy.users`; without a dictionary one subject for
/// every TCP link), each with one policy, so no second subject's default can allow what the
/// first denies (zenoh takes the first subject that allows). Each policy denies at ingress:
/// - `put`, `delete`, `declare_queryable` and `reply` on `**`: a remote node cannot publish on
///   the axis's keys (a forged state or event) nor answer a query (a forged command reply);
/// - `query` on `pneuma/**/command/<kind>` for every kind that others may send and this user
///   may not (a kind nobody may send, `arm` by default, reaches the bridge and is refused with
///   its reason; a query whose key is not exactly one command key is refused by the bridge).
pub fn access_control(policy: &CommandPolicy) -> Value {
    let mut rules = vec![json!({
        "id": "read-only",
        "messages": ["put", "delete", "declare_queryable", "reply"],
        "flows": ["ingress"],
        "permission": "deny",
        "key_exprs": ["**"],
    })];
    for kind in CommandKind::ALL {
        rules.push(json!({
            "id": format!("deny-{}", kind.name()),
            "messages": ["query"],
            "flows": ["ingress"],
            "permission": "deny",
            "key_exprs": [format!("pneuma/**/command/{}", kind.name())],
        }));
    }
    let mut subjects = Vec::new();
    let mut policies = Vec::new();
    if policy.users.is_empty() {
        subjects.push(json!({"id": "every-link", "link_protocols": ["tcp"]}));
        let denied: Vec<String> = std::iter::once("read-only".to_owned())
            .chain(
                CommandKind::ALL
                    .iter()
                    .map(|kind| format!("deny-{}", kind.name())),
            )
            .collect();
        policies.push(json!({"id": "every-link", "rules": denied, "subjects": ["every-link"]}));
    }
    for (index, user) in policy.users.iter().enumerate() {
        let denied: Vec<String> = std::iter::once("read-only".to_owned())
            .chain(
                CommandKind::ALL
                    .iter()
                    .filter(|kind| policy.anybody(**kind) && !policy.allows(**kind, user))
                    .map(|kind| format!("deny-{}", kind.name())),
            )
            .collect();
        let subject = format!("user-{index}");
        subjects.push(json!({"id": subject, "usernames": [user]}));
        policies
            .push(json!({"id": format!("policy-{index}"), "rules": denied, "subjects": [subject]}));
    }
    json!({
        "enabled": true,
        "default_permission": "allow",
        "rules": rules,
        "subjects": subjects,
        "policies": policies,
    })
}

/// The answer to a command query.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct CommandReply {
    /// Whether the daemon accepted it.
    pub accepted: bool,
    /// The daemon's reject reason code (0 when accepted).
    pub reason: u32,
    /// The machine state after handling it.
    pub machine_state: String,
    /// The daemon's explanation or confirmation.
    pub text: String,
}

/// Why a command query was refused before it reached the daemon.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum Refusal {
    /// `[zenoh.commands] enabled = false`.
    #[error("remote commands are off on this axis ([zenoh.commands] enabled = false)")]
    Off,
    /// Not a command key.
    #[error("unknown command kind {0:?}")]
    UnknownKind(String),
    /// A key expression with wildcards (or another axis's key) instead of one command key.
    #[error(
        "{0:?} is not one command key: send each command on pneuma/<site>/<axis>/command/<kind>"
    )]
    NotExact(String),
    /// Nobody is allowed this kind (for `arm` the default).
    #[error("{0} is not allowed remotely on this axis (no user listed in [zenoh.commands.allow])")]
    NotAllowed(&'static str),
    /// The payload is not the JSON of a command of the key's kind.
    #[error("the payload is not a {kind} command: {reason}")]
    BadPayload {
        /// The key's kind.
        kind: &'static str,
        /// Why.
        reason: String,
    },
    /// The daemon did not answer.
    #[error("the daemon did not answer: {0}")]
    Daemon(String),
}

impl Refusal {
    /// The refusal's code in the error reply: `daemon_unavailable` (the daemon did not answer:
    /// a local client would exit 3) or `refused` (the bridge's policy).
    pub fn code(&self) -> &'static str {
        match self {
            Refusal::Daemon(_) => "daemon_unavailable",
            _ => "refused",
        }
    }
}

/// Checks a command query on `key` with `payload` against `policy`; `prefix` is the axis's
/// `pneuma/<site>/<axis>`. The key must be exactly `<prefix>/command/<kind>`: a wildcard query
/// (`pneuma/*/axis0/command/set_law`) would otherwise pass an access-control rule written for
/// the exact key.
pub fn decode(
    policy: &CommandPolicy,
    prefix: &str,
    key: &str,
    payload: &[u8],
) -> Result<Command, Refusal> {
    if !policy.enabled {
        return Err(Refusal::Off);
    }
    let Some(kind_name) = key
        .strip_prefix(prefix)
        .and_then(|rest| rest.strip_prefix("/command/"))
        .filter(|kind| !kind.contains(['/', '*', '$']))
    else {
        return Err(Refusal::NotExact(key.to_owned()));
    };
    let Some(kind) = CommandKind::ALL.into_iter().find(|k| k.name() == kind_name) else {
        return Err(Refusal::UnknownKind(kind_name.to_owned()));
    };
    if !policy.anybody(kind) {
        return Err(Refusal::NotAllowed(kind.name()));
    }
    let command: Command = serde_json::from_slice(payload).map_err(|e| Refusal::BadPayload {
        kind: kind.name(),
        reason: e.to_string(),
    })?;
    if command.kind() != kind {
        return Err(Refusal::BadPayload {
            kind: kind.name(),
            reason: format!("it is a {} command", command.kind().name()),
        });
    }
    Ok(command)
}

/// Sends `command` through the daemon's command path and returns its answer.
pub fn apply(
    client: &mut CommandClient,
    command: &Command,
    timeout: Duration,
) -> Result<CommandReply, Refusal> {
    let response = client
        .send(command, timeout)
        .map_err(|e| Refusal::Daemon(e.to_string()))?;
    Ok(CommandReply {
        accepted: response.accepted == 1,
        reason: response.reason,
        machine_state: MachineState::from_code(response.machine_state)
            .map_or_else(|| response.machine_state.to_string(), |s| format!("{s:?}")),
        text: response.text.as_str().to_owned(),
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    fn dictionary() -> tempfile::NamedTempFile {
        let file = tempfile::NamedTempFile::new().unwrap();
        std::fs::write(file.path(), "operator:secret\nviewer:view\n").unwrap();
        file
    }

    fn enabled(allow: &[(&str, &[&str])]) -> CommandsConfig {
        CommandsConfig {
            enabled: true,
            allow: allow
                .iter()
                .map(|(k, users)| (k.to_string(), users.iter().map(|u| u.to_string()).collect()))
                .collect(),
            ..Default::default()
        }
    }

    const P: &str = "pneuma/lab/axis0";

    #[test]
    fn off_by_default_refuses_every_command() {
        let policy = CommandsConfig::default().policy(None, false, true).unwrap();
        assert_eq!(
            decode(&policy, P, &format!("{P}/command/disarm"), b"\"Disarm\""),
            Err(Refusal::Off)
        );
    }

    #[test]
    fn commands_need_authentication_direct_links_and_known_users() {
        let file = dictionary();
        let config = enabled(&[("disarm", &["operator"])]);
        let field = |r: Result<CommandPolicy, BridgeError>| match r {
            Err(BridgeError::Invalid { field, .. }) => field,
            other => panic!("{other:?}"),
        };
        assert_eq!(
            field(config.policy(None, false, true)),
            "zenoh.commands.enabled"
        );
        assert_eq!(
            field(config.policy(Some(file.path()), true, true)),
            "zenoh.commands.enabled"
        );
        // a router or client bridge: refused too
        assert_eq!(
            field(config.policy(Some(file.path()), false, false)),
            "zenoh.commands.enabled"
        );
        let unknown = enabled(&[("disarm", &["mallory"])]);
        assert_eq!(
            field(unknown.policy(Some(file.path()), false, true)),
            "zenoh.commands.allow"
        );
        let bad_kind = enabled(&[("launch", &["operator"])]);
        assert_eq!(
            field(bad_kind.policy(Some(file.path()), false, true)),
            "zenoh.commands.allow"
        );
        let policy = config.policy(Some(file.path()), false, true).unwrap();
        assert_eq!(policy.users, vec!["operator", "viewer"]);
        assert!(policy.allows(CommandKind::Disarm, "operator"));
        assert!(!policy.allows(CommandKind::Disarm, "viewer"));
    }

    #[test]
    fn arm_is_refused_unless_listed_and_payloads_must_match_the_key() {
        let file = dictionary();
        let policy = enabled(&[("set_law", &["operator"])])
            .policy(Some(file.path()), false, true)
            .unwrap();
        let key = |kind: &str| format!("{P}/command/{kind}");
        assert_eq!(
            decode(&policy, P, &key("arm"), b"\"Arm\""),
            Err(Refusal::NotAllowed("arm"))
        );
        assert!(matches!(
            decode(&policy, P, &key("set_law"), b"\"Arm\""),
            Err(Refusal::BadPayload { .. })
        ));
        assert!(matches!(
            decode(&policy, P, &key("set_law"), b"{not json"),
            Err(Refusal::BadPayload { .. })
        ));
        let law = br#"{"SetLaw": "Proportional"}"#;
        assert_eq!(
            decode(&policy, P, &key("set_law"), law),
            Ok(Command::SetLaw(shm_schema::ControlLaw::Proportional))
        );
        assert!(matches!(
            decode(&policy, P, &key("launch"), b"\"Arm\""),
            Err(Refusal::UnknownKind(_))
        ));
        // wildcards and other axes' keys are not a command key
        for wild in [
            "pneuma/lab/*/command/set_law",
            "pneuma/**/command/set_law",
            "pneuma/lab/axis0/command/*",
            "pneuma/lab/axis0/command/set_law/x",
            "pneuma/lab/axis1/command/set_law",
        ] {
            assert!(
                matches!(decode(&policy, P, wild, law), Err(Refusal::NotExact(_))),
                "{wild}"
            );
        }
    }

    #[test]
    fn access_control_denies_each_user_the_kinds_not_listed() {
        let file = dictionary();
        let policy = enabled(&[("set_law", &["operator"])])
            .policy(Some(file.path()), false, true)
            .unwrap();
        let acl = access_control(&policy);
        assert_eq!(acl["default_permission"], "allow");
        assert_eq!(
            acl["rules"].as_array().unwrap().len(),
            CommandKind::ALL.len() + 1
        );
        // one subject and one policy per user, each read-only; the operator may send everything
        // somebody may send, the viewer is denied set_law; kinds nobody may send (arm) are left
        // to the bridge's refusal
        let policies = acl["policies"].as_array().unwrap();
        assert_eq!(policies.len(), 2);
        assert_eq!(acl["subjects"][0]["usernames"], json!(["operator"]));
        assert_eq!(policies[0]["rules"], json!(["read-only"]));
        assert_eq!(acl["subjects"][1]["usernames"], json!(["viewer"]));
        assert_eq!(policies[1]["rules"], json!(["read-only", "deny-set_law"]));
        // without a dictionary: one subject for every TCP link, read-only, every command denied
        let open = CommandsConfig::default().policy(None, false, true).unwrap();
        let acl_open = access_control(&open);
        assert_eq!(acl_open["subjects"][0]["link_protocols"], json!(["tcp"]));
        assert_eq!(
            acl_open["policies"][0]["rules"].as_array().unwrap().len(),
            CommandKind::ALL.len() + 1
        );
        // the configs zenoh is given parse
        for acl in [acl, acl_open] {
            let mut config = zenoh::Config::default();
            config
                .insert_json5("access_control", &acl.to_string())
                .unwrap();
        }
    }
}
