"""Frequency-response data sets: the one thing the design pipeline may read about a rig.

A set holds, for several drive amplitudes, the complex response x_amLVDT / v_3m on a common
frequency grid, and optionally each point's standard error (absolute, same unit as the response;
the analyzer's segment averages, sim.analyzer.segment_std_err).  Files: CSV with header
``amplitude_mm,frequency_hz,real,imag`` or ``amplitude_mm,frequency_hz,real,imag,std_err`` (what
``hydracam measure`` writes) or Universal File Format dataset 58 (what signal analyzers export;
the standard error, when present, is a second record per amplitude with id3 ``std_err``).  A
file without standard errors loads as before, and the design then weights every point alike.
"""
from __future__ import annotations

import csv
import math
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np

from .csvrows import numeric_rows
from .errors import InputError

CSV_HEADER = ("amplitude_mm", "frequency_hz", "real", "imag")
CSV_HEADER_SE = CSV_HEADER + ("std_err",)


@dataclass(frozen=True)
class FrfSet:
    """Responses[i, k] at amplitudes_mm[i] and freqs_hz[k]; amplitudes and frequencies ascending."""

    amplitudes_mm: np.ndarray
    freqs_hz: np.ndarray
    response: np.ndarray
    source: str = ""
    std_err: np.ndarray | None = None    # standard error of each response point, or None
    # a family measured at several operating conditions: one label per row (rows ordered by
    # condition, then amplitude; an amplitude then appears once per condition), else None
    conditions: tuple | None = None

    def __post_init__(self):
        a, f, h = self.amplitudes_mm, self.freqs_hz, self.response
        if h.shape != (a.size, f.size):
            raise ValueError(f"response shape {h.shape} != ({a.size}, {f.size})")
        if self.std_err is not None and np.shape(self.std_err) != h.shape:
            raise ValueError(f"std_err shape {np.shape(self.std_err)} != {h.shape}")
        if self.conditions is not None and len(self.conditions) != a.size:
            raise ValueError(f"{len(self.conditions)} condition labels for {a.size} responses")

    def condition_sets(self) -> list[tuple[str, "FrfSet"]]:
        """(label, the responses at that condition) for each condition ([("", self)] for one)."""
        if self.conditions is None:
            return [("", self)]
        out = []
        for lab in dict.fromkeys(self.conditions):
            idx = [i for i, c in enumerate(self.conditions) if c == lab]
            se = None if self.std_err is None else self.std_err[idx]
            out.append((lab, FrfSet(self.amplitudes_mm[idx], self.freqs_hz, self.response[idx], self.source, se)))
        return out

    def rel_std_err(self) -> np.ndarray | None:
        """Standard error relative to |response| (None when the file has none)."""
        return None if self.std_err is None else np.asarray(self.std_err, float) / np.abs(self.response)

    def select(self, amplitudes_mm) -> "FrfSet":
        """The subset at the given amplitudes (each must be present)."""
        idx = []
        for amp in amplitudes_mm:
            hit = np.flatnonzero(np.isclose(self.amplitudes_mm, amp, rtol=0, atol=1e-9))
            if hit.size == 0:
                raise InputError(f"{self.source or 'FRF data'}: no response measured at {amp:g} mm "
                                 f"(have {', '.join(f'{x:g}' for x in self.amplitudes_mm)})")
            idx.extend(int(i) for i in hit) if self.conditions is not None else idx.append(int(hit[0]))
        if self.conditions is not None:
            idx.sort()                       # by condition, then amplitude
        se = None if self.std_err is None else self.std_err[idx]
        cond = None if self.conditions is None else tuple(self.conditions[i] for i in idx)
        return FrfSet(self.amplitudes_mm[idx], self.freqs_hz, self.response[idx], self.source, se, cond)

    def perturbed(self, seed: int, rel: float = 1e-9) -> "FrfSet":
        """The same set with each response point times (1 + rel n), n a seeded standard normal
        (rel = 1e-9 stands in for another machine's rounding: a design must not amplify it), or,
        with rel = None, plus its own standard error times a complex normal (another measurement)."""
        rng = np.random.default_rng(seed)
        h = self.response
        if rel is not None:
            return replace(self, response=h * (1.0 + rel * rng.standard_normal(h.shape)))
        if self.std_err is None:
            raise InputError(f"{self.source or 'FRF data'}: no standard errors to perturb within")
        noise = (rng.standard_normal(h.shape) + 1j * rng.standard_normal(h.shape)) / np.sqrt(2.0)
        return replace(self, response=h + self.std_err * noise)


def family(sets, labels) -> FrfSet:
    """One FrfSet of responses measured at several operating conditions (same frequency grid):
    the design covers every response of a range at every condition (generator.design.suite)."""
    sets, labels = list(sets), [str(x) for x in labels]
    if len(sets) == 1:
        return sets[0]
    if len(set(labels)) != len(labels):
        raise InputError(f"FRF family: the same condition label twice ({labels})")
    f0 = sets[0].freqs_hz
    for s, lab in zip(sets[1:], labels[1:]):
        if s.freqs_hz.size != f0.size or not np.allclose(s.freqs_hz, f0, rtol=1e-6):
            raise InputError(f"{s.source or lab}: not on the frequency grid of {sets[0].source or labels[0]} "
                             f"({s.freqs_hz.size} vs {f0.size} points)")
    se = None
    if all(s.std_err is not None for s in sets):
        se = np.vstack([s.std_err for s in sets])
    return FrfSet(np.concatenate([s.amplitudes_mm for s in sets]), f0, np.vstack([s.response for s in sets]),
                  " + ".join(s.source for s in sets), se,
                  tuple(lab for s, lab in zip(sets, labels) for _ in s.amplitudes_mm))

def write_csv(frf: FrfSet, path: str | Path) -> None:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    tmp = path.with_suffix(path.suffix + ".tmp")
    with tmp.open("w", newline="") as fh:
        w = csv.writer(fh)
        se = frf.std_err
        w.writerow(CSV_HEADER if se is None else CSV_HEADER_SE)
        for i, amp in enumerate(frf.amplitudes_mm):
            for k, f in enumerate(frf.freqs_hz):
                h = frf.response[i, k]
                row = [f"{amp:.6g}", f"{f:.9g}", f"{h.real:.12g}", f"{h.imag:.12g}"]
                w.writerow(row if se is None else row + [f"{se[i, k]:.6g}"])
    tmp.replace(path)


def read_csv(path: str | Path) -> FrfSet:
    """Read and validate an FRF CSV; every problem is one line naming file and row."""
    path = Path(path)
    try:
        fh = path.open(newline="", encoding="utf-8")
    except OSError as exc:
        raise InputError(f"{path}: cannot open FRF file ({exc.strerror})") from None
    rows: dict[float, list[tuple]] = {}
    with fh:
        try:
            first = next(csv.reader(fh), None)
        except UnicodeDecodeError:
            first = None                       # numeric_rows names the row and the byte
        header = CSV_HEADER_SE if first is not None and len(first) == len(CSV_HEADER_SE) else CSV_HEADER
        fh.seek(0)
        for lineno, values, row in numeric_rows(fh, path, header):
            amp, f, re_, im = values[:4]
            if not all(math.isfinite(v) for v in (amp, f, re_, im)):
                raise InputError(f"{path}: row {lineno}: non-finite value in {','.join(row)}")
            se = values[4] if len(values) > 4 else None
            if se is not None and not (math.isfinite(se) and se >= 0) and not math.isnan(se):
                raise InputError(f"{path}: row {lineno}: std_err must be >= 0 (or nan), found {se:g}")
            if amp <= 0:
                raise InputError(f"{path}: row {lineno}: amplitude_mm must be > 0, found {amp:g}")
            if f <= 0:
                raise InputError(f"{path}: row {lineno}: frequency_hz must be > 0, found {f:g}")
            series = rows.setdefault(amp, [])
            if series and f <= series[-1][0]:
                raise InputError(f"{path}: row {lineno}: frequencies must ascend within amplitude "
                                 f"{amp:g} mm ({f:g} Hz after {series[-1][0]:g} Hz)")
            series.append((f, complex(re_, im), se))
    return _assemble(rows, str(path))


def _assemble(rows: dict[float, list[tuple]], source: str) -> FrfSet:
    """rows[amp] = [(f, response) or (f, response, std_err or None), ...]."""
    if len(rows) < 2:
        raise InputError(f"{source}: needs responses at two or more amplitudes, found {len(rows)}")
    amps = list(rows)
    if amps != sorted(amps):
        raise InputError(f"{source}: amplitudes must appear in ascending order, found {amps}")
    grid = np.array([r[0] for r in rows[amps[0]]])
    if grid.size < 2:
        raise InputError(f"{source}: amplitude {amps[0]:g} mm has fewer than 2 frequencies")
    resp, errs = [], []
    for amp in amps:
        f = np.array([r[0] for r in rows[amp]])
        if f.size != grid.size or not np.allclose(f, grid, rtol=1e-6):
            raise InputError(f"{source}: amplitude {amp:g} mm is not on the same frequency grid "
                             f"as {amps[0]:g} mm ({f.size} vs {grid.size} points)")
        resp.append([r[1] for r in rows[amp]])
        errs.append([r[2] if len(r) > 2 and r[2] is not None else np.nan for r in rows[amp]])
    h = np.array(resp, dtype=complex)
    if np.any(h == 0):
        raise InputError(f"{source}: a response is exactly zero (no signal measured)")
    se = np.array(errs, float)
    return FrfSet(np.array(amps, float), grid, h, source, None if np.all(np.isnan(se)) else se)
