//! The simulated plant (pneumatics + LuGre + valve + sensors + faults) and the pneuma-plant DAQ emulator.
