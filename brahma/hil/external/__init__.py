"""External Mode (docs/external_mode.md): the protocol, the server on a running loop, and the
target's run control."""
