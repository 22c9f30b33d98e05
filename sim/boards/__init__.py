"""The generated firmware run against the rig model: a board without the board.

emulator: batch, all in C (one cffi call per run; the firmware library through
generator.codegen.hostlib); realtime: the same paced to the wall clock at 2 kHz behind a pty or a
loopback TCP socket carrying the board's UART bytes; pil: the Cortex-M4F build on QEMU's
mps2-an386, the rig on the host; ptylink: the pty helper both real-time boards share.
"""
