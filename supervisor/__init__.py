"""Operator's supervisor: Textual TUI over the firmware's telemetry link."""
