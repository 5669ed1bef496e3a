//! Opening a zenoh session the way every pneuma tool does (docs/remote.md): the mode, the
//! endpoints to listen on and to connect to, multicast and gossip scouting off (the endpoints
//! are said, not discovered: a rig's network is not a place for surprises), and zenoh's
//! user/password authentication.

use std::path::PathBuf;

use zenoh::{Config, Session, Wait};

/// The role of this node in the zenoh network.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Deserialize, serde::Serialize, Default)]
#[serde(rename_all = "snake_case")]
pub enum Mode {
    /// Talks to its peers directly (the default of a bridge).
    #[default]
    Peer,
    /// Talks through one router or peer it connects to (the default of a remote tool).
    Client,
    /// Routes for others (one per site, docs/remote.md#topology).
    Router,
}

impl Mode {
    fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// zenoh's user/password authentication (`transport.auth.usrpwd`).
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct Auth {
    /// The user this node authenticates as when it connects out.
    pub user: Option<String>,
    /// Its password.
    pub password: Option<String>,
    /// The `user:password` lines this node accepts from nodes connecting in (a node with a
    /// dictionary refuses a peer that does not authenticate).
    pub dictionary_file: Option<PathBuf>,
}

/// How to open a session.
#[derive(Debug, Clone, PartialEq, Eq, Default)]
pub struct SessionOptions {
    /// Peer, client or router.
    pub mode: Mode,
    /// Endpoints to listen on (`tcp/0.0.0.0:7447`); empty: none (not zenoh's default for a
    /// peer, every interface).
    pub listen: Vec<String>,
    /// Endpoints to connect to (`tcp/192.0.2.1:7447`).
    pub connect: Vec<String>,
    /// Authentication.
    pub auth: Auth,
    /// zenoh's `access_control` section (JSON), if any (the bridge's per-user command rules).
    pub access_control: Option<serde_json::Value>,
}

/// Errors opening a session.
#[derive(Debug, thiserror::Error)]
pub enum SessionError {
    /// A value zenoh's config refused.
    #[error("zenoh config {key}: {reason}")]
    Config {
        /// The zenoh config key.
        key: &'static str,
        /// zenoh's reason.
        reason: String,
    },
    /// zenoh could not open the session (an endpoint that does not parse or cannot be bound,
    /// no router reachable in client mode).
    #[error("cannot open the zenoh session: {0}")]
    Open(String),
}

fn json_string(value: &str) -> String {
    serde_json::Value::String(value.to_owned()).to_string()
}

fn json_strings(values: &[String]) -> String {
    serde_json::Value::from(values.to_vec()).to_string()
}

impl SessionOptions {
    /// The zenoh config of these options.
    pub fn config(&self) -> Result<Config, SessionError> {
        let mut config = Config::default();
        let mut set = |key: &'static str, value: String| {
            config
                .insert_json5(key, &value)
                .map_err(|error| SessionError::Config {
                    key,
                    reason: error.to_string(),
                })
        };
        set("mode", json_string(self.mode.as_str()))?;
        set("scouting/multicast/enabled", "false".to_owned())?;
        // no gossip either: a node connected in would otherwise tell this one where its other
        // peers are, and this one would connect to them (links it opens carry no user name)
        set("scouting/gossip/enabled", "false".to_owned())?;
        // always, also when empty: zenoh's default for a peer listens on every interface
        set("listen/endpoints", json_strings(&self.listen))?;
        if !self.connect.is_empty() {
            set("connect/endpoints", json_strings(&self.connect))?;
        }
        if let Some(user) = &self.auth.user {
            set("transport/auth/usrpwd/user", json_string(user))?;
        }
        if let Some(password) = &self.auth.password {
            set("transport/auth/usrpwd/password", json_string(password))?;
        }
        if let Some(acl) = &self.access_control {
            set("access_control", acl.to_string())?;
        }
        if let Some(file) = &self.auth.dictionary_file {
            set(
                "transport/auth/usrpwd/dictionary_file",
                json_string(&file.display().to_string()),
            )?;
        }
        Ok(config)
    }

    /// Opens the session.
    pub fn open(&self) -> Result<Session, SessionError> {
        let config = self.config()?;
        zenoh::open(config)
            .wait()
            .map_err(|error| SessionError::Open(error.to_string()))
    }
}

/// Reads a password from the first line of `path` (a file, not a command-line argument: `ps`
/// shows arguments to every user).
pub fn read_password(path: &std::path::Path) -> std::io::Result<String> {
    let text = std::fs::read_to_string(path)?;
    Ok(text.lines().next().unwrap_or("").trim_end().to_owned())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn options_become_zenoh_config_keys() {
        let options = SessionOptions {
            mode: Mode::Client,
            listen: vec![],
            connect: vec!["tcp/127.0.0.1:7447".to_owned()],
            auth: Auth {
                user: Some("operator".to_owned()),
                password: Some("secret".to_owned()),
                dictionary_file: None,
            },
            access_control: None,
        };
        let config = options.config().unwrap();
        assert_eq!(config.get_json("mode").unwrap(), "\"client\"");
        assert!(config
            .get_json("connect/endpoints")
            .unwrap()
            .contains("tcp/127.0.0.1:7447"));
        assert_eq!(
            config.get_json("transport/auth/usrpwd/user").unwrap(),
            "\"operator\""
        );
        assert_eq!(
            config.get_json("scouting/multicast/enabled").unwrap(),
            "false"
        );
    }

    #[test]
    fn a_bad_endpoint_is_refused_naming_the_key() {
        let options = SessionOptions {
            listen: vec!["not an endpoint".to_owned()],
            ..Default::default()
        };
        match options.config() {
            Err(SessionError::Config { key, .. }) => assert_eq!(key, "listen/endpoints"),
            other => panic!("{other:?}"),
        }
    }
}
