"""DAQ drivers: the simulated rig and the vendor adapters (imported only inside them)."""
