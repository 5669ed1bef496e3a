//! Multi-process integration tests: closed loop over UDP and vcan, fault injection.
