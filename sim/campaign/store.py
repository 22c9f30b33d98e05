"""Campaign results in Parquet (pyarrow), one row per case, safe to kill at any moment.

Layout of the output folder:
    campaign.json          manifest: the campaign's identity hash, its cases and columns
    parts/part-*.parquet   rows as they arrive, each part written to a temporary name and renamed
                           (a kill leaves either the whole part or none of it)
    results.parquet        every case once, in case order: written (atomically) when the campaign
                           completes, after which the parts are removed

Reading merges results.parquet and the parts and keeps the first row of each case, so a kill
between writing results.parquet and removing the parts loses nothing and counts nothing twice.
A row holds only what the case determines (its draws, seeds and metrics), never its worker or
wall time, so the same campaign on any number of workers gives identical rows.
"""
from __future__ import annotations

import json
import os
import time
import uuid
from pathlib import Path

import pyarrow as pa
import pyarrow.parquet as pq

from generator.core.errors import InputError

METRICS = ("max_um", "rms_um", "c2c_um", "max_std_um", "rms_std_um", "c2c_std_um")
# the size of every case's error whatever its verdict (sim.steady.error_size), and what eq. (21)
# predicts for it (sim.verdicts.predicted_error_rms): a failure keeps its size
SIZES = ("size_max_um", "size_rms_um", "predicted_rms_um")
RESULTS = "results.parquet"
MANIFEST = "campaign.json"


def schema(param_names) -> pa.Schema:
    fields = [pa.field("case", pa.int64()), pa.field("sample", pa.int64()),
              pa.field("controller", pa.string()), pa.field("scale", pa.float64()),
              pa.field("noise_seed", pa.int64())]
    fields += [pa.field(n, pa.float64()) for n in param_names]
    fields += [pa.field("status", pa.string()), pa.field("reason", pa.string()),
               pa.field("steady", pa.bool_()), pa.field("settle_cycles", pa.int64())]
    fields += [pa.field(m, pa.float64()) for m in METRICS]
    fields += [pa.field(m, pa.float64()) for m in SIZES]
    return pa.schema(fields)


class Store:
    def __init__(self, out_dir: str | Path, manifest: dict):
        self.dir = Path(out_dir)
        self.parts = self.dir / "parts"
        self.manifest = manifest
        self.schema = schema(manifest["parameters"])
        self._buffer: list[dict] = []
        self._session = uuid.uuid4().hex[:8]
        self._seq = 0
        self._last_flush = time.monotonic()
        self._open()

    def _open(self) -> None:
        self.dir.mkdir(parents=True, exist_ok=True)
        self.parts.mkdir(exist_ok=True)
        mpath = self.dir / MANIFEST
        if mpath.exists():
            try:
                old = json.loads(mpath.read_text())
            except (OSError, json.JSONDecodeError) as exc:
                raise InputError(f"{mpath}: unreadable campaign manifest ({exc})") from None
            if old.get("identity") != self.manifest["identity"]:
                raise InputError(f"{self.dir}: holds the results of another campaign (identity "
                                 f"{old.get('identity')}, this one is {self.manifest['identity']}); "
                                 "use another --out or remove it")
        if not mpath.exists() or old != self.manifest:   # new, or the same campaign grown/shrunk
            tmp = mpath.with_suffix(".json.tmp")
            tmp.write_text(json.dumps(self.manifest, indent=1, sort_keys=True) + "\n")
            os.replace(tmp, mpath)
        for stale in self.parts.glob(".tmp-*"):          # a part being written when killed
            stale.unlink(missing_ok=True)

    def read(self) -> pa.Table:
        """Every stored row of this campaign's cases, one per case (the first stored), in case
        order.  Rows beyond its cases (stored when it had more samples) are left out."""
        files = ([self.dir / RESULTS] if (self.dir / RESULTS).exists() else []) + sorted(self.parts.glob("part-*.parquet"))
        tables = []
        for f in files:
            try:
                tables.append(pq.read_table(f, schema=self.schema))
            except (OSError, pa.ArrowException) as exc:
                raise InputError(f"{f}: not a readable results part of this campaign ({exc})") from None
        if not tables:
            return self.schema.empty_table()
        t = pa.concat_tables(tables)
        cases = t.column("case").to_pylist()
        seen, keep = set(), []
        n = int(self.manifest["n_cases"])
        for i, c in enumerate(cases):
            if c not in seen and 0 <= c < n:
                seen.add(c)
                keep.append(i)
        t = t.take(pa.array(keep, pa.int64()))
        return t.sort_by("case")

    def done(self) -> set[int]:
        return set(self.read().column("case").to_pylist())

    def add(self, row: dict) -> None:
        self._buffer.append(row)

    def due(self, every_s: float) -> bool:
        return bool(self._buffer) and time.monotonic() - self._last_flush >= every_s

    def flush(self) -> int:
        """Write the buffered rows as one part (atomically); returns how many."""
        if not self._buffer:
            return 0
        table = pa.Table.from_pylist(self._buffer, schema=self.schema)
        name = f"part-{time.time_ns():020d}-{self._session}-{self._seq:06d}.parquet"
        tmp = self.parts / f".tmp-{name}"
        pq.write_table(table, tmp)
        os.replace(tmp, self.parts / name)
        n = len(self._buffer)
        self._buffer.clear()
        self._seq += 1
        self._last_flush = time.monotonic()
        return n

    def consolidate(self) -> Path:
        """results.parquet with every stored case once, in order; the parts are then removed."""
        self.flush()
        t = self.read()
        final = self.dir / RESULTS
        tmp = self.dir / f".tmp-{RESULTS}"
        pq.write_table(t, tmp)
        os.replace(tmp, final)
        for f in self.parts.glob("part-*.parquet"):
            f.unlink(missing_ok=True)
        return final
