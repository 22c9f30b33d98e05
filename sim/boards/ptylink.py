"""A board's serial link as a pty at a fixed path: the one helper of the real-time emulator
(sim/boards/realtime.py, its own pty) and the QEMU board (sim/boards/pil.py, the pty QEMU opened).

Both hold the slave side open themselves, raw (no echo, no newline translation), so that a client
closing it does not end the link, and may publish it at a fixed symlink (`--port PATH`) so that a
restarted board comes back where the supervisor looks for it.
"""
from __future__ import annotations

import os
import tty

from generator.core.errors import InputError


def hold_slave(path: str) -> int:
    """Open the pty slave at path raw and non-blocking; returns its descriptor."""
    fd = os.open(path, os.O_RDWR | os.O_NOCTTY | os.O_NONBLOCK)
    tty.setraw(fd)
    return fd


def place_symlink(target: str, link: str | None) -> str | None:
    """Publish the pty `target` at `link` (replacing an old symlink there; a file that is not a
    symlink is an InputError); returns link.  None: nothing to publish."""
    if not link:
        return None
    if os.path.lexists(link):
        if not os.path.islink(link):
            raise InputError(f"--port {link}: exists and is not a symlink; will not replace it")
        os.unlink(link)
    os.symlink(target, link)
    return link


def remove_symlink(link: str | None) -> None:
    """Take a published link down again (only if it is still a symlink)."""
    if link and os.path.islink(link):
        os.unlink(link)
