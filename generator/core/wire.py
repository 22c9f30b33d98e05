"""The wire schema: the one telemetry/command protocol between the board and the supervisor.

Defined once here; the C encoder/decoder is rendered from these tables (firmware_templates/
hc_proto.*.j2) and the supervisor decodes with `FrameDecoder` below, so the two cannot drift.

Wire format (OpenCyphal-serial style COBS framing, MAVLink-style integrity):

    0x00 | COBS( header | payload | crc16_le ) | 0x00
    header  = version u8 | msg_id u8 | seq u8 | payload_len u8
    crc16   = CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) over header + payload, then over the
              message's CRC_EXTRA byte (a hash of its field layout): a board and a supervisor
              built from different layouts fail the CRC instead of misreading fields.

All multi-byte fields are little-endian; f32 is IEEE-754 binary32.  `seq` counts frames per
direction (board frames: telemetry, ACK and PONG share one counter) and wraps at 256; telemetry
also carries a u32 sample index so gaps are measurable beyond the wrap.  Commands carry their own
host-chosen `seq`; the board ACKs with (command id, seq, result, reason) and de-duplicates a
retried command (same id and seq as the last one) by re-sending the stored ACK without re-applying.

Board identity: PONG (the answer to every ping) carries, beside the layout and suite hashes, the
board's controller names in firmware index order (`names`: ASCII, comma-separated, NUL-padded to
NAMES_LEN bytes; `encode_names` / `decode_names`).  Index i of set_controller and of the telemetry
`controller` field is the i-th name: the supervisor labels and refuses by these names, never by a
mapping of its own.

It sits in generator.core (stdlib only, imports nothing of the project) because three layers read
it: generator.codegen renders the C link code from it, sim's emulator and PIL speak it, and the
supervisor decodes it without importing the code generator.

Why one module of more than 400 lines: it is the single source of the wire format (message
table, framing, CRC, encoders, the streaming decoder and the C model the templates render);
splitting it would make two sources of one fact.
"""
from __future__ import annotations

import binascii
import functools
import hashlib
import math
import struct
from dataclasses import dataclass, field

VERSION = 1
HEADER_LEN = 4
CRC_LEN = 2
MAX_PAYLOAD = 255
MAX_FRAME = 2 + HEADER_LEN + MAX_PAYLOAD + CRC_LEN + (HEADER_LEN + MAX_PAYLOAD + CRC_LEN) // 254 + 1

NAMES_LEN = 32                  # bytes of PONG's `names` (c32): 16 one-letter names and their commas fit
# (a banded board reports one band's range names, "A,F": controller i is range names[i % R] of band
# i // R, R = len(names), n_controllers = bands x R; supervisor.safety.controller_names expands it)
_FMT = {"u8": "B", "u16": "H", "u32": "I", "i32": "i", "f32": "f", "c32": f"{NAMES_LEN}s"}
_CTYPE = {"u8": "uint8_t", "u16": "uint16_t", "u32": "uint32_t", "i32": "int32_t", "f32": "float",
          "c32": "char"}


@dataclass(frozen=True)
class Field:
    name: str
    type: str                       # u8 u16 u32 i32 f32; c32: NUL-padded ASCII of NAMES_LEN bytes
    unit: str = ""
    doc: str = ""
    lo: float | None = None         # commands: accepted range (inclusive); None = any
    hi: float | str | None = None   # a str names a firmware constant (checked by the board only)
    default: float | None = None    # pack_payload fills a missing field with it (fields added later)

    @property
    def size(self) -> int:
        return struct.calcsize("<" + _FMT[self.type])

    @property
    def ctype(self) -> str:
        return _CTYPE[self.type]

    @property
    def dim(self) -> str:
        """C array suffix of the field's declaration ('' for a scalar)."""
        return f"[{self.size}]" if self.type.startswith("c") else ""


def _offsets(fields) -> list[int]:
    """Byte offset of each field in a packed little-endian layout."""
    out, o = [], 0
    for f in fields:
        out.append(o)
        o += f.size
    return out


@dataclass(frozen=True)
class Message:
    id: int
    name: str
    sender: str                     # "board" or "host"
    doc: str
    fields: tuple = ()
    record: tuple = ()              # repeated group (telemetry samples), count in field "count"
    max_records: int = 0

    @functools.cached_property          # decoded 250 times a second: computed once
    def fmt(self) -> str:
        return "<" + "".join(_FMT[f.type] for f in self.fields)

    @functools.cached_property          # decoded 250 times a second: computed once
    def record_fmt(self) -> str:
        return "<" + "".join(_FMT[f.type] for f in self.record)

    @functools.cached_property          # decoded 250 times a second: computed once
    def fixed_len(self) -> int:
        return struct.calcsize(self.fmt)

    @functools.cached_property          # decoded 250 times a second: computed once
    def record_len(self) -> int:
        return struct.calcsize(self.record_fmt) if self.record else 0

    @property
    def offsets(self) -> list[int]:
        return _offsets(self.fields)

    @property
    def record_offsets(self) -> list[int]:
        return _offsets(self.record)

    def layout(self) -> str:
        rec = ",".join(f"{f.name}:{f.type}" for f in self.record)
        return f"{self.id}:{self.name}(" + ",".join(f"{f.name}:{f.type}" for f in self.fields) + f")[{rec}]"

    @functools.cached_property
    def crc_extra(self) -> int:
        return hashlib.sha256(self.layout().encode()).digest()[0]


# --- codes ------------------------------------------------------------------------------------
# ACCEPTED: applied by the tick (the ACK carries the sample index); DEFERRED: valid and stored,
# takes effect later (the reason says when); REJECTED: nothing changed (the reason says why).
RESULT = {"ACCEPTED": 0, "REJECTED": 1, "DEFERRED": 2}
REASON = {"NONE": 0, "BAD_LENGTH": 1, "OUT_OF_RANGE": 2, "BAD_VERSION": 3, "QUEUE_FULL": 4,
          "NOT_A_COMMAND": 5,
          "FAULT_LATCHED": 6,        # resume refused / switch deferred while a fault is latched
          "NOT_TRACKING": 7,         # plug-ins or cam scale stored while stopped: applied on resume
          "ALREADY_STOPPED": 8,      # stop while already stopping or holding: nothing to do
          "NOT_HOLDING": 9,          # resume before the stop ramp has reached the hold
          "ALREADY_TRACKING": 10,    # resume while tracking: nothing to do
          "NO_BAND": 11,             # set_condition outside every operating band: the band in force is kept
          "AT_MASTER_ANGLE": 12}     # select_cam stored: the change begins when the master passes its angle
# what the operator reads for each reason (the supervisor's text; one source)
REASON_TEXT = {"NONE": "", "BAD_LENGTH": "bad length", "OUT_OF_RANGE": "out of range",
               "BAD_VERSION": "protocol version mismatch", "QUEUE_FULL": "command queue full, retry",
               "NOT_A_COMMAND": "not a command",
               "FAULT_LATCHED": "a fault is latched: clear it first (x)",
               "NOT_TRACKING": "stopped: takes effect on resume (g)",
               "ALREADY_STOPPED": "already stopped",
               "NOT_HOLDING": "the stop ramp has not reached the hold yet: resume when HOLDING",
               "ALREADY_TRACKING": "already tracking",
               "NO_BAND": "condition outside every operating band of the suite: band kept",
               "AT_MASTER_ANGLE": "takes effect when the master passes the stated angle"}
PLUGIN_BITS = {"RC": 1, "FF": 2}
STATUS_BITS = {"SATURATED": 1, "STOPPING": 2, "HOLDING": 4, "REBASING": 8, "RC_FADING": 16,
               "SWITCHING": 32, "FF_FADING": 64,
               "LINK_LOST": 128}        # no valid host frame for the link timeout; the loop runs on
# Latched until clear_fault; each one ramps the rig to the safe hold (README "Safety supervision").
# Sensor faults (ENCODER_JUMP, ENCODER_STUCK, NONFINITE) hold open loop: the command itself ramps.
FAULT_BITS = {"ENCODER_JUMP": 1, "TRACKING": 2, "NONFINITE": 4, "OVERRUN": 8,
              "ENCODER_STUCK": 16,      # encoder unchanged while the command is far from it
              "SOFT_LIMIT": 32,         # measured position or reference beyond the soft stroke limit
              "SATURATION": 64,         # the DAC command saturated for too long
              "MASTER_SPEED": 128}      # master outside the build's speed range while tracking
STATE = {"TRACKING": 0, "STOPPING": 1, "HOLDING": 2}
# Controller selection (telemetry record field `select`; firmware hc_select.c, README "Automatic
# selection"): 0 = manual (the operator's set_controller), any other value = auto mode and why the
# controller in force (or warming up) is the one chosen for the motion's amplitude.
SELECT_REASON = {"MANUAL": 0,
                 "IN_RANGE": 1,     # the smallest valid range that covers the amplitude with margin
                 "UP": 2,           # the amplitude grew beyond the range in use: switched up
                 "DOWN": 3,         # below a smaller range's boundary x (1 - hysteresis): switched down
                 "HOLD": 4,         # a smaller range covers it, but not by the hysteresis band: kept
                 "ABOVE_ALL": 5}    # beyond every valid range: the largest one
SELECT_TEXT = {"MANUAL": "manual", "IN_RANGE": "auto: smallest range covering the motion",
               "UP": "auto: switched up, motion beyond the range in use",
               "DOWN": "auto: switched down, motion inside a smaller range",
               "HOLD": "auto: kept (hysteresis band)", "ABOVE_ALL": "auto: motion beyond every range, largest used"}

# --- messages ---------------------------------------------------------------------------------
_SAMPLE = (
    Field("ref_m", "f32", "m", "reference r[k]"),
    Field("pos_counts", "i32", "counts", "laser encoder reading"),
    Field("err_m", "f32", "m", "tracking error r - y"),
    Field("v3m_m", "f32", "m", "command to the analog loop, after saturation"),
    Field("u_rc_m", "f32", "m", "repetitive plug-in output (added to e)"),
    Field("u_ff_m", "f32", "m", "feedforward plug-in output (added to v_3m)"),
    Field("controller", "u8", "", "active controller index (0 = first generated)"),
    Field("plugins", "u8", "", "enabled plug-ins, PLUGIN_BITS"),
    Field("status", "u8", "", "STATUS_BITS (saturated = limit flag)"),
    Field("faults", "u8", "", "FAULT_BITS latched"),
    Field("select", "u8", "", "SELECT_REASON: 0 manual, else auto mode and the reason of its choice",
          default=0),
)

MESSAGES = (
    Message(0x01, "telemetry", "board", "a batch of consecutive (decimated) samples",
            fields=(Field("first_index", "u32", "samples", "sample index of the first record"),
                    Field("count", "u8", "", "records in this frame"),
                    Field("decimation", "u8", "", "ticks between records"),
                    Field("band", "u8", "", "operating band in force (set_condition; 0: the suite's first)"),
                    Field("reserved", "u8"),
                    Field("cam_scale", "f32", "", "cam scale at the first record"),
                    Field("master_speed_rps", "f32", "rev/s", "master speed at the first record"),
                    Field("first_fault", "u8", "", "FAULT_BITS: the fault that latched first (0: none)",
                          default=0)),
            record=_SAMPLE, max_records=8),
    Message(0x02, "ack", "board", "answer to every command, sent once the tick has applied it",
            fields=(Field("cmd_id", "u8"), Field("cmd_seq", "u8"), Field("result", "u8", "", "RESULT"),
                    Field("reason", "u8", "", "REASON"),
                    Field("applied_index", "u32", "samples",
                          "sample index of the tick that applied (or deferred) it; 0 when rejected", default=0))),
    Message(0x03, "pong", "board", "answer to ping: identity and state",
            fields=(Field("token", "u32", "", "echo of the ping token"),
                    Field("layout_hash", "u32", "", "protocol LAYOUT_HASH of the board"),
                    Field("suite_hash", "u32", "", "first 32 bits of the suite hash"),
                    Field("sample_index", "u32", "samples"),
                    Field("n_controllers", "u8"), Field("controller", "u8"),
                    Field("state", "u8", "", "STATE"), Field("faults", "u8", "", "FAULT_BITS"),
                    Field("first_fault", "u8", "", "FAULT_BITS: the fault that latched first (0: none)",
                          default=0),
                    Field("names", "c32", "", "the board's controller names in index order, "
                          "comma-separated ASCII, NUL-padded (encode_names)", default=b""),
                    Field("scale_target", "f32", "", "the cam scale the board slews to (set_cam_scale)",
                          default=0.0),
                    Field("scale_rate", "f32", "1/s", "the cam scale's slew rate in force (set_scale_rate)",
                          default=0.0))),
    Message(0x10, "set_controller", "host", "switch the feedback controller (bumpless)",
            fields=(Field("index", "u8", "", "0 .. n_controllers-1", lo=0, hi="n_controllers - 1"),)),
    Message(0x11, "set_plugins", "host", "enable plug-ins (bumpless fade)",
            fields=(Field("flags", "u8", "", "PLUGIN_BITS", lo=0, hi=3),)),
    Message(0x12, "set_cam_scale", "host", "cam scale target (rate-limited)",
            fields=(Field("scale", "f32", "", "0 .. 1", lo=0.0, hi=1.0),)),
    Message(0x13, "stop", "host", "ramp to the safe hold and stay there"),
    Message(0x14, "clear_fault", "host", "clear latched fault bits (does not resume)",
            fields=(Field("mask", "u8", "", "FAULT_BITS to clear", lo=0, hi=255),)),
    Message(0x15, "ping", "host", "heartbeat; answered by pong",
            fields=(Field("token", "u32"),)),
    Message(0x16, "set_decimation", "host", "telemetry: one record every `factor` ticks",
            fields=(Field("factor", "u8", "ticks", "1 .. 200", lo=1, hi=200),)),
    Message(0x17, "resume", "host", "resume tracking from the hold (the cam scale ramps up from 0); "
            "refused while a fault is latched"),
    Message(0x18, "auto_select", "host", "automatic controller selection from the motion's amplitude "
            "(cam amplitude x scale, with hysteresis; bumpless switches); set_controller returns to manual"),
    Message(0x19, "set_scale_rate", "host", "slew rate of the cam scale towards its target, for the slew in "
            "progress and later ones (the board then ramps, and its preview knows the ramp); above the "
            "build's maximum (scale_rate_per_s): rejected, out of range",
            fields=(Field("rate", "f32", "1/s", "1e-4 .. the build's scale_rate_per_s", lo=1e-4, hi=100.0),)),
    Message(0x1A, "set_condition", "host", "the operating condition the machine measures: the band whose ranges "
            "hold it is put in force (in auto mode the selection then picks that band's controller for the "
            "motion, through the bumpless switch; in manual mode the same range of the new band); outside "
            "every band: rejected (NO_BAND) and the band in force is kept",
            fields=(Field("oil_temp_c", "f32", "deg C", "oil temperature sensor", lo=-20.0, hi=120.0),
                    Field("tool_mass_kg", "f32", "kg", "moving mass with the tool in use", lo=0.01, hi=1e4))),
    # issue 29 item 3 (docs/camming.md "Table change"): its own entry, additive
    Message(0x1C, "select_cam", "host", "change to cam table `index` when the master next passes `at_rev`, "
            "blended over the build's cam_blend_rev (bumpless; the repetitive memory carries over); while "
            "stopped: selected at once, used on resume; during a blend: rejected, retry",
            fields=(Field("index", "u8", "", "0 .. n_cam_tables-1", lo=0, hi="n_cam_tables - 1"),
                    Field("at_rev", "f32", "rev", "master angle of the change, 0 .. 1", lo=0.0, hi=1.0))),
)
# The board's telemetry: the tick captures one sample a record (the record fields plus the frame
# fields below, which the frame takes from its first sample); the background packs consecutive
# samples that agree on TLM_BATCH_KEYS into one frame.  hc_sample_t and the copy into the frame are
# rendered from these (firmware_templates/hc_shared.h.j2, hc_link.c.j2).
TLM_PER_FRAME = ("first_index", "count", "reserved")     # set by the packer, not by the tick
TLM_BATCH_KEYS = ("decimation", "first_fault", "band")
BY_ID = {m.id: m for m in MESSAGES}
BY_NAME = {m.name: m for m in MESSAGES}
LAYOUT_HASH = int.from_bytes(hashlib.sha256(
    (f"v{VERSION};" + ";".join(m.layout() for m in MESSAGES)).encode()).digest()[:4], "little")


def encode_names(names) -> bytes:
    """Controller names as PONG's `names` field: 'F,A' (ASCII), at most NAMES_LEN - 1 bytes (the
    firmware stores it as a C string).  ValueError names the problem."""
    names = [str(n) for n in names]
    for n in names:
        if not n or "," in n or not n.isascii() or not n.isprintable():
            raise ValueError(f"controller name {n!r}: give printable ASCII without commas")
    raw = ",".join(names).encode("ascii")
    if len(raw) > NAMES_LEN - 1:
        raise ValueError(f"controller names {','.join(names)!r} take {len(raw)} bytes; "
                         f"the board reports at most {NAMES_LEN - 1}")
    return raw


def decode_names(raw: bytes) -> list[str]:
    """PONG's `names` field as a list, index order ([] if the board sent none)."""
    text = bytes(raw).split(b"\x00", 1)[0].decode("ascii", "replace")
    return text.split(",") if text else []


# --- framing ----------------------------------------------------------------------------------
def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (check value 0x29B1 for b'123456789')."""
    return binascii.crc_hqx(data, crc)


def cobs_encode(data: bytes) -> bytes:
    out = bytearray()
    for block in data.split(b"\x00"):
        while len(block) >= 254:
            out += b"\xff" + block[:254]
            block = block[254:]
        out += bytes([len(block) + 1]) + block
    # a block of exactly 254 bytes followed by end-of-data still needs its phantom zero removed
    return bytes(out)


def _cobs_decode_py(data: bytes) -> bytes | None:
    """None if the stuffing is inconsistent (a code runs past the end: truncation)."""
    out = bytearray()
    i, n = 0, len(data)
    while i < n:
        code = data[i]
        if code == 0 or i + code > n:
            return None
        out += data[i + 1:i + code]
        i += code
        if code != 0xFF and i < n:
            out.append(0)
    return bytes(out)


try:                                  # the `cobs` package's C extension: ~150x faster
    from cobs.cobs import DecodeError as _CobsError
    from cobs.cobs import decode as _cobs_c
except ImportError:                   # pragma: no cover - the pure-Python decoder is the same
    _cobs_c = None


def cobs_decode(data: bytes) -> bytes | None:
    """COBS-decode one frame (without delimiters); None if the stuffing is inconsistent (a code
    runs past the end, or a zero byte inside: truncation or corruption)."""
    if _cobs_c is None:
        return _cobs_decode_py(data)
    try:
        return _cobs_c(data)
    except _CobsError:
        return None


def encode_frame(msg_id: int, seq: int, payload: bytes, version: int = VERSION,
                 crc_extra: int | None = None) -> bytes:
    """Raw frame; crc_extra defaults to the message's own (tests pass others to forge frames)."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    if crc_extra is None:
        crc_extra = BY_ID[msg_id].crc_extra if msg_id in BY_ID else 0
    body = bytes([version & 0xFF, msg_id & 0xFF, seq & 0xFF, len(payload)]) + payload
    crc = crc16(bytes([crc_extra]), crc16(body))
    return b"\x00" + cobs_encode(body + struct.pack("<H", crc)) + b"\x00"


def _check_range(msg: Message, values: dict) -> None:
    for f in msg.fields:
        v = values[f.name]
        if f.type.startswith("c") and not isinstance(v, (bytes, bytearray)):
            raise ValueError(f"{msg.name}.{f.name} must be bytes, got {type(v).__name__}")
        if f.type == "f32" and not math.isfinite(v):
            raise ValueError(f"{msg.name}.{f.name} must be finite, got {v}")


def pack_payload(msg: Message, values: dict, records: list[dict] | None = None) -> bytes:
    missing = [f.name for f in msg.fields
               if f.name not in values and f.name != "count" and f.default is None]
    if missing:
        raise ValueError(f"{msg.name}: missing fields {missing}")
    vals = {f.name: f.default for f in msg.fields if f.default is not None}
    vals.update(values)
    if msg.record:
        records = list(records or [])
        if len(records) > msg.max_records:
            raise ValueError(f"{msg.name}: at most {msg.max_records} records, got {len(records)}")
        vals["count"] = len(records)
    _check_range(msg, vals)
    out = struct.pack(msg.fmt, *(vals[f.name] for f in msg.fields))
    for r in records or []:
        out += struct.pack(msg.record_fmt, *(r[f.name] if f.name in r or f.default is None else f.default
                                             for f in msg.record))
    return out


def encode(name: str, seq: int, records: list[dict] | None = None, **values) -> bytes:
    msg = BY_NAME[name]
    return encode_frame(msg.id, seq, pack_payload(msg, values, records))


def encode_set_controller(seq: int, index: int) -> bytes:
    return encode("set_controller", seq, index=index)


def encode_set_plugins(seq: int, rc: bool, ff: bool) -> bytes:
    return encode("set_plugins", seq, flags=(PLUGIN_BITS["RC"] if rc else 0) | (PLUGIN_BITS["FF"] if ff else 0))


def encode_set_cam_scale(seq: int, scale: float) -> bytes:
    return encode("set_cam_scale", seq, scale=scale)


def encode_set_scale_rate(seq: int, rate_per_s: float) -> bytes:
    return encode("set_scale_rate", seq, rate=rate_per_s)


def encode_select_cam(seq: int, index: int, at_rev: float) -> bytes:
    return encode("select_cam", seq, index=index, at_rev=at_rev)


def encode_stop(seq: int) -> bytes:
    return encode("stop", seq)


def encode_clear_fault(seq: int, mask: int = 0xFF) -> bytes:
    return encode("clear_fault", seq, mask=mask)


def encode_ping(seq: int, token: int) -> bytes:
    return encode("ping", seq, token=token)


def encode_resume(seq: int) -> bytes:
    return encode("resume", seq)


def encode_auto_select(seq: int) -> bytes:
    return encode("auto_select", seq)


def encode_set_condition(seq: int, oil_temp_c: float, tool_mass_kg: float) -> bytes:
    return encode("set_condition", seq, oil_temp_c=oil_temp_c, tool_mass_kg=tool_mass_kg)


def encode_set_decimation(seq: int, factor: int) -> bytes:
    return encode("set_decimation", seq, factor=factor)


def encode_telemetry(seq: int, first_index: int, records: list[dict], decimation: int = 1,
                     cam_scale: float = 1.0, master_speed_rps: float = 10.0, first_fault: int = 0,
                     band: int = 0) -> bytes:
    return encode("telemetry", seq, records=records, first_index=first_index, decimation=decimation,
                  reserved=0, cam_scale=cam_scale, master_speed_rps=master_speed_rps,
                  first_fault=first_fault, band=band)


# --- streaming decoder ------------------------------------------------------------------------
@dataclass
class Frame:
    msg: Message
    seq: int
    values: dict
    records: list = field(default_factory=list)

    @property
    def name(self) -> str:
        return self.msg.name


@dataclass
class DecoderStats:
    frames: int = 0
    crc_errors: int = 0
    truncated: int = 0
    length_errors: int = 0      # header length disagrees with the message layout
    version_errors: int = 0
    unknown_id: int = 0
    oversize: int = 0           # ran past MAX_FRAME with no delimiter
    seq_gaps: int = 0           # frames missing according to seq
    duplicates: int = 0         # identical frame repeated (dropped)
    garbage_bytes: int = 0


class FrameDecoder:
    """Feed it bytes as they arrive; it returns the intact frames in order.

    Resynchronises on every 0x00: a corrupted, truncated or garbage run costs only itself.  An
    identical repeat of the last frame (same seq and bytes) is dropped as a duplicate.  `sender`
    ("board" for the supervisor, "host" for a board emulator, None for both): intact frames of the
    other sender are counted as unknown_id and dropped.
    """

    def __init__(self, sender: str | None = "board", messages=None):
        self.sender = sender
        self._by_id = BY_ID if messages is None else {m.id: m for m in messages}   # PIL_MESSAGES: the PIL link
        self.stats = DecoderStats()
        self._buf = bytearray()
        self._discarding = False
        self._last_seq: int | None = None
        self._last_body: bytes | None = None
        self._joined = False            # a delimiter seen: what came before it was a partial frame

    def feed(self, data: bytes) -> list[Frame]:
        out: list[Frame] = []
        parts = bytes(data).split(b"\x00")
        for i, part in enumerate(parts):
            last = i == len(parts) - 1
            if not self._discarding:
                self._buf += part
                if len(self._buf) > MAX_FRAME:
                    self.stats.oversize += 1
                    self.stats.garbage_bytes += len(self._buf)
                    self._buf.clear()
                    self._discarding = True
            else:
                self.stats.garbage_bytes += len(part)
            if last:
                break
            # a delimiter: close the current frame
            if not self._joined:
                # the bytes before the first delimiter are the tail of a frame sent before this
                # decoder joined the stream: not a frame, so not a truncated one
                self._joined = True
                self.stats.garbage_bytes += len(self._buf)
                self._buf.clear()
            if self._buf and not self._discarding:
                frame = self._decode(bytes(self._buf))
                if frame is not None:
                    out.append(frame)
            self._buf.clear()
            self._discarding = False
        return out

    def _reject(self, counter: str, n: int) -> None:
        setattr(self.stats, counter, getattr(self.stats, counter) + 1)
        self.stats.garbage_bytes += n

    def _decode(self, raw: bytes) -> Frame | None:
        body = cobs_decode(raw)
        if body is None or len(body) < HEADER_LEN + CRC_LEN:
            self._reject("truncated", len(raw))
            return None
        version, msg_id, seq, plen = body[0], body[1], body[2], body[3]
        if len(body) < HEADER_LEN + plen + CRC_LEN:
            self._reject("truncated", len(raw))
            return None
        if len(body) > HEADER_LEN + plen + CRC_LEN:
            self._reject("length_errors", len(raw))
            return None
        msg = self._by_id.get(msg_id)
        extra = msg.crc_extra if msg is not None else 0
        (crc_rx,) = struct.unpack_from("<H", body, HEADER_LEN + plen)
        if crc16(bytes([extra]), crc16(body[:HEADER_LEN + plen])) != crc_rx:
            self._reject("crc_errors", len(raw))
            return None
        if msg is None or (self.sender is not None and msg.sender != self.sender):
            self._reject("unknown_id", len(raw))
            return None
        if version != VERSION:
            self._reject("version_errors", len(raw))
            return None
        payload = body[HEADER_LEN:HEADER_LEN + plen]
        try:
            values, records = unpack_payload(msg, payload)
        except ValueError:
            self._reject("length_errors", len(raw))
            return None
        if not self._accept(seq, body):
            return None
        return Frame(msg, seq, values, records)

    def _accept(self, seq: int, body: bytes) -> bool:
        """A valid frame's sequence accounting: False for a repeat of the last frame (a duplicate),
        else counts the sequence gap and the frame."""
        if self._last_seq is not None and seq == self._last_seq and body == self._last_body:
            self.stats.duplicates += 1
            return False
        if self._last_seq is not None:
            self.stats.seq_gaps += (seq - self._last_seq - 1) % 256
        self._last_seq, self._last_body = seq, body
        self.stats.frames += 1
        return True


def unpack_payload(msg: Message, payload: bytes) -> tuple[dict, list[dict]]:
    if len(payload) < msg.fixed_len:
        raise ValueError(f"{msg.name}: payload {len(payload)} < {msg.fixed_len} bytes")
    values = dict(zip((f.name for f in msg.fields), struct.unpack_from(msg.fmt, payload)))
    records = []
    if msg.record:
        n = values["count"]
        if n > msg.max_records or len(payload) != msg.fixed_len + n * msg.record_len:
            raise ValueError(f"{msg.name}: {n} records do not fit {len(payload)} bytes")
        names = [f.name for f in msg.record]
        for j in range(n):
            rec = struct.unpack_from(msg.record_fmt, payload, msg.fixed_len + j * msg.record_len)
            records.append(dict(zip(names, rec)))
    elif len(payload) != msg.fixed_len:
        raise ValueError(f"{msg.name}: payload {len(payload)} != {msg.fixed_len} bytes")
    return values, records


# --- processor-in-the-loop link (hydracam pil; sim/boards/pil.py and firmware_templates/hc_hal_qemu.c.j2) ---
# A second link, beside the telemetry one: the host's rig model <-> the target's HAL, one frame each
# way per 0.5 ms sample, on the emulated board's UART1.  Same framing, CRC and CRC_EXTRA as above;
# its own message table (PIL_MESSAGES), so the telemetry link's LAYOUT_HASH is unchanged.
PIL_REJECT = {"CRC": 1, "TRUNCATED": 2, "LENGTH": 3, "SEQUENCE": 4, "UNKNOWN_ID": 5, "OVERSIZE": 6}
PIL_MESSAGES = (
    Message(0x20, "pil_input", "host", "sensor readings for the target's hc_step of sample `index`",
            fields=(Field("index", "u32", "samples", "sample index k (0: the first hc_step)"),
                    Field("encoder_counts", "i32", "counts", "laser encoder reading before tick k"),
                    Field("master_counts", "u32", "counts", "master angle, 0 .. master_cpr - 1"))),
    Message(0x21, "pil_output", "board", "what the target's hc_step wrote for sample `tick`",
            fields=(Field("tick", "u32", "samples", "hc_signals()->sample_index of this hc_step"),
                    Field("input_index", "u32", "samples", "index of the pil_input this step read"),
                    Field("v3m_m", "f32", "m", "command written to the DAC"),
                    Field("step_counts", "u32", "SysTick counts", "time in hc_step on the 25 MHz clock"),
                    Field("status", "u8", "", "STATUS_BITS"), Field("faults", "u8", "", "FAULT_BITS"),
                    Field("controller", "u8", "", "active controller index"),
                    Field("rx_errors", "u8", "", "pil_input frames rejected so far (wraps)"))),
    Message(0x22, "pil_reject", "board", "a pil_input frame the target could not use (nothing stepped)",
            fields=(Field("expected_index", "u32", "samples", "the sample the target waits for"),
                    Field("reason", "u8", "", "PIL_REJECT"))),
)
PIL_BY_NAME = {m.name: m for m in PIL_MESSAGES}
PIL_LAYOUT_HASH = int.from_bytes(hashlib.sha256(
    (f"pil-v{VERSION};" + ";".join(m.layout() for m in PIL_MESSAGES)).encode()).digest()[:4], "little")


def encode_pil(name: str, seq: int, **values) -> bytes:
    msg = PIL_BY_NAME[name]
    return encode_frame(msg.id, seq, pack_payload(msg, values), crc_extra=msg.crc_extra)


def pil_c_model() -> dict:
    """The PIL messages for the qemu board's HAL template: ids, CRC_EXTRA, offsets, lengths."""
    return {"layout_hash": PIL_LAYOUT_HASH, "reject": PIL_REJECT,
            "messages": {m.name: {"id": m.id, "crc_extra": m.crc_extra, "len": m.fixed_len,
                                  "off": dict(zip((f.name for f in m.fields), m.offsets))}
                         for m in PIL_MESSAGES}}


def _command_arg(m: Message) -> str | None:
    """Where the board's command parser puts a host message's argument (the C lvalue), '' for none.

    The tick's command queue carries one u8 (`arg`) or one f32 (`farg`), or two f32 (`farg`,
    `farg2`: set_condition), or a u8 and an f32 (`arg`, `farg2`: select_cam); ping's token is answered by the background at once (PONG) and never
    queued."""
    if m.name == "ping":
        return "*ping_token"
    if not m.fields:
        return ""
    if len(m.fields) == 1 and m.fields[0].type in ("u8", "f32"):
        return "cmd->farg" if m.fields[0].type == "f32" else "cmd->arg"
    if len(m.fields) == 2 and all(f.type == "f32" for f in m.fields):
        return "cmd->farg"
    if [f.type for f in m.fields] == ["u8", "f32"]:
        return "cmd->arg"                   # and the f32 to farg2 (select_cam)
    raise ValueError(f"host message {m.name}: the board's command queue carries one u8 or f32 argument, "
                     f"got {', '.join(f.name + ':' + f.type for f in m.fields)}")


def c_model() -> dict:
    """What the C template needs: messages with offsets, C types, ranges and codes."""
    def fields(fs, offs):
        return [{"name": f.name, "type": f.type, "ctype": f.ctype, "dim": f.dim, "size": f.size, "offset": o,
                 "unit": f.unit, "doc": f.doc, "lo": f.lo, "hi": f.hi} for f, o in zip(fs, offs)]
    tlm = BY_NAME["telemetry"]
    host = [m for m in MESSAGES if m.sender == "host"]
    longest_host = max(HEADER_LEN + m.fixed_len + CRC_LEN for m in host)
    return {
        "sample": {"frame": [f for f in fields(tlm.fields, tlm.offsets) if f["name"] not in TLM_PER_FRAME],
                   "record": fields(tlm.record, tlm.record_offsets), "batch_keys": list(TLM_BATCH_KEYS)},
        "commands": [{"name": m.name, "arg": _command_arg(m),
                      "field": m.fields[0].name if m.fields else "",
                      "field2": m.fields[1].name if len(m.fields) == 2 and m.name != "ping" else ""}
                     for m in host],
        "tlm_max_payload": tlm.fixed_len + tlm.max_records * tlm.record_len,
        # COBS adds one byte per 254 and the leading code byte; delimiters are not stored
        "max_host_frame": longest_host + longest_host // 254 + 1,
        "version": VERSION, "layout_hash": LAYOUT_HASH, "header_len": HEADER_LEN,
        "messages": [{"id": m.id, "name": m.name, "sender": m.sender, "doc": m.doc,
                      "crc_extra": m.crc_extra, "fixed_len": m.fixed_len, "record_len": m.record_len,
                      "max_records": m.max_records, "fields": fields(m.fields, m.offsets),
                      "record": fields(m.record, m.record_offsets)} for m in MESSAGES],
        "result": RESULT, "reason": REASON, "plugin_bits": PLUGIN_BITS, "status_bits": STATUS_BITS,
        "fault_bits": FAULT_BITS, "state": STATE, "select_reason": SELECT_REASON, "names_len": NAMES_LEN,
        "char_types": sorted({f.type for m in MESSAGES if m.sender == "board" for f in m.fields
                              if f.type.startswith("c")}),
        "board_types": sorted({f.type for m in MESSAGES if m.sender == "board" for f in (*m.fields, *m.record)}),
    }
