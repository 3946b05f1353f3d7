"""The real-time executive: periodic tasks, timing statistics, parameter server, taps, trace."""
