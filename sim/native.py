"""Build the rig's C core once per source version and load it with cffi (ABI mode).

The shared object is an artefact of the store (generator.core.store, kind "native"), keyed by a
hash of the sources, headers, flags and compiler, and published atomically so that parallel
workers never load a half-written file.
"""
from __future__ import annotations

import os
import shutil
import subprocess
from functools import lru_cache
from pathlib import Path

import cffi
from generator.core.errors import NumericalError

CSRC = Path(__file__).with_name("csrc")
CFLAGS = ["-std=c99", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror"]


class NativeBuildError(NumericalError):
    """The C compiler is missing or rejected the rig sources."""


def header_cdef(header: Path) -> str:
    """The header as cffi cdef text: preprocessor lines and comments removed (the one parser,
    generator.codegen.hostlib.header_cdef, which reads the firmware's headers too)."""
    from generator.codegen.hostlib import header_cdef as cdef_of_text
    return cdef_of_text(header.read_text())


def compiler() -> str:
    cc = os.environ.get("CC", "gcc")
    if shutil.which(cc) is None:
        raise NativeBuildError(f"C compiler '{cc}' not found: install gcc (apt-get install gcc)")
    return cc


def build_shared(sources: list[Path], name: str, extra_flags: list[str] | None = None) -> Path:
    """Compile sources into a shared object of the store and return its path."""
    from generator.core import store
    flags = CFLAGS + (extra_flags or [])
    cc = compiler()
    files = [*sources, *sorted(CSRC.glob("*.h"))]
    key = store.digest("native", name, cc, flags, [p.name for p in files], *[p.read_bytes() for p in files])

    def build(tmp: Path) -> None:
        cmd = [cc, *flags, "-I", str(CSRC), *map(str, sources), "-o", str(tmp / f"lib{name}.so"), "-lm"]
        proc = subprocess.run(cmd, capture_output=True, text=True)
        if proc.returncode != 0:
            raise NativeBuildError(f"compiling {name} failed:\n{proc.stderr.strip()}")
    return store.make("native", key, build, {"name": name, "flags": flags}).path / f"lib{name}.so"


@lru_cache(maxsize=1)
def rig_lib():
    """(ffi, lib) for the rig model."""
    ffi = cffi.FFI()
    ffi.cdef(header_cdef(CSRC / "rig.h"))
    lib = ffi.dlopen(str(build_shared([CSRC / "rig.c"], "hcrig")))
    return ffi, lib
