"""Integrators (fixed step and BDF), the scenario runner and metrics."""
