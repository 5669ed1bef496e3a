//! pneumad: the control loop (generic over I/O and clock), state machine, config, safety, shm and systemd glue.
