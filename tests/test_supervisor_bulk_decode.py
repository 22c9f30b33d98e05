"""The supervisor's bulk telemetry decoder (issue 17) is the protocol's decoder, faster.

Property: on the same corrupted, duplicated, garbage-laced streams in the same arbitrary chunks,
`supervisor.decode.BulkDecoder` yields exactly the frames `protocol.FrameDecoder` yields (name,
seq, header values, every record field, in order) and exactly the same counters.  And the state
fed from it keeps every sample, in order, with the gap the board's sample index shows.
"""
import struct

import numpy as np
from hypothesis import given, settings, strategies as st

from generator.core import wire as pr
from supervisor.decode import RECORD_DTYPE, BulkDecoder, records_array
from supervisor.state import TelemetryState
from testsupport.frames import REC, _flip, _frame, ops


def _stream(plan):
    stream = bytearray()
    for seq, (op, kind, n, pos, bit, junk) in enumerate(plan):
        fr = _frame(seq, kind, n)
        stream += junk
        if op == "flip":
            stream += _flip(fr, pos, bit)
        elif op == "trunc":
            stream += fr[:2 + pos % (len(fr) - 3)]
        else:
            stream += fr + (fr if op == "dup" else b"")
    return bytes(stream)


def _run(dec, stream, cuts):
    out, i = [], 0
    for c in cuts + [len(stream)]:
        out += dec.feed(stream[i:i + c])
        i += c
    return out + dec.feed(stream[i:] + b"\x00")


@settings(max_examples=200, derandomize=True, deadline=None)
@given(st.lists(ops, min_size=1, max_size=30), st.lists(st.integers(1, 97), max_size=20))
def test_same_frames_and_counters_as_the_protocol_decoder(plan, cuts):
    stream = _stream(plan)
    ref, bulk = pr.FrameDecoder(), BulkDecoder()
    want = [(f.name, f.seq, f.values, f.records) for f in _run(ref, stream, cuts)]
    got = [(f.name, f.seq, f.values, f.records) for f in _run(bulk, stream, cuts)]
    assert got == want
    assert bulk.stats == ref.stats


def test_a_forged_telemetry_frame_is_judged_by_the_protocol():
    """Wrong version, wrong CRC extra, a count that does not fit: the protocol's counters."""
    good = pr.encode_telemetry(1, 100, [REC] * 3)
    bad_version = pr.encode_frame(pr.BY_NAME["telemetry"].id, 2, pr.cobs_decode(good[1:-1])[4:-2], version=9)
    bad_extra = pr.encode_frame(pr.BY_NAME["telemetry"].id, 3, pr.cobs_decode(good[1:-1])[4:-2], crc_extra=0)
    payload = bytearray(pr.cobs_decode(good[1:-1])[4:-2])
    payload[4] = 7                                                  # count 7, records for 3
    bad_count = pr.encode_frame(pr.BY_NAME["telemetry"].id, 4, bytes(payload))
    stream = b"\x00" + good + bad_version + bad_extra + bad_count
    ref, bulk = pr.FrameDecoder(), BulkDecoder()
    assert [f.seq for f in bulk.feed(stream)] == [f.seq for f in ref.feed(stream)] == [1]
    assert bulk.stats == ref.stats
    assert (bulk.stats.version_errors, bulk.stats.crc_errors, bulk.stats.length_errors) == (1, 1, 1)


def test_records_array_is_the_protocol_layout():
    recs = [dict(REC, pos_counts=-j, controller=j % 3, select=j % 2, err_m=j * 1e-6) for j in range(8)]
    fr = BulkDecoder().feed(b"\x00" + pr.encode_telemetry(5, 1000, recs))[0]
    arr = records_array(fr)
    assert arr.dtype == RECORD_DTYPE and arr.size == 8
    assert arr["pos_counts"].tolist() == [-j for j in range(8)]
    assert arr["controller"].tolist() == [j % 3 for j in range(8)]
    assert arr["err_m"].tolist() == [struct.unpack("<f", struct.pack("<f", j * 1e-6))[0] for j in range(8)]
    ref = pr.FrameDecoder().feed(b"\x00" + pr.encode_telemetry(5, 1000, recs))[0]
    assert records_array(ref).tobytes() == arr.tobytes()           # the dict path gives the same rows


def test_state_keeps_every_sample_in_order_with_the_gap_marked():
    """Frames 0..49 of 8 records, frame 20 missing: 392 samples in order, one NaN mark at the gap."""
    dec = BulkDecoder()
    raw = b"\x00"
    for k in range(50):
        if k == 20:
            continue
        recs = [dict(REC, ref_m=(8 * k + j) * 1e-6, err_m=(8 * k + j) * 1e-9) for j in range(8)]
        raw += pr.encode_telemetry(k, 1000 + 8 * k, recs)
    st_ = TelemetryState()
    for a in range(0, len(raw), 700):                               # 20 ms worth of bytes at a time
        st_.add_telemetry([f for f in dec.feed(raw[a:a + 700]) if f.name == "telemetry"], now=0.0)
    s = st_.snapshot()
    assert st_.total_samples == 49 * 8
    # no PONG has come back on this connection yet, so the gap may be the board's backlog from
    # before it (a pty's buffer): counted as such, not as the link's loss (supervisor/state.py)
    assert s.link.samples_lost == 0 and s.link.samples_before_connect == 8
    good = ~np.isnan(s.ref)
    want = [1000 + i for i in range(400) if not 160 <= i < 168]
    assert s.index[good].tolist() == want                           # every sample, in order
    assert s.index[~good].tolist() == [1000 + 160]                  # the gap, where it began
    assert np.allclose(s.ref[good], (np.array(want) - 1000) * 1e-6, rtol=1e-6, atol=0)
