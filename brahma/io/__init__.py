"""The driver interface (lifecycle) and its backends: simulated thesis boards, real devices."""
