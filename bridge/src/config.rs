//! The bridge's TOML config ([`BridgeConfig`], every key optional, defaults as in
//! `bridge/pneuma-bridge.example.toml`) and its checked form ([`Settings`]).

use std::net::SocketAddr;
use std::path::Path;
use std::time::Duration;

use serde::Deserialize;
use shm_schema::AxisName;

use crate::error::BridgeError;
use crate::foxglove::LiveOptions;
use crate::metrics::{LatencyBounds, DEFAULT_LATENCY_BOUNDS_US};
use crate::remote::{RemoteOptions, ZenohConfig};

/// Default metrics address: loopback only (a scraper elsewhere goes through a proxy or an
/// explicit `--listen`), port 9464 (the port commonly used by exporters of this kind).
pub const DEFAULT_LISTEN: &str = "127.0.0.1:9464";

/// The config file as written.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BridgeConfig {
    /// Axis to attach to (as in the daemon's config).
    pub axis: String,
    /// Give up when no daemon appears within this many seconds at start-up (0: wait until
    /// stopped). A daemon that goes away later is always waited for.
    pub wait_s: f64,
    /// The Prometheus endpoint.
    pub metrics: MetricsConfig,
    /// Decimation.
    pub rates: RatesConfig,
    /// Subscriptions.
    pub shm: ShmConfig,
    /// The Foxglove live view.
    pub foxglove: FoxgloveConfig,
    /// The zenoh side (`[zenoh]`, docs/remote.md). Off by default.
    pub zenoh: ZenohConfig,
}

/// Default Foxglove WebSocket address: loopback, Foxglove's usual port.
pub const DEFAULT_FOXGLOVE_LISTEN: &str = "127.0.0.1:8765";

/// `[foxglove]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct FoxgloveConfig {
    /// Serve the live view.
    pub enabled: bool,
    /// Address of the WebSocket server (port 0: a free one).
    pub listen: SocketAddr,
    /// Messages queued per client before its oldest are dropped.
    pub backlog: usize,
    /// Offer arm, disarm and reset as the `machine` parameter.
    pub allow_operator_commands: bool,
    /// How long a parameter write waits for the daemon's answer [ms].
    pub command_timeout_ms: u64,
}

impl Default for FoxgloveConfig {
    fn default() -> Self {
        Self {
            enabled: true,
            listen: DEFAULT_FOXGLOVE_LISTEN
                .parse()
                .unwrap_or_else(|_| unreachable!("a valid constant")),
            backlog: 1024,
            allow_operator_commands: false,
            command_timeout_ms: 500,
        }
    }
}

impl FoxgloveConfig {
    /// The live view's options with the bridge's rates; `None` when disabled.
    fn options(&self, rates: &RatesConfig) -> Result<Option<LiveOptions>, BridgeError> {
        if !self.enabled {
            return Ok(None);
        }
        if self.backlog == 0 {
            return Err(BridgeError::Invalid {
                field: "foxglove.backlog",
                reason: "must be >= 1".to_owned(),
            });
        }
        if !(1..=10_000).contains(&self.command_timeout_ms) {
            return Err(BridgeError::Invalid {
                field: "foxglove.command_timeout_ms",
                reason: format!("{} is outside 1..=10000", self.command_timeout_ms),
            });
        }
        Ok(Some(LiveOptions {
            host: self.listen.ip().to_string(),
            port: self.listen.port(),
            state_rate_hz: rates.state_hz,
            diagnostics_rate_hz: rates.diagnostics_hz,
            backlog: self.backlog,
            operator_commands: self.allow_operator_commands,
            command_timeout: Duration::from_millis(self.command_timeout_ms),
        }))
    }
}

/// `[metrics]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct MetricsConfig {
    /// Address of the `/metrics` listener.
    pub listen: SocketAddr,
    /// Upper bounds of the wake-up latency histogram's buckets [us], ascending, 1..=1000.
    pub latency_buckets_us: Vec<u32>,
}

/// `[rates]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RatesConfig {
    /// State samples handed on per second (the latest of each period) [Hz].
    pub state_hz: f64,
    /// Diagnostics records handed on per second at most (they arrive about 1 Hz) [Hz].
    pub diagnostics_hz: f64,
}

/// `[shm]`.
#[derive(Debug, Clone, PartialEq, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ShmConfig {
    /// The bridge's state subscriber buffer [samples]: how long a stall of this process it
    /// bridges at 1 kHz without losing samples of its own (never the daemon's).
    pub state_buffer: usize,
}

impl Default for BridgeConfig {
    fn default() -> Self {
        Self {
            axis: AxisName::default().to_string(),
            wait_s: 0.0,
            metrics: MetricsConfig::default(),
            rates: RatesConfig::default(),
            shm: ShmConfig::default(),
            foxglove: FoxgloveConfig::default(),
            zenoh: ZenohConfig::default(),
        }
    }
}

impl Default for MetricsConfig {
    fn default() -> Self {
        Self {
            listen: DEFAULT_LISTEN
                .parse()
                .unwrap_or_else(|_| unreachable!("a valid constant")),
            latency_buckets_us: DEFAULT_LATENCY_BOUNDS_US.to_vec(),
        }
    }
}

impl Default for RatesConfig {
    fn default() -> Self {
        Self {
            state_hz: 200.0,
            diagnostics_hz: 10.0,
        }
    }
}

impl Default for ShmConfig {
    fn default() -> Self {
        Self { state_buffer: 1024 }
    }
}

/// The checked config the bridge runs with.
#[derive(Debug, Clone, PartialEq)]
pub struct Settings {
    /// Axis.
    pub axis: AxisName,
    /// Start-up wait for the daemon (`None`: until stopped).
    pub wait_for_daemon: Option<Duration>,
    /// `/metrics` address.
    pub listen: SocketAddr,
    /// Latency histogram buckets.
    pub latency_bounds: LatencyBounds,
    /// Period of the state hand-on (1 / `rates.state_hz`).
    pub state_period: Duration,
    /// Shortest period of the diagnostics hand-on (1 / `rates.diagnostics_hz`).
    pub diagnostics_period: Duration,
    /// State subscriber buffer [samples].
    pub state_buffer: usize,
    /// The Foxglove live view (`None`: disabled).
    pub foxglove: Option<LiveOptions>,
    /// The zenoh side, `None` when off.
    pub remote: Option<RemoteOptions>,
}

fn period(field: &'static str, hz: f64, max_hz: f64) -> Result<Duration, BridgeError> {
    if hz.is_finite() && hz > 0.0 && hz <= max_hz {
        Ok(Duration::from_secs_f64(1.0 / hz))
    } else {
        Err(BridgeError::Invalid {
            field,
            reason: format!("{hz} Hz is outside (0, {max_hz}]"),
        })
    }
}

impl BridgeConfig {
    /// Reads and parses a config file.
    pub fn from_file(path: &Path) -> Result<Self, BridgeError> {
        let text = std::fs::read_to_string(path).map_err(|source| BridgeError::ReadConfig {
            path: path.to_owned(),
            source,
        })?;
        toml::from_str(&text).map_err(|source| BridgeError::ParseConfig {
            path: path.to_owned(),
            source: Box::new(source),
        })
    }

    /// Checks every value.
    pub fn validate(&self) -> Result<Settings, BridgeError> {
        let axis = AxisName::new(&self.axis).map_err(|error| BridgeError::Invalid {
            field: "axis",
            reason: error.to_string(),
        })?;
        if !(self.wait_s.is_finite() && self.wait_s >= 0.0) {
            return Err(BridgeError::Invalid {
                field: "wait_s",
                reason: format!("{} is not a number of seconds >= 0", self.wait_s),
            });
        }
        let latency_bounds =
            LatencyBounds::new(self.metrics.latency_buckets_us.clone()).map_err(|error| {
                BridgeError::Invalid {
                    field: "metrics.latency_buckets_us",
                    reason: error.to_string(),
                }
            })?;
        if !(1..=4096).contains(&self.shm.state_buffer) {
            return Err(BridgeError::Invalid {
                field: "shm.state_buffer",
                reason: format!(
                    "{} is outside 1..=4096 (the service's largest buffer)",
                    self.shm.state_buffer
                ),
            });
        }
        let state_period = period("rates.state_hz", self.rates.state_hz, 1000.0)?;
        let diagnostics_period = period("rates.diagnostics_hz", self.rates.diagnostics_hz, 100.0)?;
        Ok(Settings {
            axis,
            wait_for_daemon: (self.wait_s > 0.0).then(|| Duration::from_secs_f64(self.wait_s)),
            listen: self.metrics.listen,
            latency_bounds,
            state_period,
            diagnostics_period,
            state_buffer: self.shm.state_buffer,
            foxglove: self.foxglove.options(&self.rates)?,
            remote: self.zenoh.options(&self.axis)?,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_example_file_holds_the_defaults() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("pneuma-bridge.example.toml");
        assert_eq!(
            BridgeConfig::from_file(&path).unwrap(),
            BridgeConfig::default()
        );
        let settings = BridgeConfig::default().validate().unwrap();
        assert_eq!(settings.state_period, Duration::from_millis(5));
        assert_eq!(settings.diagnostics_period, Duration::from_millis(100));
        assert_eq!(settings.listen.to_string(), DEFAULT_LISTEN);
        assert_eq!(settings.wait_for_daemon, None);
        assert_eq!(settings.foxglove, Some(LiveOptions::default()));
    }

    #[test]
    fn an_empty_file_is_every_default_and_unknown_keys_are_refused() {
        assert_eq!(
            toml::from_str::<BridgeConfig>("").unwrap(),
            BridgeConfig::default()
        );
        let off: BridgeConfig = toml::from_str("[foxglove]\nenabled = false\n").unwrap();
        assert_eq!(off.validate().unwrap().foxglove, None);
        let error = toml::from_str::<BridgeConfig>("[rates]\nstate_rate = 5\n").unwrap_err();
        assert!(error.to_string().contains("state_rate"), "{error}");
    }

    #[test]
    fn values_out_of_range_name_their_key() {
        let cases: [(&str, &str); 7] = [
            ("[foxglove]\nbacklog = 0\n", "foxglove.backlog"),
            (
                "[foxglove]\ncommand_timeout_ms = 0\n",
                "foxglove.command_timeout_ms",
            ),
            ("[rates]\nstate_hz = 0.0\n", "rates.state_hz"),
            ("[rates]\ndiagnostics_hz = 1000.0\n", "rates.diagnostics_hz"),
            ("[shm]\nstate_buffer = 0\n", "shm.state_buffer"),
            (
                "[metrics]\nlatency_buckets_us = [20, 10]\n",
                "metrics.latency_buckets_us",
            ),
            ("axis = \"a b\"\n", "axis"),
        ];
        for (text, field) in cases {
            let config: BridgeConfig = toml::from_str(text).unwrap();
            match config.validate() {
                Err(BridgeError::Invalid { field: got, .. }) => assert_eq!(got, field, "{text}"),
                other => panic!("{text}: {other:?}"),
            }
        }
    }
}
