"""Formats and vocabulary every stage shares; imports nothing else of the project.

The one-way flow is FRF file -> suite JSON -> C tree -> emulator -> supervisor.  This package
holds what crosses those arrows: the errors (InputError: exit 2, NumericalError: exit 1), the
time base (the 0.5 ms tick), the FRF set and its CSV/UFF58 files (the design's input), the suite
file (schema, hash, load/write), the cam, the paper's metrics and numbers, the progress line, and
the wire format between board and supervisor (wire: message tables, framing, CRC, decoder).
Every other package may import it; it imports none of them.
"""
