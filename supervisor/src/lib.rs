//! pneuma-supervisor: operator TUI and one-shot commands over shm.
