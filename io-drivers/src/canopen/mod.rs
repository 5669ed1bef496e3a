//! CANopen CiA 301 services and the CiA 401 generic I/O profile, for standard CAN I/O modules
//! (docs/cia401.md): the SDO protocol (codec, a blocking client for start-up and tools, a
//! server for the emulator), PDO mappings with their field codec, and the objects of CiA 401.
//!
//! One job per file:
//! - [`sdo`]: SDO frames (CiA 301 7.2.4): command specifiers, expedited and segmented
//!   transfer frames, abort codes with their text. Pure.
//! - [`od`]: [`ObjectDictionary`], the trait an SDO server serves (index, sub -> bytes).
//! - [`sdo_server`]: [`SdoServer`], the server side of expedited and segmented transfers over
//!   an [`ObjectDictionary`]. Pure (frame in, frame out).
//! - [`sdo_client`]: [`SdoClient`], a blocking client over a [`crate::Bus`] with a timeout;
//!   never on the RT path (start-up and tools only).
//! - [`pdo`]: [`PdoMapping`] (up to 8 mapped objects, 64 bits), [`PdoField`] (where one
//!   object sits in a PDO's bytes), and the SDO writes that configure a PDO.
//! - [`objects`]: the CiA 301 and CiA 401 object indices pneuma uses.
//! - [`traffic`]: [`Cia301Frame`], any frame of a CiA 301 network classified by its COB-ID,
//!   and the one-line texts of frames for tools (`pneuma-can dump --profile cia401`).

pub mod objects;
pub mod od;
pub mod pdo;
pub mod sdo;
pub mod sdo_client;
pub mod sdo_server;
pub mod traffic;

pub use od::ObjectDictionary;
pub use pdo::{MappedObject, PdoDirection, PdoField, PdoMapping, PdoMappingError, SdoWrite};
pub use sdo::{SdoAbortCode, COB_SDO_RX_BASE, COB_SDO_TX_BASE};
pub use sdo_client::{SdoClient, SdoError};
pub use sdo_server::SdoServer;
pub use traffic::Cia301Frame;
