"""Telemetry/ACK frames and the damage a link does to them (bit flips, truncation, duplicates,
garbage): the plans of the decoder property tests (test_supervisor_decoder, test_supervisor_bulk_decode)."""
from hypothesis import strategies as st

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
