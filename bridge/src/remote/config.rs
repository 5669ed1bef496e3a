//! `[zenoh]` of the bridge's config (docs/remote.md; every key with its default in
//! `bridge/pneuma-bridge.example.toml`) and its checked form [`RemoteOptions`].

use std::path::PathBuf;
use std::time::Duration;

use pneuma_logger::remote::session::{read_password, Auth, Mode, SessionOptions};
use pneuma_logger::remote::wire::{Keys, DEFAULT_SITE};
use serde::Deserialize;

use super::commands::{access_control, CommandPolicy, CommandsConfig};
use crate::error::BridgeError;

/// The default listen endpoint: loopback (expose it beyond the machine on purpose).
pub const DEFAULT_ZENOH_LISTEN: &str = "tcp/127.0.0.1:7447";

/// `[zenoh]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohConfig {
    /// Publish the axis on zenoh. Default false.
    pub enabled: bool,
    /// The site in the keys `pneuma/<site>/<axis>/...`. Default "site0".
    pub site: String,
    /// "peer", "client" or "router". Default "peer".
    pub mode: Mode,
    /// Endpoints to listen on. Default ["tcp/127.0.0.1:7447"].
    pub listen: Vec<String>,
    /// Endpoints to connect to (a router). Default [].
    pub connect: Vec<String>,
    /// State messages per second at most (decimated by the daemon's clock). Default 50.
    pub state_hz: f64,
    /// Diagnostics records per second at most. Default 1.
    pub diagnostics_hz: f64,
    /// Authentication.
    pub auth: ZenohAuthConfig,
    /// Remote commands (off by default).
    pub commands: CommandsConfig,
}

/// `[zenoh.auth]`: zenoh's user/password authentication.
#[derive(Debug, Clone, PartialEq, Eq, Deserialize, Default)]
#[serde(deny_unknown_fields, default)]
pub struct ZenohAuthConfig {
    /// `user:password` lines accepted from nodes connecting in; empty: none asked.
    pub dictionary_file: String,
    /// The user this bridge authenticates as when it connects out; empty: none.
    pub user: String,
    /// A file whose first line is that user's password.
    pub password_file: String,
}

impl Default for ZenohConfig {
    fn default() -> Self {
        Self {
            enabled: false,
            site: DEFAULT_SITE.to_owned(),
            mode: Mode::Peer,
            listen: vec![DEFAULT_ZENOH_LISTEN.to_owned()],
            connect: vec![],
            state_hz: 50.0,
            diagnostics_hz: 1.0,
            auth: ZenohAuthConfig::default(),
            commands: CommandsConfig::default(),
        }
    }
}

/// The checked `[zenoh]`.
#[derive(Debug, Clone, PartialEq)]
pub struct RemoteOptions {
    /// The session.
    pub session: SessionOptions,
    /// The axis's keys.
    pub keys: Keys,
    /// The site.
    pub site: String,
    /// State messages per second at most.
    pub state_rate_hz: f64,
    /// Diagnostics records per second at most.
    pub diagnostics_rate_hz: f64,
    /// How long the loop sleeps when nothing arrived.
    pub poll: Duration,
    /// Who may send which command.
    pub commands: CommandPolicy,
}

fn invalid(field: &'static str, reason: impl Into<String>) -> BridgeError {
    BridgeError::Invalid {
        field,
        reason: reason.into(),
    }
}

fn is_loopback(endpoint: &str) -> bool {
    let address = endpoint.split_once('/').map_or(endpoint, |(_, a)| a);
    address.starts_with("127.") || address.starts_with("[::1]") || address.starts_with("localhost")
}

impl ZenohConfig {
    /// Checks the section for `axis`; `None` when disabled.
    pub fn options(&self, axis: &str) -> Result<Option<RemoteOptions>, BridgeError> {
        if !self.enabled {
            return Ok(None);
        }
        let keys = Keys::new(&self.site, axis).map_err(|e| invalid("zenoh.site", e.to_string()))?;
        for (field, hz, max) in [
            ("zenoh.state_hz", self.state_hz, 1000.0),
            ("zenoh.diagnostics_hz", self.diagnostics_hz, 100.0),
        ] {
            if !(hz.is_finite() && hz > 0.0 && hz <= max) {
                return Err(invalid(field, format!("{hz} Hz is outside (0, {max}]")));
            }
        }
        for (field, endpoints) in [
            ("zenoh.listen", &self.listen),
            ("zenoh.connect", &self.connect),
        ] {
            if let Some(bad) = endpoints.iter().find(|e| !e.starts_with("tcp/")) {
                return Err(invalid(
                    field,
                    format!("{bad:?}: only tcp/<address>:<port> endpoints are built in"),
                ));
            }
        }
        if self.listen.is_empty() && self.connect.is_empty() {
            return Err(invalid(
                "zenoh.listen",
                "with no listen and no connect endpoint nothing could reach the axis",
            ));
        }
        let auth = &self.auth;
        let dictionary_file =
            (!auth.dictionary_file.is_empty()).then(|| PathBuf::from(&auth.dictionary_file));
        if let Some(path) = &dictionary_file {
            if let Err(error) = std::fs::metadata(path) {
                return Err(invalid(
                    "zenoh.auth.dictionary_file",
                    format!("{}: {error}", path.display()),
                ));
            }
        }
        let (user, password) = match (auth.user.is_empty(), auth.password_file.is_empty()) {
            (true, true) => (None, None),
            (false, false) => {
                let password =
                    read_password(std::path::Path::new(&auth.password_file)).map_err(|e| {
                        invalid(
                            "zenoh.auth.password_file",
                            format!("{}: {e}", auth.password_file),
                        )
                    })?;
                (Some(auth.user.clone()), Some(password))
            }
            (false, true) => {
                return Err(invalid(
                    "zenoh.auth.password_file",
                    "zenoh.auth.user needs its password file",
                ))
            }
            (true, false) => {
                return Err(invalid(
                    "zenoh.auth.user",
                    "zenoh.auth.password_file needs its user",
                ))
            }
        };
        let commands = self.commands.policy(
            dictionary_file.as_deref(),
            !self.connect.is_empty(),
            self.mode == Mode::Peer,
        )?;
        if dictionary_file.is_none() && self.listen.iter().any(|e| !is_loopback(e)) {
            // read-only state, but beyond the machine to anyone who connects: said loudly
            tracing::warn!(
                listen = ?self.listen,
                "zenoh listens beyond loopback without authentication \
                 (zenoh.auth.dictionary_file): any host that reaches it reads the axis"
            );
        }
        Ok(Some(RemoteOptions {
            session: SessionOptions {
                mode: self.mode,
                listen: self.listen.clone(),
                connect: self.connect.clone(),
                auth: Auth {
                    user,
                    password,
                    dictionary_file,
                },
                // always: read-only for every remote node, commands as the policy says
                access_control: Some(access_control(&commands)),
            },
            keys,
            site: self.site.clone(),
            state_rate_hz: self.state_hz,
            diagnostics_rate_hz: self.diagnostics_hz,
            poll: Duration::from_millis(1),
            commands,
        }))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn on() -> ZenohConfig {
        ZenohConfig {
            enabled: true,
            ..Default::default()
        }
    }

    #[test]
    fn off_by_default_and_on_with_the_defaults() {
        assert_eq!(ZenohConfig::default().options("axis0").unwrap(), None);
        let options = on().options("axis0").unwrap().unwrap();
        assert_eq!(options.keys.state(), "pneuma/site0/axis0/state");
        assert_eq!(options.session.listen, vec![DEFAULT_ZENOH_LISTEN]);
        assert_eq!(options.state_rate_hz, 50.0);
    }

    #[test]
    fn bad_values_name_their_key() {
        let cases: [(ZenohConfig, &str); 6] = [
            (
                ZenohConfig {
                    site: "a/b".into(),
                    ..on()
                },
                "zenoh.site",
            ),
            (
                ZenohConfig {
                    state_hz: 0.0,
                    ..on()
                },
                "zenoh.state_hz",
            ),
            (
                ZenohConfig {
                    listen: vec!["udp/1.2.3.4:7447".into()],
                    ..on()
                },
                "zenoh.listen",
            ),
            (
                ZenohConfig {
                    listen: vec![],
                    ..on()
                },
                "zenoh.listen",
            ),
            (
                ZenohConfig {
                    auth: ZenohAuthConfig {
                        user: "bridge".into(),
                        ..Default::default()
                    },
                    ..on()
                },
                "zenoh.auth.password_file",
            ),
            (
                ZenohConfig {
                    auth: ZenohAuthConfig {
                        dictionary_file: "/nonexistent/users".into(),
                        ..Default::default()
                    },
                    ..on()
                },
                "zenoh.auth.dictionary_file",
            ),
        ];
        for (config, key) in cases {
            match config.options("axis0") {
                Err(BridgeError::Invalid { field, .. }) => assert_eq!(field, key),
                other => panic!("{key}: {other:?}"),
            }
        }
    }
}
