"""Suite -> C tree: the flat firmware model, the templates' render, the compilers and the host
library loader.

The wire format the C link code is rendered from lives in generator.core.wire (the one source: the
templates, the emulator, PIL and the supervisor all take it from there, so the supervisor needs
none of the code generator).  Imports generator.core (and generator.design for
plug-ins made for another number of samples per revolution); never the plant side.
"""
