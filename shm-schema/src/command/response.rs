//! The daemon's answer to one request: [`CommandResponse`], accepted or rejected with a reason.

use iceoryx2::prelude::ZeroCopySend;
use serde::{Deserialize, Serialize};

use super::{RejectReason, Rejection};
use crate::names::SCHEMA_VERSION;
use crate::state::MachineState;
use crate::text::FixedText;

/// The daemon's answer to one request.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, ZeroCopySend, Serialize, Deserialize)]
#[type_name("pneuma.CommandResponse.v1")]
pub struct CommandResponse {
    /// [`SCHEMA_VERSION`] of the daemon.
    pub schema_version: u32,
    /// 1 accepted, 0 rejected.
    pub accepted: u32,
    /// The request's `request_id`.
    pub request_id: u64,
    /// [`RejectReason`] code (0 when accepted).
    pub reason: u32,
    /// [`crate::MachineState`] code after handling the request.
    pub machine_state: u32,
    /// Explanation (rejections) or confirmation (accepts).
    pub text: FixedText,
}

impl CommandResponse {
    /// An acceptance of request `request_id`.
    pub fn accepted(request_id: u64, state: MachineState, text: &str) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            accepted: 1,
            request_id,
            reason: RejectReason::None as u32,
            machine_state: state as u32,
            text: FixedText::new(text),
        }
    }

    /// A rejection of request `request_id`.
    pub fn rejected(request_id: u64, state: MachineState, rejection: &Rejection) -> Self {
        Self {
            schema_version: SCHEMA_VERSION,
            accepted: 0,
            request_id,
            reason: rejection.reason as u32,
            machine_state: state as u32,
            text: FixedText::new(&rejection.text),
        }
    }

    /// Whether the command was accepted.
    pub fn is_accepted(&self) -> bool {
        self.accepted == 1
    }

    /// The decoded reason (`None` for an unknown code).
    pub fn reject_reason(&self) -> Option<RejectReason> {
        RejectReason::from_code(self.reason)
    }
}
