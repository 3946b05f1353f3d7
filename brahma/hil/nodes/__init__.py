"""The rig's processes, each started from its plan: the target, the controller node, the
device node."""
