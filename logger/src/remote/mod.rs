//! The axis over zenoh, the client side (docs/remote.md): the wire layout the bridge publishes
//! ([`wire`]), opening a session ([`session`]), one key's subscription with its gaps
//! ([`inbox`]) and `record --remote` ([`record`]).

pub mod inbox;
pub mod record;
pub mod session;
pub mod wire;

/// Whether `error` means the remote axis is unavailable (exit 3): nothing arrived, or no
/// session could be opened to the endpoint.
pub fn is_unavailable(error: &anyhow::Error) -> bool {
    error.downcast_ref::<record::NoMessages>().is_some()
        || matches!(
            error.downcast_ref::<session::SessionError>(),
            Some(session::SessionError::Open(_))
        )
}

/// Whether `error` is a usage error of the remote options (exit 2): an endpoint, site or axis
/// name that zenoh's config or the key layout refuses.
pub fn is_bad_input(error: &anyhow::Error) -> bool {
    error.downcast_ref::<wire::BadName>().is_some()
        || matches!(
            error.downcast_ref::<session::SessionError>(),
            Some(session::SessionError::Config { .. })
        )
}
