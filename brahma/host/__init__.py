"""The host side: command-line interface, dashboard, Python client."""
