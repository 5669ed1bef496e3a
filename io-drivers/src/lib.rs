//! CAN transports (SocketCAN, cannelloni), the DAQ protocol codec (pneuma-daq.dbc), E2E checks and sensor scaling.
