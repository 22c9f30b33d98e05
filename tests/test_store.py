"""The artefact store (generator/core/store.py): made once, reused, atomic, verified, one root."""
import json
import subprocess
import sys
import textwrap
from pathlib import Path

import pytest

from generator.core import store

pytestmark = pytest.mark.unit
ROOT = Path(__file__).resolve().parents[1]


@pytest.fixture
def cache(tmp_path, monkeypatch):
    monkeypatch.setenv(store.ENV, str(tmp_path / "cache"))
    monkeypatch.delenv(store.REUSE_ENV, raising=False)
    return tmp_path / "cache"


def _builder(calls: list, text: str = "payload"):
    def build(tmp: Path) -> None:
        calls.append(tmp)
        (tmp / "out.txt").write_text(text)
    return build


def test_made_once_then_reused_under_the_one_root(cache):
    calls = []
    a = store.make("thing", "k1", _builder(calls), {"what": "test"})
    b = store.make("thing", "k1", _builder(calls))
    assert len(calls) == 1 and not a.reused and b.reused and a.path == b.path == cache / "thing" / "k1"
    assert (b.path / "out.txt").read_text() == "payload"
    man = json.loads((b.path / store.MANIFEST).read_text())
    assert man["inputs"] == {"what": "test"} and set(man["files"]) == {"out.txt"}
    assert "reused" in b.note("x") and "made" in a.note("x")


def test_a_corrupt_entry_is_detected_and_made_again(cache):
    calls = []
    e = store.make("thing", "k", _builder(calls))
    (e.path / "out.txt").write_text("payloaX")              # same size, one byte changed
    assert store.lookup("thing", "k") is None and not e.path.exists()
    again = store.make("thing", "k", _builder(calls))
    assert len(calls) == 2 and not again.reused and (again.path / "out.txt").read_text() == "payload"
    (again.path / "out.txt").unlink()                      # a missing file
    assert store.lookup("thing", "k") is None
    bad = cache / "thing" / "m"
    bad.mkdir()
    (bad / "out.txt").write_text("no manifest")           # a folder that never was published
    assert store.lookup("thing", "m") is None and not bad.exists()


def test_an_interrupted_build_leaves_no_entry(cache):
    def build(tmp: Path) -> None:
        (tmp / "half.txt").write_text("half")
        raise KeyboardInterrupt                           # Ctrl-C in the middle of a stage
    with pytest.raises(KeyboardInterrupt):
        store.make("thing", "k", build)
    assert store.lookup("thing", "k") is None
    assert [p.name for p in (cache / "thing").iterdir() if not p.name.endswith(".lock")] == []
    # a temporary folder left by a killed process is never read, and sweep removes it
    (cache / "thing" / ".tmp-k-dead").mkdir()
    assert store.lookup("thing", "k") is None
    assert store.sweep(max_age_s=0.0) == 1 and not (cache / "thing" / ".tmp-k-dead").exists()


def test_reuse_off_makes_it_again_and_replaces(cache, monkeypatch):
    calls = []
    store.make("thing", "k", _builder(calls, "one"))
    e = store.make("thing", "k", _builder(calls, "two"), reuse=False)
    assert len(calls) == 2 and not e.reused and (e.path / "out.txt").read_text() == "two"
    monkeypatch.setenv(store.REUSE_ENV, "0")
    e = store.make("thing", "k", _builder(calls, "three"))
    assert len(calls) == 3 and (e.path / "out.txt").read_text() == "three"


def test_two_processes_make_one_entry(cache):
    """Both ask for the same key at once: one builds (under the lock), the other waits and reuses."""
    script = textwrap.dedent(f"""
        import sys, time
        sys.path.insert(0, {str(ROOT)!r})
        from generator.core import store
        def build(tmp):
            with open({str(cache / 'builds.log')!r}, 'a') as fh:
                fh.write('built\\n')
            time.sleep(1.0)
            (tmp / 'out.txt').write_text('shared')
        e = store.make('thing', 'k', build)
        print('reused' if e.reused else 'made', (e.path / 'out.txt').read_text())
    """)
    env = {**__import__("os").environ, store.ENV: str(cache)}
    procs = [subprocess.Popen([sys.executable, "-c", script], stdout=subprocess.PIPE, text=True, env=env)
             for _ in range(2)]
    outs = sorted(p.communicate(timeout=60)[0].strip() for p in procs)
    assert all(p.returncode == 0 for p in procs)
    assert outs == ["made shared", "reused shared"]
    assert (cache / "builds.log").read_text() == "built\n"


def test_digest_is_unambiguous_and_exact():
    import numpy as np
    a = np.array([1.0, 2.0])
    assert store.digest(a) == store.digest(a.copy())
    assert store.digest(a) != store.digest(a.astype(np.float32))
    assert store.digest(a) != store.digest(np.nextafter(a, 3.0))       # one ulp is another input
    assert store.digest("ab", "c") != store.digest("a", "bc")
    assert store.digest({"x": 1, "y": 2}) == store.digest({"y": 2, "x": 1})


def test_source_digest_follows_the_import_closure(tmp_path, monkeypatch):
    pkg = tmp_path / "sim"
    pkg.mkdir()
    (pkg / "__init__.py").write_text("")
    (pkg / "top.py").write_text("def f():\n    from .low import g\n    return g()\n")   # a lazy import
    (pkg / "low.py").write_text("def g():\n    return 1\n")
    (pkg / "other.py").write_text("x = 1\n")
    monkeypatch.setattr(store, "PROJECT", tmp_path)
    monkeypatch.setattr(store, "DATA", {})

    def fresh():
        store.module_closure.cache_clear()
        store.source_digest.cache_clear()
        return store.source_digest("sim.top")
    try:
        d0 = fresh()
        assert store.module_closure("sim.top") == ("sim", "sim.low", "sim.top")
        (pkg / "other.py").write_text("x = 2\n")           # not imported: same digest
        assert fresh() == d0
        (pkg / "low.py").write_text("def g():\n    return 2\n")
        assert fresh() != d0
    finally:
        store.module_closure.cache_clear()
        store.source_digest.cache_clear()


def test_the_project_closures_hold_their_code_and_data():
    assert {"sim.analyzer", "sim.native", "sim.rig", "generator.core.frf"} <= set(store.module_closure("sim.measure"))
    assert {"generator.codegen.render", "sim.experiments.tracking", "sim.boards.emulator"} <= set(store.module_closure("sim.experiments.table3"))
    assert "generator.design.hinf" in store.module_closure("generator.design.suite")


def test_every_library_lives_under_the_one_root(cache):
    from sim.native import CSRC, build_shared
    lib = build_shared([CSRC / "rig.c"], "hcrig")
    assert lib.is_relative_to(cache / "native") and lib.exists()
    assert store.lookup("native", lib.parent.name) is not None
