"""Protocol: framing, CRC, round trips, and a decoder that resynchronises after any damage."""
import struct
from dataclasses import replace

import pytest
from hypothesis import given, settings, strategies as st

from generator.core import wire as pr


def test_crc_check_value_and_cobs():
    assert pr.crc16(b"123456789") == 0x29B1
    for data in (b"", b"\x00", b"\x00\x00", b"a" * 253, b"a" * 254, b"a" * 255, bytes(range(256)) * 2):
        enc = pr.cobs_encode(data)
        assert b"\x00" not in enc
        assert pr.cobs_decode(enc) == data
    assert pr.cobs_decode(b"\x05ab") is None          # code runs past the end: truncated


def test_layout_hash_and_crc_extra_are_stable_and_distinct():
    assert len(pr.BY_ID) == len(pr.MESSAGES)
    assert 0 <= pr.LAYOUT_HASH < 2 ** 32
    assert all(0 <= m.crc_extra < 256 for m in pr.MESSAGES)


def _misreadable_variants(m):
    """Layouts a peer could hold that decode this message's bytes without a length error: one
    field retyped to another of the same size (f32/u32/i32), or two neighbouring fields of the
    same size swapped, in the fixed part or in the repeated record."""
    same_size = {"u32": ("i32", "f32"), "i32": ("u32", "f32"), "f32": ("u32", "i32")}
    for group in ("fields", "record"):
        fs = getattr(m, group)
        for i, f in enumerate(fs):
            for t in same_size.get(f.type, ()):
                yield f"{group} {f.name} as {t}", replace(m, **{group: fs[:i] + (replace(f, type=t),) + fs[i + 1:]})
            if i + 1 < len(fs) and fs[i + 1].size == f.size:
                swapped = fs[:i] + (fs[i + 1], f) + fs[i + 2:]
                yield f"{group} {f.name}<->{fs[i + 1].name}", replace(m, **{group: swapped})


def test_crc_extra_changes_with_the_layout_and_fails_the_crc():
    # a peer whose table differs from ours in a way the bytes cannot show (same sizes) must get
    # another CRC_EXTRA byte, so that its frames fail the CRC instead of being misdecoded
    variants = [(m, label, v) for m in pr.MESSAGES for label, v in _misreadable_variants(m)]
    assert len(variants) >= 30
    same = [f"{m.name}: {label}" for m, label, v in variants if v.crc_extra == m.crc_extra]
    assert not same, f"CRC_EXTRA unchanged by a layout change: {same}"
    # end to end: a set_cam_scale frame from a peer that holds `scale` as u32 is a CRC error here
    m = pr.BY_NAME["set_cam_scale"]
    peer = replace(m, fields=tuple(replace(f, type="u32") if f.name == "scale" else f for f in m.fields))
    frame = pr.encode_frame(m.id, 1, struct.pack(peer.fmt, 1065353216), crc_extra=peer.crc_extra)
    dec = pr.FrameDecoder(sender="host")
    assert dec.feed(frame) == [] and dec.stats.crc_errors == 1
    # ... and the same bytes with our own extra byte decode (the payload itself is valid)
    (ok,) = pr.FrameDecoder(sender="host").feed(pr.encode_frame(m.id, 1, struct.pack(peer.fmt, 1065353216)))
    assert ok.values["scale"] == 1.0


def _records(n):
    return [{"ref_m": 1e-3 * j, "pos_counts": -j, "err_m": 1e-6, "v3m_m": 2e-3, "u_rc_m": 0.0,
             "u_ff_m": 1e-4, "controller": 2, "plugins": 3, "status": 1, "faults": 0} for j in range(n)]


def test_round_trip_every_message():
    frames = [
        pr.encode_telemetry(0, 1000, _records(8), decimation=2, cam_scale=0.5, master_speed_rps=10.0),
        pr.encode("ack", 1, cmd_id=0x10, cmd_seq=7, result=1, reason=2),
        pr.encode("pong", 2, token=99, layout_hash=pr.LAYOUT_HASH, suite_hash=5, sample_index=3,
                  n_controllers=6, controller=5, state=0, faults=0),
        pr.encode("pong", 3, token=1, layout_hash=pr.LAYOUT_HASH, suite_hash=5, sample_index=4,
                  n_controllers=2, controller=0, state=0, faults=0, names=pr.encode_names(["F", "A"])),
    ]
    dec = pr.FrameDecoder()
    out = dec.feed(b"".join(frames))
    assert [f.name for f in out] == ["telemetry", "ack", "pong", "pong"]
    assert pr.decode_names(out[2].values["names"]) == [] and pr.decode_names(out[3].values["names"]) == ["F", "A"]
    t = out[0]
    assert t.values["first_index"] == 1000 and t.values["count"] == 8 and t.values["decimation"] == 2
    assert t.records[3]["pos_counts"] == -3
    assert t.records[5]["ref_m"] == pytest.approx(5e-3, rel=1e-7)
    assert out[1].values == {"cmd_id": 0x10, "cmd_seq": 7, "result": 1, "reason": 2, "applied_index": 0}
    assert dec.stats.frames == 4 and dec.stats.crc_errors == 0 and dec.stats.seq_gaps == 0
    # commands round trip too (decoded as the board would)
    for fr, name in ((pr.encode_set_controller(3, 2), "set_controller"), (pr.encode_stop(4), "stop"),
                     (pr.encode_set_cam_scale(5, 0.75), "set_cam_scale"), (pr.encode_ping(6, 42), "ping")):
        (got,) = pr.FrameDecoder(sender="host").feed(fr)
        assert got.name == name


def test_max_frame_fits_and_rates():
    fr = pr.encode_telemetry(0, 0, _records(8))
    assert len(fr) <= pr.MAX_FRAME
    # 2 kHz in batches of 8 at 921600 baud (10 bits a byte) uses less than 70 % of the link
    assert len(fr) * 250 / 92160 < 0.7
    with pytest.raises(ValueError):
        pr.encode_telemetry(0, 0, _records(9))


def test_counters_for_each_kind_of_damage():
    good = pr.encode_set_plugins(1, True, False)
    dec = pr.FrameDecoder(sender="host")
    flipped = bytearray(good)
    flipped[4] ^= 0x10
    wrong_version = pr.encode_frame(0x11, 2, b"\x01", version=9)
    assert dec.feed(bytes(flipped)) == []
    assert dec.feed(good[:-4] + b"\x00") == []           # truncated
    assert dec.feed(wrong_version) == []
    assert dec.feed(b"\x01" * 400) == []                  # oversize garbage
    assert len(dec.feed(b"\x00" + good)) == 1
    assert dec.feed(good) == []                           # identical repeat
    assert dec.stats.crc_errors == 1 and dec.stats.truncated == 1 and dec.stats.version_errors == 1
    assert dec.stats.oversize == 1 and dec.stats.duplicates == 1 and dec.stats.frames == 1
    assert len(dec.feed(pr.encode_set_plugins(5, True, True))) == 1
    assert dec.stats.seq_gaps == 3                        # seq 1 -> 5


def test_streaming_byte_by_byte():
    frames = [pr.encode_telemetry(i, 8 * i, _records(8)) for i in range(5)]
    dec = pr.FrameDecoder()
    got = []
    for b in b"".join(frames):
        got += dec.feed(bytes([b]))
    assert [f.values["first_index"] for f in got] == [0, 8, 16, 24, 32]


DAMAGE = st.sampled_from(["none", "garbage_before", "flip", "truncate", "duplicate"])


@settings(max_examples=150, deadline=None, derandomize=True)
@given(st.lists(st.tuples(DAMAGE, st.binary(min_size=1, max_size=40), st.integers(0, 10 ** 6),
                          st.integers(1, 8)), min_size=1, max_size=30))
def test_every_intact_frame_comes_out_in_order(plan):
    """Garbage, bit flips, truncation and duplication cost only the damaged frame."""
    stream = bytearray()
    expected = []
    for seq, (damage, junk, where, nrec) in enumerate(plan):
        fr = pr.encode_telemetry(seq, 8 * seq, _records(nrec))
        if damage == "garbage_before":
            stream += junk
        if damage == "flip":
            body = bytearray(fr)
            i = 1 + where % (len(body) - 2)             # inside the frame, not its delimiters
            body[i] ^= 1 << (where % 8)
            stream += body
            continue
        if damage == "truncate":
            stream += fr[:1 + where % (len(fr) - 2)]      # cut before the closing delimiter
            continue
        stream += fr
        expected.append(seq)
        if damage == "duplicate":
            stream += fr
    dec = pr.FrameDecoder()
    got = [f.seq for f in dec.feed(bytes(stream)) if f.name == "telemetry"]
    assert got == expected
    assert dec.stats.frames == len(expected)
    if expected:       # damaged frames between the first and the last intact one show as gaps
        assert dec.stats.seq_gaps == expected[-1] - expected[0] + 1 - len(expected)


def test_field_ranges_are_exposed_to_c():
    model = pr.c_model()
    by = {m["name"]: m for m in model["messages"]}
    assert by["set_decimation"]["fields"][0]["lo"] == 1
    assert by["telemetry"]["record_len"] == struct.calcsize(pr.BY_NAME["telemetry"].record_fmt) == 29
    # a full batch still fits one frame's payload
    assert by["telemetry"]["fixed_len"] + 29 * by["telemetry"]["max_records"] <= pr.MAX_PAYLOAD


def test_controller_names_fit_the_pong_or_are_refused():
    assert pr.encode_names("ABCDEFGHIJKLMNOP") == b"A,B,C,D,E,F,G,H,I,J,K,L,M,N,O,P"    # 16 letters: 31 bytes
    assert pr.decode_names(pr.encode_names(["F", "A"]) + b"\0" * 10) == ["F", "A"]
    for bad in (["A,B"], [""], ["\u00c4"], ["LONGNAME"] * 4):
        with pytest.raises(ValueError):
            pr.encode_names(bad)
