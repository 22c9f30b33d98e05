"""Shared fixtures: the default rig's measured FRF is made once per test session.

HYDRACAM_FRF_PERTURB=SEED runs the whole session on that FRF times (1 + 1e-9 n), n seeded by SEED
(FrfSet.perturbed): another machine's rounding, which no test may depend on."""
import os

import pytest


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
    """The suite A-F designed from the default rig's FRF (the one slow fixture, ~30 s)."""
    from generator.design.suite import build_suite

    return build_suite(default_frf, log=lambda m: None)


@pytest.fixture(scope="session")
def default_suite_file(default_suite, tmp_path_factory):
    from generator.core.suitefile import write_suite

    path = tmp_path_factory.mktemp("suite") / "suite.json"
    write_suite(default_suite, path)
    return path
