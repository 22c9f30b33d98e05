"""Building a rendered firmware tree and measuring it: the one compile path, the one size parser.

Every build of generated C goes through compile_shared (the host library of the tests, the
emulator's library with the rig, sim/boards/emulator.py), make() below (a rendered tree's own Makefile:
the board images, the demo) or the callgrind driver below; sizes are read by size_of only (the
bench, the demo, the perf test).  Built host libraries are artefacts of the store
(generator.core.store): stored_host_library.
"""
from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

from generator.core.errors import InputError, NumericalError
from generator.core import wire as protocol

# the warnings every generated file compiles clean under (the Makefile renders the same list)
WARN = ["-Wall", "-Wextra", "-Wpedantic", "-Wconversion", "-Wdouble-promotion", "-Wshadow", "-Werror"]
FIRMWARE_FLAGS = ["-std=c99", "-O2", *WARN]


class FirmwareBuildError(NumericalError):
    """A compiler is missing or rejected the generated code."""


def compile_shared(jobs, out: Path, cc: str = "gcc", includes=(), link_flags=("-lm",)) -> Path:
    """Compile each (source, flags) of `jobs` to an object next to `out`, link them into the shared
    object `out`; a compiler error is a FirmwareBuildError naming the file."""
    if shutil.which(cc) is None:
        raise FirmwareBuildError(f"C compiler {cc!r} not found")
    out = Path(out)
    inc = [a for d in includes for a in ("-I", str(d))]
    objs = []
    for src, flags in jobs:
        src = Path(src)
        obj = out.parent / (src.stem + ".o")
        proc = subprocess.run([cc, *flags, "-fPIC", *inc, "-c", str(src), "-o", str(obj)],
                              capture_output=True, text=True)
        if proc.returncode != 0:
            raise FirmwareBuildError(f"compiling {src.name} failed:\n{proc.stderr.strip()}")
        objs.append(str(obj))
    proc = subprocess.run([cc, "-shared", *objs, "-o", str(out), *link_flags], capture_output=True, text=True)
    if proc.returncode != 0:
        raise FirmwareBuildError(f"linking {out.name} failed:\n{proc.stderr.strip()}")
    return out


def firmware_jobs(tree: Path, files, extra: list[str] | None = None) -> list:
    """(source, flags) of generated files: the firmware's own flags (warnings are errors)."""
    return [(Path(tree) / f, [*FIRMWARE_FLAGS, *(extra or [])]) for f in files]


def build_host_library(model: dict, out_dir, target: str = "host", config: dict | None = None,
                       extra_flags: list[str] | None = None) -> Path:
    """Render `target` (host or generic-f32) into out_dir and compile libhc_sim.so there."""
    from .render import CORE_C, render
    if target not in ("host", "generic-f32"):
        raise InputError("only host and generic-f32 trees carry the simulation HAL")
    out = Path(out_dir)
    render(model, target, out, config)
    return compile_shared(firmware_jobs(out, CORE_C + ["hc_hal_sim.c"], extra_flags), out / "libhc_sim.so",
                          includes=(out,), link_flags=("-lm", *(extra_flags or [])))


def make(tree, goal=(), cc: str | None = None, what: str = "") -> None:
    """Run a rendered tree's own Makefile (`make -s -C tree [CC=cc] goal...`); a missing `make`
    or a failed build is a FirmwareBuildError naming `what` (default: the tree)."""
    if shutil.which("make") is None:
        raise FirmwareBuildError("make not found (apt-get install make)")
    cmd = ["make", "-s", "-C", str(tree), *([f"CC={cc}"] if cc else []), *goal]
    proc = subprocess.run(cmd, capture_output=True, text=True)
    if proc.returncode != 0:
        raise FirmwareBuildError(f"building {what or tree} failed:\n{(proc.stdout + proc.stderr).strip()[-2000:]}")


def stored_host_library(model: dict, target: str = "host", config: dict | None = None,
                        extra_flags: list[str] | None = None) -> Path:
    """build_host_library as an artefact of the store (kind "hostlib"), keyed by the model, target,
    configuration, flags and the source digest of the generator: made once for every process."""
    from generator.core import store
    key = store.digest("hostlib", model, target, config or {}, extra_flags or [],
                       store.source_digest("generator.codegen.render"))
    entry = store.make("hostlib", key, lambda tmp: build_host_library(model, tmp, target, config, extra_flags),
                       {"target": target, "config": config or {}, "suite_hash": model.get("suite_hash")})
    return entry.path / "libhc_sim.so"


def size_of(path: Path, tool: str) -> dict:
    """`size` of an image or archive (an archive's objects summed): text, data, bss, flash
    (text + data) and ram (data + bss) in bytes, and the tool's warnings."""
    proc = subprocess.run([tool, str(path)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise FirmwareBuildError(f"{tool} {path}: {proc.stderr.strip()}")
    rows = [line.split() for line in proc.stdout.splitlines()[1:] if line.strip()]
    text, data, bss = (sum(int(r[i]) for r in rows) for i in range(3))
    return {"text": text, "data": data, "bss": bss, "flash": text + data, "ram": data + bss,
            "warnings": proc.stderr.strip()}


def arm_size(model: dict, work_dir) -> dict | None:
    """Build the cortex-m4f image with make and return {'text','data','bss','flash','ram'}; None if no toolchain."""
    from .render import render
    if shutil.which("arm-none-eabi-gcc") is None or shutil.which("make") is None:
        return None
    work = Path(work_dir)
    render(model, "cortex-m4f", work)
    make(work, ["hc.elf"], what="the cortex-m4f image")
    return size_of(work / "hc.elf", "arm-none-eabi-size")


def callgrind_instructions(model: dict, work_dir, plugins: bool = True, steps: int = 400) -> float | None:
    """Mean instructions of one hc_step() on the host build, via valgrind callgrind; None if no valgrind.

    A tiny driver runs `steps` ticks at 600 r/min; only hc_step (with callees) is counted
    (--toggle-collect), so telemetry packing and the link (background context) are excluded.
    Feedback only: a set_plugins(0) command before the first tick, fade of one tick.
    """
    from .render import CORE_C, render
    if shutil.which("valgrind") is None or shutil.which("gcc") is None:
        return None
    work = Path(work_dir)
    render(model, "host", work, {"fade_ticks": 1})
    frame = protocol.encode_set_plugins(1, plugins, plugins)
    (work / "cg_main.c").write_text(
        "/* callgrind driver (not generated firmware) */\n#include <stdint.h>\n#include \"hc_ctrl.h\"\n"
        "static hc_t fw;\nint main(void)\n{\n"
        "    static const uint8_t f[] = {" + ", ".join(f"{b}u" for b in frame) + "};\n"
        f"    uint32_t k;\n    hc_init(&fw);\n    hc_rx_bytes(&fw, f, sizeof f);\n"
        f"    for (k = 0u; k < {steps}u; k++) {{\n"
        "        (void)hc_step(&fw, (int32_t)(k % 7u), (k * 64u) % 12800u);\n    }\n"
        "    return 0;\n}\n")
    exe = work / "cg_main"
    srcs = [str(work / f) for f in CORE_C + ["hc_hal_sim.c", "cg_main.c"]]
    proc = subprocess.run(["gcc", "-std=c99", "-O2", "-g", *srcs, "-o", str(exe), "-lm"],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        raise FirmwareBuildError(proc.stderr)
    out = work / "callgrind.out"
    proc = subprocess.run(["valgrind", "--tool=callgrind", f"--callgrind-out-file={out}",
                           "--toggle-collect=hc_step", str(exe)], capture_output=True, text=True)
    if proc.returncode != 0:
        raise FirmwareBuildError(proc.stderr)
    text = out.read_text()
    m = re.search(r"^summary:\s+(\d+)", text, re.M) or re.search(r"^totals:\s+(\d+)", text, re.M)
    return int(m.group(1)) / steps
