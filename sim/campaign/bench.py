"""Campaign throughput for `hydracam bench`: cases per second per worker on a LocalCluster.

A campaign of the tolerance study's kind (F and A, full and 1/10 scale, +-10 % on supply, bulk
modulus, mass and friction) on 1 and on 2 workers; the rate is over the cases' run (from the
first submission to the last result), not the cluster's start or the library builds."""
from __future__ import annotations

from pathlib import Path

CAMPAIGN = '''schema = "hydracam-campaign/1"
name = "bench"
suite = "{suite}"
controllers = ["F", "A"]
scales = [1.0, 0.1]
samples = {samples}
seed = 1

[vary.hydraulics]
p_supply = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
beta = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
[vary.actuator]
mass = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
f_coulomb = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
f_static = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
b_viscous = {{ dist = "uniform", kind = "relative", low = 0.9, high = 1.1 }}
'''


def bench_campaign(suite_path: Path, work: Path, quick: bool) -> list[dict]:
    import shutil

    from sim.campaign.runner import run_campaign
    from sim.campaign.spec import load_campaign

    names = [f"campaign: cases/s per worker ({n} worker{'s' if n > 1 else ''})" for n in (1, 2)]
    if quick:       # two cluster start-ups, 9.5 s of CPU of the quick bench's 22 (tests/test_campaign_run.py runs both)
        return [{"name": name, "unit": "cases / s / worker", "skipped": "--quick: run `hydracam bench` for it"}
                for name in names]
    samples = 10
    path = Path(work) / "campaign-bench.toml"
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(CAMPAIGN.format(suite=Path(suite_path).resolve(), samples=samples))
    c = load_campaign(path)
    rows = []
    for n, name in zip((1, 2), names):
        out = Path(work) / f"campaign-bench-{n}"
        shutil.rmtree(out, ignore_errors=True)
        info = run_campaign(c, out, workers=n, show_progress=False, log=lambda m: None)
        rate = info["cases_per_s_per_worker"]
        rows.append({"name": name, "unit": "cases / s / worker", "cases": info["ran"],
                     "note": "each case to steady state; LocalCluster, cluster start and builds excluded",
                     "median": rate, "min": rate, "max": rate, "runs": 1})
    return rows
