"""The supervisor's decoder under corrupted links (issue 9): every intact frame, in order, counted.

Property: a stream of telemetry/ACK frames in which some frames are bit-flipped, truncated or
duplicated, with garbage between them, fed in arbitrary chunks, yields every intact frame exactly
once and in order; each kind of damage shows in its DecoderStats counter.  Derandomised, so a CRC
collision of a corrupted frame (probability 2^-16 each) cannot make the test flaky.
"""
from hypothesis import given, settings, strategies as st

from generator.core import wire as pr
from testsupport.frames import _flip, _frame, ops

@settings(max_examples=150, derandomize=True, deadline=None)
@given(st.lists(ops, min_size=1, max_size=30), st.lists(st.integers(1, 97), max_size=20))
def test_intact_frames_survive_any_corruption(plan, cuts):
    stream, intact = bytearray(), []
    n_flip = n_trunc = n_dup = 0
    garbage = 0
    for seq, (op, kind, n, pos, bit, junk) in enumerate(plan):
        fr = _frame(seq, kind, n)
        if junk:
            stream += junk
            garbage += 1
        if op == "flip":
            stream += _flip(fr, pos, bit)
            n_flip += 1
        elif op == "trunc":
            stream += fr[:2 + pos % (len(fr) - 3)]   # cut inside: the closing 0x00 is gone
            n_trunc += 1
        else:
            stream += fr
            intact.append(fr)
            if op == "dup":
                stream += fr
                n_dup += 1
    dec = pr.FrameDecoder()
    out, i = [], 0
    for c in cuts + [len(stream)]:                 # arbitrary chunking of the same stream
        out += dec.feed(bytes(stream[i:i + c]))
        i += c
    out += dec.feed(bytes(stream[i:]) + b"\x00")
    expected = [pr.FrameDecoder().feed(f)[0] for f in intact]
    got = [(f.name, f.seq, f.values, f.records) for f in out]
    want = [(f.name, f.seq, f.values, f.records) for f in expected]
    assert got == want                          # every intact frame, once, in order, nothing else
    s = dec.stats
    assert s.duplicates == n_dup
    assert s.crc_errors + s.truncated + s.length_errors + s.unknown_id >= n_flip + n_trunc - (1 if plan and plan[-1][0] == "trunc" else 0)
    if n_flip + n_trunc + garbage:
        assert s.garbage_bytes > 0
    # frames lost to corruption show as sequence gaps (the last one only if something follows it)
    assert s.seq_gaps <= n_flip + n_trunc


def test_garbage_only_and_oversize_are_counted():
    dec = pr.FrameDecoder()
    assert dec.feed(b"\x01\x02\x03" * 200 + b"\x00") == []
    assert dec.stats.oversize == 1 and dec.stats.garbage_bytes >= 600
    fr = _frame(0, 0, 8)
    assert [f.seq for f in dec.feed(fr)] == [0]
