"""Export a recording for other tools: samples to CSV, the audit trail's events to JSON lines.

Why here and not in the replay screen: an export is a batch job (no terminal needed, same bytes
whatever the speed), so `hydracam replay FILE --csv out.csv --events out.jsonl` decodes the whole
file once with the same FrameDecoder the link uses and writes both files.
"""
from __future__ import annotations

from generator.core.timebase import TICK_S

import csv
import json

from generator.core import wire as protocol
from generator.core.errors import InputError

from .recording import read_recording, split_events

SAMPLE_COLUMNS = ["sample_index", "t_s", *[f.name for f in protocol.BY_NAME["telemetry"].record],
                  "cam_scale", "master_speed_rps", "decimation", "first_fault"]
DT_S = TICK_S                       # the firmware tick (generator.core.timebase)


def export_recording(path, csv_path=None, events_path=None) -> dict:
    """Write the files asked for; returns counts (samples, events, frames, decoder errors)."""
    header, body = read_recording(path)
    board, events = split_events(body)
    dec = protocol.FrameDecoder()
    frames = dec.feed(board + b"\x00")
    n_samples = 0
    if csv_path is not None:
        try:
            fh = open(csv_path, "w", newline="")
        except OSError as exc:
            raise InputError(f"--csv {csv_path}: cannot write ({exc.strerror or exc})") from None
        with fh:
            w = csv.writer(fh)
            w.writerow(SAMPLE_COLUMNS)
            for fr in frames:
                if fr.name != "telemetry":
                    continue
                v = fr.values
                d = max(v["decimation"], 1)
                for j, rec in enumerate(fr.records):
                    i = v["first_index"] + j * d
                    w.writerow([i, f"{i * DT_S:.4f}", *[_num(rec[c]) for c in SAMPLE_COLUMNS[2:-4]],
                                _num(v["cam_scale"]), _num(v["master_speed_rps"]), d, v["first_fault"]])
                    n_samples += 1
    if events_path is not None:
        try:
            with open(events_path, "w") as fh:
                fh.write(json.dumps({"kind": "recording", "file": str(path), "header": header}, sort_keys=True) + "\n")
                for _, ev in events:
                    fh.write(json.dumps(ev, sort_keys=True) + "\n")
        except OSError as exc:
            raise InputError(f"--events {events_path}: cannot write ({exc.strerror or exc})") from None
    return {"samples": n_samples, "events": len(events), "frames": dec.stats.frames,
            "crc_errors": dec.stats.crc_errors, "truncated": dec.stats.truncated}


def _num(x):
    return repr(x) if isinstance(x, float) else x
