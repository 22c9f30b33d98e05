"""Shared fixtures and the test tiers.

Fixtures: the default rig's measured FRF and the suite designed from it, through the artefact
store (generator/core/store.py): made once, by whichever test process asks first (a file lock
makes a pytest-xdist worker that asks at the same time wait for it), and reused by every later
session while the code that makes them is unchanged.

Tiers (markers registered in pyproject.toml; `make check` runs unit + integration, `make test`
every tier):
  unit         no design, no long run (seconds: the hand-made suite of testsupport.fw_fixtures at
               most);
  integration  the designed suite, the emulator, the boards, the CLI stages end to end;
  acceptance   the issues' "Done when" criteria: the long ramps, the demo, the minute-long link runs.
Each module's tier is in TIERS below (a test may carry its own marker instead, which wins); a
unit test that asks for a design fixture is integration whatever its module says; a module in no
tier fails the collection.

Schedule (`make test`: pytest-xdist `--dist loadgroup --no-loadscope-reorder`): every test is in
the xdist group of its module (module fixtures are made once, in one worker), unless it carries its
own `xdist_group` (a long module split by a parameter that keys its own fixture, so two workers
share it); groups run longest first (LONG_FIRST: measured in a fresh clone, docs/store-and-tests.md),
the rest acceptance, integration, then unit, so that the short ones fill the end.

HYDRACAM_FRF_PERTURB=SEED runs the whole session on that FRF times (1 + 1e-9 n), n seeded by SEED
(FrfSet.perturbed): another machine's rounding, which no test may depend on.
"""
import os

import pytest

# generator/__init__.py sets one BLAS thread per process; imported here, before any test module
# imports numpy (one that did first had OpenBLAS start its second thread already: the test
# processes then ran a threaded BLAS that the CLI never runs)
import generator  # noqa: F401

TIER_NAMES = ("unit", "integration", "acceptance")
TIERS = {
    "unit": """allowable_amplitude architecture cam campaign_spec fitting frf_files frf_std_err hinf
        metrics metrics_long nominal pil_protocol protocol records repetitive rig_air rig_params
        rig_physics rig_eval steady store supervisor_bulk_decode supervisor_decoder supervisor_desk
        verdicts zpetc bands firmware_build firmware_host firmware_select firmware_switch firmware_scale_ff
        firmware_scale_rate firmware_perf firmware_safety cli_errors bad_inputs cam_checks conditions
        docs_render rig_integrator rc_sections validate_c""",
    "integration": """emulator_batch emulator_realtime fault_injection_rig firmware_switch_rig firmware_switch_phases firmware_fuzz
        pil rig_frf rig_margin rig_variants rpm suite report tracking_cli validate_cli campaign_run
        supervisor_app supervisor_identity supervisor_kill supervisor_live supervisor_bench bench
        firmware_instance verify_gate calibrate rig_study firmware_stop_points supervisor_operator camming
        supervisor_master rig_integrator_tracking""",
    "acceptance": """firmware_auto_ramp firmware_auto_ramp_rigs supervisor_scale_ramp supervisor_socket
        pil_supervisor demo docs_figures verdicts_rig verify_run calibrate_roundtrip continuity float32_table3
        realtime_operator""",
}
MODULE_TIER = {f"test_{m}": tier for tier, mods in TIERS.items() for m in mods.split()}
# longest first (wall per module in a fresh clone on 2 workers, docs/store-and-tests.md): the round
# trips first, as they need no design for most of their time (nobody waits for the suite's lock), then
# the real-time operator run, which paces itself to the wall clock while the other two workers use the cores
LONG_FIRST = """calibrate_roundtrip realtime_operator firmware_auto_ramp firmware_auto_ramp_rigs suite continuity
    float32_table3 docs_figures demo pil fitting camming emulator_batch cam_checks report""".split()
DESIGN_FIXTURES = {"default_frf", "default_frf_csv", "default_suite", "default_suite_file", "pipeline_suite"}


def pytest_collection_modifyitems(config, items):
    missing = set()
    for item in items:
        own = [m.name for m in item.iter_markers() if m.name in TIER_NAMES]
        if own:
            continue
        module = item.module.__name__.rpartition(".")[2]
        tier = MODULE_TIER.get(module)
        if tier is None:
            missing.add(module)
            continue
        if tier == "unit" and DESIGN_FIXTURES & set(item.fixturenames):
            tier = "integration"
        item.add_marker(getattr(pytest.mark, tier))
    if missing:
        raise pytest.UsageError(f"tests/conftest.py: no tier for {', '.join(sorted(missing))}: "
                                f"add each to TIERS (unit, integration or acceptance)")
    _schedule(items)


def _schedule(items):
    """Each test in its module's xdist group unless it names its own; groups longest first."""
    rank = {m: i for i, m in enumerate(LONG_FIRST)}
    tier_rank = {"acceptance": 0, "integration": 1, "unit": 2}
    first = {}
    for i, item in enumerate(items):
        module = item.module.__name__.rpartition(".")[2]
        if not any(True for _ in item.iter_markers("xdist_group")):
            item.add_marker(pytest.mark.xdist_group(module))
        tier = next((m.name for m in item.iter_markers() if m.name in tier_rank), "unit")
        first.setdefault(module, (rank.get(module.removeprefix("test_"), len(rank)), tier_rank[tier], i))
    items.sort(key=lambda it: first[it.module.__name__.rpartition(".")[2]])


@pytest.fixture(scope="session")
def default_frf():
    from sim.measure import measure_rig
    from sim.rigparams import load_rig

    frf = measure_rig(load_rig(), (0.5, 1, 2, 3, 4, 5), seed=0, show_progress=False)
    seed = os.environ.get("HYDRACAM_FRF_PERTURB", "").strip()
    return frf.perturbed(int(seed)) if seed else frf


@pytest.fixture(scope="session")
def default_frf_csv(default_frf, tmp_path_factory):
    from generator.core.frf import write_csv

    path = tmp_path_factory.mktemp("frf") / "frf.csv"
    write_csv(default_frf, path)
    return path


@pytest.fixture(scope="session")
def default_suite(default_frf):
    """The suite A-F designed from the default rig's FRF (the one slow fixture; from the store
    once any session has made it)."""
    from generator.design.suite import build_suite

    return build_suite(default_frf, log=lambda m: None)


@pytest.fixture(scope="session")
def default_suite_file(default_suite, tmp_path_factory):
    from generator.core.suitefile import write_suite

    path = tmp_path_factory.mktemp("suite") / "suite.json"
    write_suite(default_suite, path)
    return path


@pytest.fixture(scope="session")
def pipeline_suite(default_frf_csv, tmp_path_factory):
    """(document, path) of the suite `make demo` ships: the seed-0 FRF through its CSV file (12
    digits, as `hydracam measure` writes it and `hydracam design --frf` reads it), then designed.
    Its store keys are the demo's, so its Table III cells are made once for the demo, the figures
    test and the float32 test together."""
    from generator.core.frf import read_csv
    from generator.core.suitefile import write_suite
    from generator.design.suite import build_suite

    doc = build_suite(read_csv(default_frf_csv), log=lambda m: None)
    path = tmp_path_factory.mktemp("pipeline_suite") / "suite.json"
    return write_suite(doc, path), path
