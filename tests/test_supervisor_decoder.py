"""The supervisor's decoder under corrupted links (issue 9): every intact frame, in order, counted.

Property: a stream of telemetry/ACK frames in which some frames are bit-flipped, truncated or
duplicated, with garbage between them, fed in arbitrary chunks, yields every intact frame exactly
once and in order; each kind of damage shows in its DecoderStats counter.  Derandomised, so a CRC
collision of a corrupted frame (probability 2^-16 each) cannot make the test flaky.
"""
from hypothesis import given, settings, strategies as st

from generator.core import wire as pr

REC = {"ref_m": 1e-3, "pos_counts": 5, "err_m": 1e-6, "v3m_m": 0.0, "u_rc_m": 0.0, "u_ff_m": 0.0,
       "controller": 1, "plugins": 3, "status": 0, "faults": 0}


def _frame(seq: int, kind: int, n: int) -> bytes:
    if kind == 0:
        return pr.encode_telemetry(seq, 1000 + 8 * seq, [dict(REC, pos_counts=seq + j) for j in range(n)])
    return pr.encode("ack", seq, cmd_id=0x10, cmd_seq=seq, result=0, reason=0)


def _flip(frame: bytes, pos: int, bit: int) -> bytes:
    i = 1 + pos % (len(frame) - 2)                 # inside the delimiters
    b = frame[i] ^ (1 << bit)
    if b == 0:                                     # a new delimiter would split, not flip
        b = frame[i] ^ (1 << ((bit + 1) % 8))
    return frame[:i] + bytes([b]) + frame[i + 1:]


ops = st.tuples(st.sampled_from(["ok", "ok", "ok", "flip", "trunc", "dup"]), st.integers(0, 1),
                st.integers(0, 8), st.integers(0, 10_000), st.integers(0, 7),
                st.binary(max_size=40))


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
