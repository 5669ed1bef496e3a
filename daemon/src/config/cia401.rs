//! `[bus] profile` and the `[cia401]` table: a standard CANopen CiA 301 / CiA 401 I/O module
//! instead of the pneuma DAQ (docs/cia401.md). Defaults match `pneuma-plant serve --profile
//! cia401` and are listed in `daemon/pneumad.cia401.example.toml`.
//!
//! The checks here ([`cia401_problems`]) run only with `bus.profile = "cia401"`; each names
//! its dotted key. They keep the master-loss reaction bounded: the module's consumer
//! heartbeat time is at least twice the daemon's producer time and at most
//! [`MAX_CONSUMER_HEARTBEAT_MS`], the error behaviour never leaves the output driven, and the
//! error value the module applies is the closed centre.

use io_drivers::NodeId;
use pneumatics::model::InvalidParam;
use serde::{Deserialize, Serialize};

use super::DaemonConfig;

/// Longest accepted `cia401.module_consumer_heartbeat_ms`: after a master loss the module
/// drives its error value (the closed centre) within this time.
pub const MAX_CONSUMER_HEARTBEAT_MS: u16 = 1000;
/// How far `cia401.valve_error_value` may sit from `scaling.valve.centre`, as a fraction of
/// `scaling.valve.half_range` (1 %): the error value must be the closed centre.
pub const ERROR_VALUE_TOLERANCE: f64 = 0.01;

/// Which protocol the DAQ on the bus speaks (`bus.profile`).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum BusProfile {
    /// The pneuma DAQ protocol (pneuma-daq.dbc: counters, CRC-8, RPDO deadline). Default.
    #[default]
    Pneuma,
    /// A standard CiA 401 I/O module (`[cia401]`), configured over SDO at start-up.
    Cia401,
}

/// The sub-indices of 0x6401 (analog input 16 bit) carrying each sensor (`[cia401.inputs]`).
/// The TPDO maps them in this order: position, p1, p2, supply.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Cia401Inputs {
    /// Piston position. Default 1.
    pub position: u8,
    /// Chamber 1 pressure. Default 2.
    pub p1: u8,
    /// Chamber 2 pressure. Default 3.
    pub p2: u8,
    /// Supply pressure. Default 4.
    pub supply: u8,
}

impl Default for Cia401Inputs {
    fn default() -> Self {
        Self {
            position: 1,
            p1: 2,
            p2: 3,
            supply: 4,
        }
    }
}

impl Cia401Inputs {
    /// `(key, sub)` in TPDO order.
    pub fn in_order(&self) -> [(&'static str, u8); 4] {
        [
            ("position", self.position),
            ("p1", self.p1),
            ("p2", self.p2),
            ("supply", self.supply),
        ]
    }
}

/// `[cia401]`: the module's CANopen set-up, written over SDO before the loop starts.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct Cia401Config {
    /// The daemon's own node id, as heartbeat producer (1..=127, not `bus.node_id`).
    /// Default 1.
    pub master_node_id: NodeId,
    /// The daemon's heartbeat period, ms (sent from the write phase: the interval is rounded
    /// up to whole loop periods). 1..=500, at least one loop period. Default 20.
    pub master_heartbeat_ms: u16,
    /// The module's producer heartbeat time written to 0x1017, ms (10..=1000). Default 50.
    pub module_heartbeat_ms: u16,
    /// The module's consumer heartbeat time watching the daemon, written to 0x1016:1, ms: the
    /// module drives its error value (the closed centre) when the daemon's heartbeat is
    /// missing this long. At least 2 x `master_heartbeat_ms`, at most 1000. Default 100.
    pub module_consumer_heartbeat_ms: u16,
    /// The daemon counts the module as lost when its heartbeat is missing this long, ms
    /// (> `module_heartbeat_ms`, <= 10000). Default (absent): 3 x `module_heartbeat_ms`.
    pub heartbeat_timeout_ms: Option<u32>,
    /// The module's reaction to a communication error, written to 0x1029:1: 0 enter
    /// pre-operational (default), 2 stopped. 1 ("no change": the node stays operational) is
    /// refused.
    pub error_behaviour: u8,
    /// Sub-indices of 0x6401 for the sensors.
    pub inputs: Cia401Inputs,
    /// Sub-index of 0x6411 (analog output 16 bit) driving the valve. Default 1.
    pub valve_output: u8,
    /// TPDO number (1..=512) carrying the four inputs. Default 1 (COB-ID 0x180 + node).
    pub tpdo: u16,
    /// TPDO transmission type: sent on every n-th SYNC, 1..=240 (n - 1 < `loop.max_missed_samples`).
    /// Default 1.
    pub tpdo_transmission_type: u8,
    /// RPDO number (1..=512) carrying the valve output. Default 1 (COB-ID 0x200 + node).
    pub rpdo: u16,
    /// RPDO transmission type: 255 or 254 applied on reception (default 255); 1..=240 applied
    /// at the next SYNC, one period later than on reception (the loop's controller does not
    /// model that extra period of delay).
    pub rpdo_transmission_type: u8,
    /// SYNC with the 1-byte counter (CiA 301 0x1019); false (default): DLC 0.
    pub sync_counter: bool,
    /// Timeout of each SDO response at start-up, ms (10..=10000). Default 500.
    pub sdo_timeout_ms: u32,
    /// How long start-up waits for the module's boot-up after NMT reset communication, ms
    /// (100..=60000). Default 2000.
    pub boot_timeout_ms: u32,
    /// Refuse a module whose 0x1018:1 (vendor id) differs. Default: not checked.
    pub expected_vendor_id: Option<u32>,
    /// Refuse a module whose 0x1018:2 (product code) differs. Default: not checked.
    pub expected_product_code: Option<u32>,
    /// The raw value written to 0x6444 (analog output error value), which the module drives
    /// on a master loss. Default (absent): `scaling.valve.centre`; must be within 1 % of the
    /// half range from the centre (the closed valve).
    pub valve_error_value: Option<i32>,
}

impl Default for Cia401Config {
    fn default() -> Self {
        Self {
            master_node_id: NodeId::new(1).unwrap_or_default(),
            master_heartbeat_ms: 20,
            module_heartbeat_ms: 50,
            module_consumer_heartbeat_ms: 100,
            heartbeat_timeout_ms: None,
            error_behaviour: 0,
            inputs: Cia401Inputs::default(),
            valve_output: 1,
            tpdo: 1,
            tpdo_transmission_type: 1,
            rpdo: 1,
            rpdo_transmission_type: 255,
            sync_counter: false,
            sdo_timeout_ms: 500,
            boot_timeout_ms: 2000,
            expected_vendor_id: None,
            expected_product_code: None,
            valve_error_value: None,
        }
    }
}

impl Cia401Config {
    /// `heartbeat_timeout_ms`, or its default 3 x `module_heartbeat_ms`.
    pub fn heartbeat_timeout_ms(&self) -> u32 {
        self.heartbeat_timeout_ms
            .unwrap_or(3 * u32::from(self.module_heartbeat_ms))
    }

    /// The RPDO is applied at the next SYNC (transmission type 1..=240), not on reception.
    pub fn rpdo_applied_at_sync(&self) -> bool {
        self.rpdo_transmission_type <= 240
    }
}

/// `[scaling.valve]`: the valve command u in [-1, 1] to the raw value of 0x6411,
/// `raw = centre + u x half_range`, rounded and clamped to `[min, max]`.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct ValveScaling {
    /// Raw value of the closed centre (u = 0). Default 16384.
    pub centre: i32,
    /// Raw counts from the centre to full opening (|u| = 1). Default 16383.
    pub half_range: i32,
    /// Lowest raw value sent. Default 0.
    pub min: i32,
    /// Highest raw value sent. Default 32767.
    pub max: i32,
}

impl Default for ValveScaling {
    fn default() -> Self {
        Self {
            centre: 16384,
            half_range: 16383,
            min: 0,
            max: 32767,
        }
    }
}

impl ValveScaling {
    /// The raw value for command `u` (NaN gives the centre).
    pub fn to_raw(&self, u: f64) -> i16 {
        let raw = if u.is_nan() {
            f64::from(self.centre)
        } else {
            (f64::from(self.centre) + u.clamp(-1.0, 1.0) * f64::from(self.half_range)).round()
        };
        // min and max are validated inside i16
        raw.clamp(f64::from(self.min), f64::from(self.max)) as i16
    }

    /// The closed centre, clamped like any command.
    pub fn centre_raw(&self) -> i16 {
        self.to_raw(0.0)
    }

    /// Problems of the table, keys relative to `scaling.valve`.
    pub fn problems(&self) -> Vec<InvalidParam> {
        let mut problems = Vec::new();
        let i16_range = i32::from(i16::MIN)..=i32::from(i16::MAX);
        for (key, value) in [
            ("centre", self.centre),
            ("min", self.min),
            ("max", self.max),
        ] {
            if !i16_range.contains(&value) {
                problems.push(InvalidParam::new(
                    key,
                    format!("must be an i16 value (-32768..=32767), got {value}"),
                ));
            }
        }
        if !(1..=32767).contains(&self.half_range) {
            problems.push(InvalidParam::new(
                "half_range",
                format!("must be in 1..=32767, got {}", self.half_range),
            ));
        }
        if self.min >= self.max {
            problems.push(InvalidParam::new(
                "min",
                format!("must be below max ({}), got {}", self.max, self.min),
            ));
        } else if !(self.min..=self.max).contains(&self.centre) {
            problems.push(InvalidParam::new(
                "centre",
                format!(
                    "must be within [min, max] = [{}, {}], got {}",
                    self.min, self.max, self.centre
                ),
            ));
        }
        problems
    }
}

fn invalid(field: &str, reason: String) -> InvalidParam {
    InvalidParam::new(format!("cia401.{field}"), reason)
}

/// The `[cia401]` problems of `config` (with `bus.profile = "cia401"`), dotted keys.
pub fn cia401_problems(config: &DaemonConfig) -> Vec<InvalidParam> {
    let c = &config.cia401;
    let mut problems = Vec::new();
    if c.master_node_id == config.bus.node_id {
        problems.push(invalid(
            "master_node_id",
            format!(
                "must differ from bus.node_id (the module's), both are {}",
                c.master_node_id.get()
            ),
        ));
    }
    let period_ms = f64::from(config.loop_.period_us) / 1000.0;
    if !(1..=500).contains(&c.master_heartbeat_ms) {
        problems.push(invalid(
            "master_heartbeat_ms",
            format!("must be in 1..=500, got {}", c.master_heartbeat_ms),
        ));
    } else if f64::from(c.master_heartbeat_ms) < period_ms {
        problems.push(invalid(
            "master_heartbeat_ms",
            format!(
                "must be at least one loop period ({period_ms} ms; it is sent from the write \
                 phase), got {}",
                c.master_heartbeat_ms
            ),
        ));
    }
    if !(10..=1000).contains(&c.module_heartbeat_ms) {
        problems.push(invalid(
            "module_heartbeat_ms",
            format!("must be in 10..=1000, got {}", c.module_heartbeat_ms),
        ));
    }
    let consumer = c.module_consumer_heartbeat_ms;
    let consumer_floor = 2 * u32::from(c.master_heartbeat_ms);
    if u32::from(consumer) < consumer_floor || consumer > MAX_CONSUMER_HEARTBEAT_MS {
        problems.push(invalid(
            "module_consumer_heartbeat_ms",
            format!(
                "must be in {consumer_floor}..={MAX_CONSUMER_HEARTBEAT_MS} (at least 2 x \
                 master_heartbeat_ms, and bounded: the module closes the valve this long after \
                 a master loss), got {consumer}"
            ),
        ));
    }
    let timeout = c.heartbeat_timeout_ms();
    if timeout <= u32::from(c.module_heartbeat_ms) || timeout > 10_000 {
        problems.push(invalid(
            "heartbeat_timeout_ms",
            format!(
                "must be above module_heartbeat_ms ({}) and at most 10000, got {timeout}",
                c.module_heartbeat_ms
            ),
        ));
    }
    match c.error_behaviour {
        0 | 2 => {}
        1 => problems.push(invalid(
            "error_behaviour",
            "1 (\"no change\") leaves the module operational, its output driven, after a \
             master loss; use 0 (pre-operational) or 2 (stopped)"
                .to_string(),
        )),
        other => problems.push(invalid(
            "error_behaviour",
            format!("must be 0 (pre-operational) or 2 (stopped), got {other}"),
        )),
    }
    let inputs = c.inputs.in_order();
    for (i, (key, sub)) in inputs.iter().enumerate() {
        if !(1..=254).contains(sub) {
            problems.push(invalid(
                &format!("inputs.{key}"),
                format!("must be a sub-index of 0x6401 in 1..=254, got {sub}"),
            ));
        } else if let Some((other, _)) = inputs[..i].iter().find(|(_, s)| s == sub) {
            problems.push(invalid(
                &format!("inputs.{key}"),
                format!("sub-index {sub} is already inputs.{other}"),
            ));
        }
    }
    if !(1..=254).contains(&c.valve_output) {
        problems.push(invalid(
            "valve_output",
            format!(
                "must be a sub-index of 0x6411 in 1..=254, got {}",
                c.valve_output
            ),
        ));
    }
    for (key, number) in [("tpdo", c.tpdo), ("rpdo", c.rpdo)] {
        if !(1..=512).contains(&number) {
            problems.push(invalid(key, format!("must be in 1..=512, got {number}")));
        }
    }
    let every = c.tpdo_transmission_type;
    if !(1..=240).contains(&every) {
        problems.push(invalid(
            "tpdo_transmission_type",
            format!("must be in 1..=240 (synchronous), got {every}"),
        ));
    } else if u32::from(every) > config.loop_.max_missed_samples {
        problems.push(invalid(
            "tpdo_transmission_type",
            format!(
                "a TPDO every {every} SYNCs misses {} samples in a row, more than \
                 loop.max_missed_samples ({})",
                every - 1,
                config.loop_.max_missed_samples
            ),
        ));
    }
    if !matches!(c.rpdo_transmission_type, 1..=240 | 254 | 255) {
        problems.push(invalid(
            "rpdo_transmission_type",
            format!(
                "must be 254 or 255 (on reception) or 1..=240 (at the next SYNC), got {}",
                c.rpdo_transmission_type
            ),
        ));
    }
    if !(10..=10_000).contains(&c.sdo_timeout_ms) {
        problems.push(invalid(
            "sdo_timeout_ms",
            format!("must be in 10..=10000, got {}", c.sdo_timeout_ms),
        ));
    }
    if !(100..=60_000).contains(&c.boot_timeout_ms) {
        problems.push(invalid(
            "boot_timeout_ms",
            format!("must be in 100..=60000, got {}", c.boot_timeout_ms),
        ));
    }
    let valve = &config.scaling.valve;
    if let Some(value) = c.valve_error_value {
        let off = (f64::from(value) - f64::from(valve.centre)).abs();
        if off > ERROR_VALUE_TOLERANCE * f64::from(valve.half_range) {
            problems.push(invalid(
                "valve_error_value",
                format!(
                    "must be the closed centre (scaling.valve.centre = {}, within 1 % of \
                     half_range): the module drives it after a master loss; got {value}",
                    valve.centre
                ),
            ));
        }
    }
    // the sensors arrive as i16 (0x6401): raw points outside it can never be read
    for (key, scale) in [
        ("position", &config.scaling.position),
        ("p1", &config.scaling.p1),
        ("p2", &config.scaling.p2),
        ("supply", &config.scaling.supply),
    ] {
        if let Some(raw) = scale
            .raw
            .iter()
            .find(|r| !(i64::from(i16::MIN)..=i64::from(i16::MAX)).contains(r))
        {
            problems.push(InvalidParam::new(
                format!("scaling.{key}.raw"),
                format!("the CiA 401 input is an i16: raw point {raw} is outside -32768..=32767"),
            ));
        }
    }
    problems
}

impl DaemonConfig {
    /// The raw error value written to 0x6444: `cia401.valve_error_value` or the centre.
    pub fn cia401_valve_error_value(&self) -> i32 {
        self.cia401
            .valve_error_value
            .unwrap_or(i32::from(self.scaling.valve.centre_raw()))
    }
}

#[cfg(test)]
#[path = "cia401_tests.rs"]
mod tests;
