"""The command decoder survives any byte stream; the firmware's C runs clean under ASan + UBSan.

* libFuzzer (clang -fsanitize=fuzzer,address,undefined) on hc_fuzz.c of the generic-f32 tree for
  FUZZ_RUNS inputs with a fixed seed (the same inputs on every machine, however fast; it was a
  20 s time budget, which fuzzed a slow or busy machine less), starting from the committed corpus
  tests/fuzz_corpus/ (seed frames of every command, written by `write_seeds`, plus inputs
  libFuzzer found new coverage with); HYDRACAM_FUZZ_RUNS=N fuzzes longer;
* the same target under gcc -fsanitize=address,undefined, driven by hc_fuzz.c's deterministic
  seeded mutation loop for GCC_FUZZ_RUNS inputs (the fallback for machines without clang; always
  run, briefly);
* hc_selftest.c: a closed loop of 6000 ticks with every command, a controller switch, plug-in
  toggles, garbage and corrupted frames and injected faults, built with both sanitizers, on the
  host (double) and generic-f32 (float) trees.
Any sanitizer report fails the test (-fno-sanitize-recover=all makes it a non-zero exit too).

Regenerate the seed frames after a protocol change:
    python -c "import sys; sys.path.insert(0, 'tests'); import test_firmware_fuzz as t; t.write_seeds()"
"""
import os
import shutil
import subprocess
from pathlib import Path

import pytest

from testsupport import fw_fixtures as fx
from generator.codegen import render as fw
from generator.core import wire as pr

CORPUS = Path(__file__).resolve().parent / "fuzz_corpus"
FUZZ_RUNS = int(os.environ.get("HYDRACAM_FUZZ_RUNS", "40000"))
GCC_FUZZ_RUNS = 2 * FUZZ_RUNS           # the gcc driver's inputs are cheaper (no coverage feedback);
# 10x took 14 s of CPU in `make check` where clang fuzzes too (docs/store-and-tests.md)
SANITIZER_REPORT = ("ERROR: AddressSanitizer", "ERROR: LeakSanitizer", "runtime error:", "SUMMARY: UndefinedBehavior")

pytestmark = pytest.mark.skipif(shutil.which("gcc") is None or shutil.which("make") is None,
                                reason="gcc or make not installed: cannot build the firmware's C")


def seed_frames() -> dict:
    """Named seed inputs: every command, valid and out of range, and typical link damage."""
    good = {
        "set_controller": pr.encode_set_controller(1, 1), "set_plugins": pr.encode_set_plugins(2, True, False),
        "set_cam_scale": pr.encode_set_cam_scale(3, 0.5), "stop": pr.encode_stop(4),
        "clear_fault": pr.encode_clear_fault(5), "ping": pr.encode_ping(6, 0xDEADBEEF),
        "set_decimation": pr.encode_set_decimation(7, 4), "resume": pr.encode_resume(15),
    }
    out = {f"seed_{k}": v for k, v in good.items()}
    out["seed_all_commands"] = b"".join(good.values())
    out["seed_retry"] = good["stop"] * 3
    out["seed_out_of_range"] = (pr.encode_frame(0x10, 9, b"\x63") + pr.encode_frame(0x16, 10, b"\x00")
                                + pr.encode_frame(0x12, 11, b"\x00\x00\xc0\x7f"))          # NaN scale
    out["seed_bad_length"] = pr.encode_frame(0x10, 12, b"\x01\x00") + pr.encode_frame(0x15, 13, b"")
    out["seed_board_message"] = pr.encode_telemetry(0, 0, [])
    out["seed_bad_version"] = pr.encode_frame(0x13, 14, b"", version=2)
    flipped = bytearray(good["set_plugins"])
    flipped[3] ^= 0x04
    out["seed_damaged"] = bytes(flipped) + b"\x17\x00garbage\x00" + b"\x01" * 100 + b"\x00" + good["ping"]
    out["seed_switch_and_clear"] = (good["set_controller"] + b"\x00" * 40 + good["clear_fault"]
                                    + pr.encode_set_controller(8, 2))
    return out


def write_seeds(directory: Path = CORPUS) -> None:
    directory.mkdir(parents=True, exist_ok=True)
    for name, data in seed_frames().items():
        (directory / name).write_bytes(data)


@pytest.fixture(scope="module")
def trees(tmp_path_factory):
    model = fx.make_model()
    out = {}
    for t in ("host", "generic-f32"):
        d = tmp_path_factory.mktemp(t)
        fw.render(model, t, d)
        out[t] = d
    return out


@pytest.fixture
def corpus(tmp_path):
    """A scratch copy of the committed corpus plus fresh seeds (the repository is not written)."""
    d = tmp_path / "corpus"
    shutil.copytree(CORPUS, d) if CORPUS.is_dir() else d.mkdir()
    write_seeds(d)
    return d


def _clean(proc) -> str:
    log = proc.stdout + proc.stderr
    hits = [m for m in SANITIZER_REPORT if m in log]
    assert proc.returncode == 0 and not hits, f"exit {proc.returncode}, {hits}:\n{log[-4000:]}"
    return log


def test_committed_corpus_holds_the_seeds():
    assert CORPUS.is_dir(), "tests/fuzz_corpus missing"
    names = {p.name for p in CORPUS.iterdir()}
    assert set(seed_frames()) <= names, "seed frames missing: regenerate with write_seeds() (module docstring)"
    assert sum(p.stat().st_size for p in CORPUS.iterdir()) < 256 * 1024


def _libfuzzer_available(tmp_path) -> str | None:
    if shutil.which("clang") is None:
        return "clang not installed (apt-get install --no-install-recommends clang libclang-rt-14-dev)"
    probe = tmp_path / "probe.c"
    probe.write_text("#include <stdint.h>\n#include <stddef.h>\n"
                     "int LLVMFuzzerTestOneInput(const uint8_t *d, size_t n) { (void)d; (void)n; return 0; }\n")
    proc = subprocess.run(["clang", "-fsanitize=fuzzer,address,undefined", str(probe), "-o", str(tmp_path / "probe")],
                          capture_output=True, text=True)
    if proc.returncode != 0:
        return "clang cannot link libFuzzer with ASan/UBSan (apt-get install libclang-rt-14-dev): " + \
               proc.stderr.strip().splitlines()[-1]
    return None


def test_libfuzzer_command_decoder(trees, corpus, tmp_path):
    why = _libfuzzer_available(tmp_path)
    if why:
        pytest.skip(why)
    d = trees["generic-f32"]
    _clean(subprocess.run(["make", "-C", str(d), "hc_fuzz"], capture_output=True, text=True))
    n0 = len(list(corpus.iterdir()))
    proc = subprocess.run([str(d / "hc_fuzz"), f"-runs={FUZZ_RUNS}", "-max_len=1024", "-timeout=10",
                           "-seed=1", "-print_final_stats=1", str(corpus)],
                          capture_output=True, text=True, cwd=tmp_path, timeout=600)
    log = _clean(proc)
    runs = [ln for ln in log.splitlines() if ln.startswith("stat::number_of_executed_units")]
    print(f"\nlibFuzzer: {runs[0].split(':')[-1].strip() if runs else '?'} inputs (-runs={FUZZ_RUNS}, -seed=1), "
          f"corpus {n0} -> {len(list(corpus.iterdir()))} files, no crash")
    assert not list(tmp_path.glob("crash-*")) and not list(tmp_path.glob("leak-*"))
    assert runs and int(runs[0].split(":")[-1]) >= FUZZ_RUNS, "libFuzzer stopped before its runs"


def test_gcc_sanitized_mutation_fuzz(trees, corpus):
    """The fallback driver (no clang): deterministic seeded mutations under ASan + UBSan."""
    d = trees["generic-f32"]
    _clean(subprocess.run(["make", "-C", str(d), "hc_fuzz_gcc"], capture_output=True, text=True))
    files = sorted(str(p) for p in corpus.iterdir())[:512]
    log = _clean(subprocess.run([str(d / "hc_fuzz_gcc"), str(GCC_FUZZ_RUNS), "1", *files], capture_output=True, text=True,
                                timeout=120))
    print("\n" + log.strip().splitlines()[-1])
    assert f"hc_fuzz: {GCC_FUZZ_RUNS} runs from" in log and "no crash" in log


@pytest.mark.parametrize("target", ["host", "generic-f32"])
def test_closed_loop_under_sanitizers(trees, target):
    """6000 ticks with commands, a switch, garbage, NaN, encoder jump and stuck encoder: no report."""
    d = trees[target]
    log = _clean(subprocess.run(["make", "-C", str(d), "sanitize"], capture_output=True, text=True, timeout=300))
    line = [ln for ln in log.splitlines() if ln.startswith("selftest:")][-1]
    print(f"\n{target}: {line}")
    assert " 0 failures" in line


def test_closed_loop_under_sanitizers_on_the_designed_suite(default_suite_file, tmp_path):
    """The same self-test on the suite `hydracam design` makes for the default rig (issue 17: on a
    designed suite a fault of the loop's own latched first and four checks failed)."""
    from generator.core import cam as cam_mod
    from generator.codegen import fwmodel
    from generator.core.suitefile import load_suite
    default_suite = load_suite(default_suite_file)
    names = sorted(default_suite["controllers"])
    table = cam_mod.CamReference(None, rpm=600.0).samples
    model = fwmodel.build_firmware_model(default_suite, names, table, suite_hash=default_suite["content_hash"])
    fw.render(model, "host", tmp_path)
    log = _clean(subprocess.run(["make", "-C", str(tmp_path), "sanitize"], capture_output=True, text=True, timeout=300))
    line = [ln for ln in log.splitlines() if ln.startswith("selftest:") and "ticks" in ln][-1]
    print(f"\ndesigned suite {','.join(names)}: {line}")
    assert " 0 failures" in line
