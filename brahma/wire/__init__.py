"""The link between nodes: message schema and codec, the Zenoh link, its statistics and fault
injection (docs/link.md)."""
