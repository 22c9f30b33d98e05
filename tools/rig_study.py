"""Where do the paper's FRF patterns hold?  A seeded Sobol study over the plausible rig space.

Stage 1 (this script): N rigs drawn by a scrambled Sobol sequence (scipy.stats.qmc, seeded) over
every large-signal parameter in STUDY_RANGES (log-uniform where the range spans more than a factor
2), each rig's FRF family at the paper's six amplitudes measured by the analyzer on the
noise-free model (sim.experiments.calibrate.model_frf, the 64-point 1-500 Hz grid), scored on what the
paper's Sec. II states:

  peaks_grow      the magnitude peak does not fall as the amplitude grows (every step), and
                  rises by >= 0.5 dB from 0.5 to 5 mm ("larger input amplitudes ... larger peaks")
  phase_sharpens  the steepest phase slope below 200 Hz (deg per decade) grows from 0.5 to 5 mm
  bandwidth_50    the -3 dB bandwidth lies within 35-70 Hz at every amplitude ("about 50 Hz")
  ratios_differ   |H(5 mm)| / |H(0.5 mm)| differs by >= 3 dB somewhere below 200 Hz
                  ("significantly different")

Runs on Dask (a LocalCluster unless --scheduler), one task per rig, each seeded from its own index
only; results go to OUT/stage1/part-*.parquet as they arrive and a rerun skips the rigs already
stored (resumable).  `--report` prints the share of the space where each criterion holds, the
pairs that conflict (joint share below the product of the marginals), and the rigs that hold most.
Stage 2 is tools/rig_eval.py on the rig TOMLs `--write-best K` writes.

    nice -n 10 .venv/bin/python tools/rig_study.py --n 320 --workers 1 --out build/rig-study
    .venv/bin/python tools/rig_study.py --out build/rig-study --report [--write-best 20]
"""
from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parents[1]
if str(ROOT) not in sys.path:
    sys.path.insert(0, str(ROOT))

AMPS = (0.5, 1.0, 2.0, 3.0, 4.0, 5.0)
# (C field, low, high, why): the plausible class of the paper's stand (docs/rig-study.md)
STUDY_RANGES = (
    ("hydraulics_p_supply", 10e6, 21e6, "supply setting, 10-21 MPa"),
    ("hydraulics_beta", 0.6e9, 1.4e9, "effective bulk modulus with air and hoses (Merritt ch. 2)"),
    ("hydraulics_v_dead", 1.0e-5, 5.0e-5, "trapped volume a side: valve on the cylinder ... on a manifold"),
    ("actuator_mass", 5.0, 12.0, "moving mass with the tool (5-10 kg class, heavier carriers)"),
    ("actuator_area", 5.0e-4, 7.0e-4, "annulus area for 10-13 kN at 18.6 MPa"),
    ("actuator_f_coulomb", 5.0, 200.0, "hydrostatic bearings ... contact seals"),
    ("actuator_b_viscous", 100.0, 2000.0, "viscous seal and oil-film friction"),
    ("valve_w_area", 0.02, 0.06, "27-80 L/min at 7 MPa valve classes"),
    ("valve_k_pilot", 5000.0, 12000.0, "pilot stage: spool loop 40-95 Hz"),
    ("valve_null_gain_deficit", 0.0, 0.8, "flow gain at null 20-100 % of nominal (ISO 10770-1)"),
    ("valve_null_width", 2e-6, 2e-5, "null region half-width 0.5-5 % of rated stroke"),
    ("amplifier_k_a", 0.010, 0.020, "amplifier transconductance (small-signal bandwidth)"),
    ("amplifier_i_max", 0.015, 0.030, "amplifier current limit, 1-2x rated"),
)
CRITERIA = ("peaks_grow", "phase_sharpens", "bandwidth_50", "ratios_differ")


def draw(n: int, seed: int) -> np.ndarray:
    """Unit-cube Sobol points (scrambled, seeded): row i is rig i whatever the worker count."""
    from scipy.stats import qmc
    m = int(math.ceil(math.log2(max(n, 2))))
    return qmc.Sobol(len(STUDY_RANGES), scramble=True, seed=seed).random_base2(m)[:n]


def values_of(u: np.ndarray) -> dict[str, float]:
    out = {}
    for (name, lo, hi, _), x in zip(STUDY_RANGES, u):
        if lo > 0 and hi / lo > 2.0:
            out[name] = float(lo * (hi / lo) ** x)
        else:
            out[name] = float(lo + (hi - lo) * x)
    out["actuator_f_static"] = 1.5 * out["actuator_f_coulomb"]
    return out


def scores(freqs: np.ndarray, h: np.ndarray) -> dict[str, float | bool]:
    from sim.measure import bandwidth_hz
    mag = 20 * np.log10(np.abs(h))
    peak = mag.max(axis=1)
    ph = np.degrees(np.unwrap(np.angle(h), axis=1))
    low = freqs < 200.0
    slope = np.gradient(ph, np.log10(freqs), axis=1)            # deg per decade
    steep = (-slope[:, low]).max(axis=1)
    bw = np.array([bandwidth_hz(freqs, row) for row in h])
    ratio_db = np.max(np.abs(mag[-1, low] - mag[0, low]))
    out = {"peak_rise_db": float(peak[-1] - peak[0]), "phase_steep_rise": float(steep[-1] - steep[0]),
           "bw_min_hz": float(np.nanmin(bw)), "bw_max_hz": float(np.nanmax(bw)), "ratio_db": float(ratio_db)}
    out["peaks_grow"] = bool(np.all(np.diff(peak) >= -0.05) and out["peak_rise_db"] >= 0.5)
    out["phase_sharpens"] = bool(out["phase_steep_rise"] > 0.0)
    out["bandwidth_50"] = bool(np.all(np.isfinite(bw)) and 35.0 <= out["bw_min_hz"] and out["bw_max_hz"] <= 70.0)
    out["ratios_differ"] = bool(ratio_db >= 3.0)
    return out


def stage1_task(index: int, u: list[float]) -> dict:
    from sim.analyzer import SweepSettings, frequency_grid
    from sim.experiments.calibrate import model_frf
    from sim.rigparams import load_rig
    vals = values_of(np.array(u))
    rig = load_rig().with_values(**vals)
    freqs = frequency_grid(SweepSettings())
    row = {"index": index, **vals}
    try:
        h = model_frf(rig, AMPS, freqs.copy())
        if not np.all(np.isfinite(h)):
            raise FloatingPointError("non-finite response")
        row.update(scores(freqs, h), failed="")
    except Exception as exc:                      # recorded, not fatal: the rig is reported as failed
        row.update({c: False for c in CRITERIA}, failed=f"{type(exc).__name__}: {exc}")
    return row


def stored(out: Path):
    import pyarrow.parquet as pq
    parts = sorted((out / "stage1").glob("part-*.parquet"))
    if not parts:
        return None
    import pyarrow as pa
    return pa.concat_tables([pq.read_table(p) for p in parts], promote_options="default").to_pandas()


def run_stage1(n: int, seed: int, out: Path, scheduler: str | None, workers: int | None) -> None:
    import pyarrow as pa
    import pyarrow.parquet as pq
    from distributed import as_completed

    from generator.core.progress import Progress
    from sim.campaign.runner import _client
    (out / "stage1").mkdir(parents=True, exist_ok=True)
    have = stored(out)
    done = set() if have is None else set(int(i) for i in have["index"])
    pts = draw(n, seed)
    todo = [i for i in range(n) if i not in done]
    print(f"rig study: {n} rigs (Sobol, seed {seed}), {len(done)} already in {out}, {len(todo)} to run", flush=True)
    if not todo:
        return
    client, cluster = _client(scheduler, workers)
    prog = Progress("rig study", len(todo), eta=True)
    batch, k = [], len(list((out / "stage1").glob("part-*.parquet")))

    def flush():
        nonlocal batch, k
        if batch:
            tmp = out / "stage1" / f".part-{k:05d}.tmp"
            pq.write_table(pa.Table.from_pylist(batch), tmp)
            tmp.rename(out / "stage1" / f"part-{k:05d}.parquet")
            k += 1
            batch = []
    try:
        futs = [client.submit(stage1_task, i, pts[i].tolist(), key=f"hc-study-{seed}-{i}", pure=False) for i in todo]
        for f in as_completed(futs):
            batch.append(f.result())
            prog.advance(1)
            if len(batch) >= 16:
                flush()
    except KeyboardInterrupt:
        print("rig study: interrupted; what arrived is stored, rerun to resume", file=sys.stderr)
    finally:
        flush()
        client.close()
        if cluster is not None:
            cluster.close()
    prog.finish()


def report(out: Path, write_best: int) -> str:
    df = stored(out)
    if df is None:
        return "no stage-1 results"
    ok = df[df["failed"] == ""]
    lines = [f"## Stage 1: {len(df)} rigs ({len(df) - len(ok)} failed to simulate)", "",
             "| criterion | share of the space where it holds |", "|---|---|"]
    share = {c: float(ok[c].mean()) for c in CRITERIA}
    for c in CRITERIA:
        lines.append(f"| {c} | {100 * share[c]:.1f} % |")
    lines += ["", "| pair | joint share | product of shares | conflict (joint < 0.5 x product) |", "|---|---|---|---|"]
    for i, a in enumerate(CRITERIA):
        for b in CRITERIA[i + 1:]:
            j = float((ok[a] & ok[b]).mean())
            p = share[a] * share[b]
            lines.append(f"| {a} & {b} | {100 * j:.1f} % | {100 * p:.1f} % | {'yes' if j < 0.5 * p else 'no'} |")
    allc = ok[list(CRITERIA)].all(axis=1)
    lines += ["", f"All four hold on {int(allc.sum())} of {len(ok)} rigs ({100 * allc.mean():.1f} %)."]
    ok = ok.assign(n_hold=ok[list(CRITERIA)].sum(axis=1))
    best = ok.sort_values(["n_hold", "peak_rise_db", "index"], ascending=[False, False, True]).head(10)
    cols = ["index", "n_hold", "peak_rise_db", "phase_steep_rise", "bw_min_hz", "bw_max_hz", "ratio_db"]
    lines += ["", "| " + " | ".join(cols) + " |", "|" + "---|" * len(cols)]
    for _, r in best.iterrows():
        lines.append("| " + " | ".join(f"{r[c]:.3g}" if isinstance(r[c], float) else str(r[c]) for c in cols) + " |")
    if write_best:
        from sim.rigparams import load_rig
        dest = out / "best"
        dest.mkdir(exist_ok=True)
        top = ok.sort_values(["n_hold", "peak_rise_db", "index"], ascending=[False, False, True]).head(write_best)
        text = load_rig().path.read_text()
        import re
        why = {name: w for name, _, _, w in STUDY_RANGES}
        why["actuator_f_static"] = "breakaway friction, 1.5x Coulomb"
        for _, r in top.iterrows():
            t = text.replace('name = "default"', f'name = "study-{int(r["index"])}"', 1)
            for name in why:
                key = name.split("_", 1)[1]
                src = f"rig study draw {int(r['index'])} (Sobol, tools/rig_study.py): {why[name]}"
                t, _ = re.subn(rf'^{key} = \{{ value = [^,]+, unit = ("[^"]+"), source = "[^"]*" \}}',
                               lambda m, v=r[name], s=src, k=key: f'{k} = {{ value = {float(v)!r}, unit = {m.group(1)}, source = "{s}" }}',
                               t, count=1, flags=re.M)
            (dest / f"study-{int(r['index'])}.toml").write_text(t)
        lines.append(f"\nwrote {len(top)} rig files to {dest} (stage 2: tools/rig_eval.py --rig each)")
    return "\n".join(lines)


def main(argv=None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--n", type=int, default=320)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(ROOT / "build" / "rig-study"))
    ap.add_argument("--scheduler", default=None)
    ap.add_argument("--workers", type=int, default=None)
    ap.add_argument("--report", action="store_true")
    ap.add_argument("--write-best", type=int, default=0)
    a = ap.parse_args(argv)
    if a.n < 1:
        ap.error("--n must be >= 1")
    out = Path(a.out)
    if a.report:
        print(report(out, a.write_best))
        return 0
    run_stage1(a.n, a.seed, out, a.scheduler, a.workers)
    return 0


if __name__ == "__main__":
    sys.exit(main())
