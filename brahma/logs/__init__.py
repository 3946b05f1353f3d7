"""Run logs in MCAP, their readers and exporters."""
