"""BRAHMA: a hardware-in-the-loop framework for robotic hands (reference model: the BRAHMA hand)."""

__version__ = "0.1.0"
