"""The rig: nodes, the network link and its schema, hybrid coupling, sim-vs-real comparison."""
