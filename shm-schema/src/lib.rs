//! iceoryx2 payload types and service names of pneuma, versioned; shared by every process.
