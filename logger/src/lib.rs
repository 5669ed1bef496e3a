//! pneuma-logger: records pneuma's shm streams to MCAP, exports CSV, plots.
