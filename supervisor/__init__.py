"""Operator's supervisor: Textual TUI over the firmware's telemetry link.

The last stage of the flow: it reads telemetry bytes (generator.core.wire) and, for names
and a hash check, suite files (generator.core.suitefile); it imports no design code, no sim and
no python-control (import contracts in pyproject.toml).
"""
