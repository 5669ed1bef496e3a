//! Object indices of CiA 301 (communication) and CiA 401 (generic I/O) that pneuma reads or
//! writes. Values and meaning: docs/cia401.md.

/// 0x1000 device type, u32: low 16 bits the profile (401 = 0x0191), bits 16..=19 the
/// function (bit 16 digital input, 17 digital output, 18 analog input, 19 analog output).
pub const DEVICE_TYPE: u16 = 0x1000;
/// CiA 401's profile number in the low 16 bits of [`DEVICE_TYPE`].
pub const PROFILE_CIA401: u16 = 0x0191;
/// Bit of [`DEVICE_TYPE`] for analog inputs.
pub const DEVICE_TYPE_ANALOG_INPUT: u32 = 1 << 18;
/// Bit of [`DEVICE_TYPE`] for analog outputs.
pub const DEVICE_TYPE_ANALOG_OUTPUT: u32 = 1 << 19;
/// 0x1001 error register, u8.
pub const ERROR_REGISTER: u16 = 0x1001;
/// 0x1008 manufacturer device name, visible string.
pub const DEVICE_NAME: u16 = 0x1008;
/// 0x1016 consumer heartbeat time, sub n u32: node id << 16 | time in ms.
pub const CONSUMER_HEARTBEAT_TIME: u16 = 0x1016;
/// 0x1017 producer heartbeat time, u16 ms (0 = off).
pub const PRODUCER_HEARTBEAT_TIME: u16 = 0x1017;
/// 0x1018 identity: sub 1 vendor id, 2 product code, 3 revision, 4 serial (u32 each).
pub const IDENTITY: u16 = 0x1018;
/// 0x1029 error behaviour, sub 1 communication error, u8: 0 pre-operational (from
/// operational), 1 no change, 2 stopped.
pub const ERROR_BEHAVIOUR: u16 = 0x1029;
/// 0x1400 + n: RPDO n+1 communication parameter (sub 1 COB-ID, sub 2 transmission type).
pub const RPDO_COMMUNICATION_BASE: u16 = 0x1400;
/// 0x1600 + n: RPDO n+1 mapping.
pub const RPDO_MAPPING_BASE: u16 = 0x1600;
/// 0x1800 + n: TPDO n+1 communication parameter (sub 1 COB-ID, sub 2 transmission type).
pub const TPDO_COMMUNICATION_BASE: u16 = 0x1800;
/// 0x1A00 + n: TPDO n+1 mapping.
pub const TPDO_MAPPING_BASE: u16 = 0x1A00;
/// Bit 31 of a PDO's COB-ID (sub 1): set = PDO not valid (disabled).
pub const PDO_COB_ID_INVALID: u32 = 1 << 31;
/// 0x6401 sub 1..n: analog input 16 bit, i16, read only.
pub const ANALOG_INPUT_16: u16 = 0x6401;
/// 0x6411 sub 1..n: analog output 16 bit, i16.
pub const ANALOG_OUTPUT_16: u16 = 0x6411;
/// 0x6443 sub 1..n: analog output error mode, u8 (1 = go to the error value on a
/// communication error, 0 = keep the last value).
pub const ANALOG_OUTPUT_ERROR_MODE: u16 = 0x6443;
/// 0x6444 sub 1..n: analog output error value, i32 (the output's raw value on an error).
pub const ANALOG_OUTPUT_ERROR_VALUE: u16 = 0x6444;
/// EMCY error code: heartbeat (life guard) error of a consumed node (CiA 301 0x8130).
pub const EMCY_HEARTBEAT: u16 = 0x8130;
