"""Telemetry decoded in bulk: a frame's records as one numpy structured array, not a dict each.

Why: at 2 kHz the board sends 2,000 records a second; `protocol.FrameDecoder` unpacks each into a
dict (about 20 us a frame, measured) and the state then copied them field by field into lists.
Here a whole, valid telemetry frame's records are one `np.frombuffer` over the payload with a
dtype built from the protocol's own record layout (one source: `protocol.BY_NAME["telemetry"]`),
and the state works on columns.  Everything that is not a whole, valid telemetry frame (an ACK, a
PONG, any damage) goes to `protocol.FrameDecoder`'s own checks, so the counters (CRC, truncated,
length, unknown, version, duplicates, sequence gaps) stay what the protocol defines; a test feeds
both decoders the same corrupted streams and compares frames and counters.
"""
from __future__ import annotations

import struct

import numpy as np

from generator.core import wire as protocol

TLM = protocol.BY_NAME["telemetry"]
_NP = {"u8": "u1", "u16": "<u2", "u32": "<u4", "i32": "<i4", "f32": "<f4"}
RECORD_DTYPE = np.dtype([(f.name, _NP[f.type]) for f in TLM.record])
if RECORD_DTYPE.itemsize != TLM.record_len:          # pragma: no cover - a layout numpy cannot mirror
    raise ImportError(f"telemetry record dtype {RECORD_DTYPE.itemsize} B != protocol {TLM.record_len} B")
_FIELD_NAMES = tuple(f.name for f in TLM.fields)
_HEAD = protocol.HEADER_LEN
_CRC = protocol.CRC_LEN


class TelemetryFrame:
    """A telemetry frame as `protocol.Frame` has it, with `array`: its records, one row each."""

    __slots__ = ("msg", "seq", "values", "array")
    name = "telemetry"

    def __init__(self, seq: int, values: dict, array: np.ndarray):
        self.msg, self.seq, self.values, self.array = TLM, seq, values, array

    @property
    def records(self) -> list[dict]:
        """The records as protocol.unpack_payload gives them (dicts of Python numbers)."""
        names = RECORD_DTYPE.names
        return [dict(zip(names, row)) for row in self.array.tolist()]


def records_array(frame) -> np.ndarray:
    """A telemetry frame's records as RECORD_DTYPE rows (from either decoder)."""
    arr = getattr(frame, "array", None)
    if arr is not None:
        return arr
    names = RECORD_DTYPE.names
    return np.array([tuple(rec.get(n, 0) for n in names) for rec in frame.records], RECORD_DTYPE)


class BulkDecoder(protocol.FrameDecoder):
    """`protocol.FrameDecoder` whose whole, valid telemetry frames carry a records array."""

    def _decode(self, raw: bytes):
        body = protocol.cobs_decode(raw)
        if body is None or len(body) < _HEAD + _CRC or body[1] != TLM.id:
            return super()._decode(raw)
        version, seq, plen = body[0], body[2], body[3]
        payload = body[_HEAD:_HEAD + plen]
        if (len(body) != _HEAD + plen + _CRC or version != protocol.VERSION
                or self._by_id.get(TLM.id) is not TLM
                or (self.sender is not None and TLM.sender != self.sender)
                or plen < TLM.fixed_len
                or protocol.crc16(bytes([TLM.crc_extra]), protocol.crc16(body[:_HEAD + plen]))
                != struct.unpack_from("<H", body, _HEAD + plen)[0]):
            return super()._decode(raw)             # its checks count what is wrong
        values = dict(zip(_FIELD_NAMES, struct.unpack_from(TLM.fmt, payload)))
        n = values["count"]
        if n > TLM.max_records or plen != TLM.fixed_len + n * TLM.record_len:
            return super()._decode(raw)
        if not self._accept(seq, body):             # duplicates and sequence gaps as FrameDecoder counts them
            return None
        return TelemetryFrame(seq, values, np.frombuffer(payload, RECORD_DTYPE, n, TLM.fixed_len))
