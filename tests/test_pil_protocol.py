"""The PIL frames of generator/core/wire.py (no QEMU needed): same family, own message table."""
from generator.core import wire as pr


def test_pil_frames_round_trip_and_stay_off_the_telemetry_link():
    f = pr.encode_pil("pil_input", 7, index=123456, encoder_counts=-42, master_counts=12799)
    (fr,) = pr.FrameDecoder("host", pr.PIL_MESSAGES).feed(f)
    assert fr.name == "pil_input" and fr.seq == 7
    assert fr.values == {"index": 123456, "encoder_counts": -42, "master_counts": 12799}
    # the board's telemetry decoder does not take a PIL frame for one of its own
    dec = pr.FrameDecoder(None)
    assert dec.feed(f) == [] and dec.stats.crc_errors == 1
    # a PIL frame is not a telemetry-link message: the telemetry layout hash does not include it
    assert not set(m.id for m in pr.PIL_MESSAGES) & set(pr.BY_ID)


def test_pil_frame_crc_catches_a_flipped_bit_and_a_layout_mismatch():
    f = bytearray(pr.encode_pil("pil_output", 1, tick=5, input_index=5, v3m_m=0.001, step_counts=9000,
                                status=0, faults=0, controller=2, rx_errors=0))
    f[8] ^= 0x04
    dec = pr.FrameDecoder("board", pr.PIL_MESSAGES)
    assert dec.feed(bytes(f)) == [] and dec.stats.crc_errors == 1
    # the same bytes under another message's CRC_EXTRA: rejected, not misread
    msg = pr.PIL_BY_NAME["pil_reject"]
    forged = pr.encode_frame(msg.id, 2, pr.pack_payload(msg, {"expected_index": 1, "reason": 1}), crc_extra=0)
    assert dec.feed(forged) == [] and dec.stats.crc_errors == 2


def test_pil_c_model_offsets_match_the_python_layout():
    cm = pr.pil_c_model()
    for m in pr.PIL_MESSAGES:
        e = cm["messages"][m.name]
        assert (e["id"], e["crc_extra"], e["len"]) == (m.id, m.crc_extra, m.fixed_len)
        assert list(e["off"].values()) == m.offsets
