//! Property tests of the request decoder: any bytes decode or fail cleanly, never panic, and
//! every valid request survives the byte round trip.

use proptest::prelude::*;
use shm_schema::command::COMMAND_REQUEST_SIZE;
use shm_schema::{CommandLimits, CommandRequest};

proptest! {
    #[test]
    fn arbitrary_bytes_never_panic(bytes in proptest::collection::vec(any::<u8>(), 0..100)) {
        if let Ok(request) = CommandRequest::from_bytes(&bytes) {
            prop_assert_eq!(bytes.len(), COMMAND_REQUEST_SIZE);
            prop_assert_eq!(&request.to_bytes()[..], &bytes[..]);
            if let Ok(command) = request.decode() {
                // Validation of any decoded command is total as well.
                let _ = command.validate(&CommandLimits::default());
                prop_assert_eq!(command.kind() as u32, request.kind);
            }
        }
    }

    #[test]
    fn structured_requests_round_trip(
        kind in 0u32..11, arg_code in 0u32..40, deadline_ns in any::<u64>(),
        values in proptest::array::uniform5(any::<f64>())
    ) {
        let request = CommandRequest { schema_version: shm_schema::SCHEMA_VERSION, kind, request_id: 9, arg_code, reserved: 0, deadline_ns, values };
        let back = CommandRequest::from_bytes(&request.to_bytes()).unwrap();
        prop_assert_eq!(back.to_bytes(), request.to_bytes());
        if let Ok(command) = back.decode() {
            let again = command.to_request(9);
            prop_assert_eq!(again.decode().unwrap(), command);
        }
    }
}
