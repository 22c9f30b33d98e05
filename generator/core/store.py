"""The artefact store: every stage's output keyed by the digests of its inputs, under one root.

One root (`root()`): $HYDRACAM_CACHE if set, else build/cache of the checkout (or
~/.cache/hydracam when the checkout is not writable).  An entry is a folder
`<root>/<kind>/<key>/` holding the stage's files and MANIFEST.json (each file's SHA-256 and a
description of the inputs).  The key is the digest of everything the output depends on: the
input files' bytes or values, seeds, amplitudes, the cam, the suite, and the source digest of the
project code that makes it (`source_digest`: the stage's module and every project module it
imports, with the C sources and templates they read), so an edit to that code makes a new entry
and never reuses a stale one.

Writes are atomic: an entry is built in a temporary folder beside its final place and renamed
into it; a process killed half-way leaves only a dot-folder that no lookup reads (`sweep` removes
old ones).  Two processes making the same entry take a file lock, so the second waits and reuses
the first one's output (pytest-xdist workers share one design this way).  A lookup checks every
file against the manifest; an entry that fails (truncated, edited, missing file) is removed and
made again.  HYDRACAM_REUSE=0 makes every stage again (and replaces its entry).

Typical use::

    entry = store.make("suite", store.digest(frf_digest, seed, src), build)   # build(tmp_dir)
    doc = json.loads((entry.path / "suite.json").read_text())
    if entry.reused: print(f"design: reused {entry.path}")
"""
from __future__ import annotations

import ast
import fcntl
import functools
import hashlib
import json
import os
import shutil
import tempfile
import time
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

PROJECT = Path(__file__).resolve().parents[2]
ENV = "HYDRACAM_CACHE"
REUSE_ENV = "HYDRACAM_REUSE"
MANIFEST = "MANIFEST.json"
SCHEMA = "hydracam-store/1"
PACKAGES = ("generator", "sim", "supervisor")
# data a module reads at run time besides its Python source (part of its source digest)
DATA = {"sim.native": ("sim/csrc", ("*.c", "*.h")),
        "generator.codegen.render": ("firmware_templates", ("*",)),
        "sim.rigparams": ("sim/rigs", ("*.toml",))}


def root() -> Path:
    """The one cache root: $HYDRACAM_CACHE, else build/cache in the checkout, else ~/.cache/hydracam."""
    env = os.environ.get(ENV)
    if env:
        path = Path(env)
        path.mkdir(parents=True, exist_ok=True)
        return path
    path = PROJECT / "build" / "cache"
    try:
        path.mkdir(parents=True, exist_ok=True)
        if os.access(path, os.W_OK):
            return path
    except OSError:
        pass
    path = Path.home() / ".cache" / "hydracam"
    path.mkdir(parents=True, exist_ok=True)
    return path


def kind_dir(kind: str) -> Path:
    path = root() / kind
    path.mkdir(parents=True, exist_ok=True)
    return path


# --- digests ------------------------------------------------------------------------------------
def _feed(h, part) -> None:
    """Feed one key part to the hash, unambiguously (type tag, length, bytes)."""
    import numpy as np
    if isinstance(part, np.ndarray):
        a = np.ascontiguousarray(part)
        blob = f"nd:{a.dtype.str}:{a.shape}:".encode() + a.tobytes()
    elif isinstance(part, (bytes, bytearray, memoryview)):
        blob = b"b:" + bytes(part)
    elif isinstance(part, Path):
        blob = b"f:" + part.read_bytes()
    else:
        blob = b"j:" + json.dumps(part, sort_keys=True, default=_json_default).encode()
    h.update(len(blob).to_bytes(8, "little") + blob)


def _json_default(x):
    import numpy as np
    if isinstance(x, np.ndarray):
        return {"nd": x.dtype.str, "shape": list(x.shape), "data": x.tolist()}
    if isinstance(x, (np.floating, np.integer)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, (set, frozenset)):
        return sorted(x, key=repr)      # a set's order follows PYTHONHASHSEED: the key must not
    if isinstance(x, tuple):
        return list(x)
    raise TypeError(f"cannot digest a {type(x).__name__}")


def _plain(x):
    """JSON for a stored value: arrays as lists, numpy scalars as numbers, tuples as lists."""
    import numpy as np
    if isinstance(x, np.ndarray):
        return x.tolist()
    if isinstance(x, (np.floating, np.integer, np.bool_)):
        return x.item()
    if isinstance(x, Path):
        return str(x)
    if isinstance(x, (tuple, set, frozenset)):
        return list(x)
    raise TypeError(f"cannot store a {type(x).__name__} as JSON")


def digest(*parts) -> str:
    """SHA-256 (hex, 32 digits) of the parts: arrays by dtype, shape and bytes, bytes as they are,
    a Path by its file's bytes, anything else as canonical JSON."""
    h = hashlib.sha256()
    for p in parts:
        _feed(h, p)
    return h.hexdigest()[:32]


def file_digest(path) -> str:
    return hashlib.sha256(Path(path).read_bytes()).hexdigest()


def _module_file(name: str) -> Path | None:
    rel = Path(*name.split("."))
    for cand in (PROJECT / rel.with_suffix(".py"), PROJECT / rel / "__init__.py"):
        if cand.is_file():
            return cand
    return None


@functools.lru_cache(maxsize=None)
def _imports(name: str, path: Path) -> frozenset[str]:
    """Project modules a module imports anywhere in its body (lazy imports in functions too);
    parsed once per process, as source_digest is computed once (each closure reparsed the files it
    shares with the others: 290 parses, 2.7 s of CPU, in one `make check` worker)."""
    tree = ast.parse(path.read_bytes(), str(path))
    package = name if path.name == "__init__.py" else name.rpartition(".")[0]
    out: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            out.update(a.name for a in node.names)
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                parts = package.split(".")
                up = parts[:len(parts) - node.level + 1]
                base = ".".join(up + ([base] if base else []))
            out.add(base)
            out.update(f"{base}.{a.name}" for a in node.names)      # `from pkg import module`
    found = set()
    for mod in out:
        if mod.split(".")[0] in PACKAGES:
            parts = mod.split(".")
            for i in range(1, len(parts) + 1):                       # the packages on the way too
                found.add(".".join(parts[:i]))
    return frozenset(m for m in found if _module_file(m) is not None)


@functools.lru_cache(maxsize=None)
def module_closure(*modules: str) -> tuple[str, ...]:
    """The modules and every project module they import, transitively (sorted)."""
    seen: set[str] = set()
    todo = list(modules)
    while todo:
        m = todo.pop()
        if m in seen:
            continue
        path = _module_file(m)
        if path is None:
            raise ValueError(f"no project module {m!r}")
        seen.add(m)
        todo.extend(_imports(m, path) - seen)
    return tuple(sorted(seen))


@functools.lru_cache(maxsize=None)
def source_digest(*modules: str) -> str:
    """Digest of the code that makes an artefact: the modules, the project modules they import
    (transitively) and the data files those read (C sources, templates, rig files)."""
    h = hashlib.sha256()
    for m in module_closure(*modules):
        if m == __name__:
            continue                        # the store itself makes no artefact's content
        path = _module_file(m)
        _feed(h, m)
        _feed(h, path.read_bytes())
        if m in DATA:
            folder, globs = DATA[m]
            for p in sorted({q for g in globs for q in (PROJECT / folder).glob(g) if q.is_file()}):
                _feed(h, p.name)
                _feed(h, p.read_bytes())
    return h.hexdigest()[:32]


# --- entries ------------------------------------------------------------------------------------
@dataclass(frozen=True)
class Entry:
    kind: str
    key: str
    path: Path
    reused: bool                    # True: found valid in the store; False: made by this call

    def file(self, name: str) -> Path:
        return self.path / name

    def note(self, what: str) -> str:
        """One line for the user: 'reused <what> from <path>' or 'made <what> in <path>'."""
        return f"{'reused' if self.reused else 'made'} {what} ({self.path})"


_RECORDERS: list[list] = []


@contextmanager
def record():
    """Collect the entries this process reuses or makes inside the block (a list of Entry), for a
    command that reports one line per stage (`hydracam demo`); while a recorder listens, the
    stages print no reuse line of their own (see quiet())."""
    seen: list = []
    _RECORDERS.append(seen)
    try:
        yield seen
    finally:
        _RECORDERS.remove(seen)


def quiet() -> bool:
    """True when a recorder reports reuse for the stages (they print none themselves)."""
    return bool(_RECORDERS)


def _note(entry: Entry) -> Entry:
    for r in _RECORDERS:
        r.append(entry)
    return entry


def noted(kind: str, key: str, reused: bool) -> Entry:
    """The entry kind/key that a worker process of this one made or reused (a process pool's
    make()), recorded here as if this process had (its recorders never see the worker's)."""
    return _note(Entry(kind, key, kind_dir(kind) / key, reused))


def summary(entries) -> str:
    """'reused 6 (frf) ...' / 'made ...': what a stage took from the store, for one line."""
    used = [e for e in entries if e.reused]
    made = [e for e in entries if not e.reused]
    parts = []
    if used:
        kinds = sorted({e.kind for e in used})
        parts.append(f"reused {len(used)} stored {'/'.join(kinds)} artefact{'s' if len(used) > 1 else ''}")
    if made:
        parts.append(f"made {len(made)}")
    return ", ".join(parts) + (f" ({root()})" if parts else "")


def _remove(path: Path) -> None:
    """Take an entry out of the store: renamed away first, so no reader sees it half-deleted."""
    grave = path.with_name(f".dead-{path.name}-{os.getpid()}-{time.monotonic_ns()}")
    try:
        os.rename(path, grave)
    except OSError:
        return
    shutil.rmtree(grave, ignore_errors=True)


def verify(path: Path) -> bool:
    """True when every file the manifest lists is present with its digest (and nothing is missing)."""
    try:
        man = json.loads((path / MANIFEST).read_text())
        files = man["files"]
    except (OSError, ValueError, KeyError, TypeError):
        return False
    if man.get("schema") != SCHEMA or not files:
        return False
    for name, sha in files.items():
        p = path / name
        if not p.is_file() or file_digest(p) != sha:
            return False
    return True


def lookup(kind: str, key: str) -> Entry | None:
    """The valid entry, or None; an entry that fails its manifest is removed (it will be remade)."""
    path = kind_dir(kind) / key
    if not path.exists():
        return None
    if verify(path):                        # every file hashed again: a few ms for a library
        return _note(Entry(kind, key, path, True))
    _remove(path)
    return None


@contextmanager
def _lock(kind: str, key: str):
    with open(kind_dir(kind) / f".{key}.lock", "a+b") as fh:
        fcntl.flock(fh, fcntl.LOCK_EX)
        try:
            yield
        finally:
            fcntl.flock(fh, fcntl.LOCK_UN)


def _publish(tmp: Path, final: Path, inputs: dict | None) -> None:
    files = {str(p.relative_to(tmp)): file_digest(p) for p in sorted(tmp.rglob("*"))
             if p.is_file() and p.name != MANIFEST}
    if not files:
        raise ValueError(f"store: the stage wrote nothing into {tmp}")
    man = {"schema": SCHEMA, "files": files, "inputs": inputs or {}}
    (tmp / MANIFEST).write_text(json.dumps(man, indent=1, sort_keys=True, default=_json_default))
    if final.exists():
        _remove(final)                      # invalid (lookup said so under the lock), or replaced
    os.rename(tmp, final)


def reuse_enabled() -> bool:
    """False when $HYDRACAM_REUSE is 0: every stage is made again (and its entry replaced)."""
    return os.environ.get(REUSE_ENV, "1").strip() != "0"


def make(kind: str, key: str, build, inputs: dict | None = None, reuse: bool = True) -> Entry:
    """The entry kind/key: reused when valid, else made by build(folder) (which writes the files
    into the empty folder it is given) and published atomically.  Safe across processes.

    reuse=False (or HYDRACAM_REUSE=0) makes it again and replaces the stored entry: for the
    checks that a stage gives the same output twice, and for timing a stage."""
    reuse = reuse and reuse_enabled()
    hit = lookup(kind, key) if reuse else None
    if hit is not None:
        return hit
    with _lock(kind, key):
        hit = lookup(kind, key) if reuse else None     # made by another process while this one waited
        if hit is not None:
            return hit
        tmp = Path(tempfile.mkdtemp(dir=kind_dir(kind), prefix=f".tmp-{key}-"))
        try:
            build(tmp)
            _publish(tmp, kind_dir(kind) / key, inputs)
        except BaseException:
            shutil.rmtree(tmp, ignore_errors=True)
            raise
    return _note(Entry(kind, key, kind_dir(kind) / key, False))


def make_json(kind: str, key: str, compute, inputs: dict | None = None, name: str = "value.json",
              reuse: bool = True):
    """(value, entry) of a JSON artefact: compute() when the store has none valid."""
    def build(tmp: Path) -> None:
        (tmp / name).write_text(json.dumps(compute(), sort_keys=True, default=_plain))
    entry = make(kind, key, build, inputs, reuse)
    return json.loads((entry.path / name).read_text()), entry


def sweep(max_age_s: float = 3600.0) -> int:
    """Remove temporary and dead folders older than max_age_s (left by killed processes)."""
    n = 0
    now = time.time()
    base = root()
    for kind in (p for p in base.iterdir() if p.is_dir()):
        for p in kind.iterdir():
            if p.name.startswith((".tmp-", ".dead-")) and p.is_dir():
                try:
                    if now - p.stat().st_mtime > max_age_s:
                        shutil.rmtree(p, ignore_errors=True)
                        n += 1
                except OSError:
                    pass
    return n
