"""Command bookkeeping and refusals without a board: pending, retried with the same seq, timeout."""
from generator.core import wire as pr
from supervisor import safety
from supervisor.commands import CommandDesk
from supervisor.state import BoardInfo, LinkInfo


def test_pending_retry_timeout_and_ack():
    t = [0.0]
    desk = CommandDesk(retry_s=0.25, timeout_s=1.0, clock=lambda: t[0])
    c = desk.file("controller C", pr.encode_set_controller, 1)
    first = desk.outbox()
    assert first == [c.frame] and c.status == "pending" and "pending" in desk.lines()[-1]
    t[0] = 0.3
    assert desk.outbox() == [c.frame]                  # a retry is the same frame, same seq
    t[0] = 1.2
    assert desk.outbox() == [] and c.status == "timeout" and "no acknowledgement yet" in desk.lines()[-1]
    d = desk.file("stop", pr.encode_stop)
    desk.outbox()
    t[0] = 1.25
    assert desk.on_ack({"cmd_id": 0x13, "cmd_seq": d.seq, "result": 0, "reason": 0}) is d
    assert d.status == "accepted" and abs(d.latency_s - 0.05) < 1e-9
    e = desk.file("scale", pr.encode_set_cam_scale, 0.5)
    assert desk.on_ack({"cmd_id": 0x12, "cmd_seq": e.seq, "result": 1, "reason": 2}).status == "rejected"
    assert "out of range" in desk.lines()[-1]


def test_late_ack_is_not_a_failure_and_deferred_says_why():
    t = [0.0]
    changes = []
    desk = CommandDesk(retry_s=0.25, timeout_s=1.0, clock=lambda: t[0], on_change=lambda c: changes.append(c.status))
    c = desk.file("stop", pr.encode_stop)
    desk.outbox()
    t[0] = 1.1
    desk.outbox()
    assert c.status == "timeout"
    t[0] = 2.5                          # the board applied it; its ACK arrives 2.5 s after sending
    assert desk.on_ack({"cmd_id": 0x13, "cmd_seq": c.seq, "result": 0, "reason": 0, "applied_index": 777}) is c
    assert c.status == "accepted" and c.late and c.applied_index == 777
    assert desk.lines()[-1] == "stop: applied at sample 777, late ACK after 2500 ms"
    assert desk.on_ack({"cmd_id": 0x13, "cmd_seq": c.seq, "result": 0, "reason": 0}) is None   # once only
    d = desk.file("cam scale 0.5", pr.encode_set_cam_scale, 0.5)
    desk.outbox()
    desk.on_ack({"cmd_id": 0x12, "cmd_seq": d.seq, "result": pr.RESULT["DEFERRED"],
                 "reason": pr.REASON["NOT_TRACKING"], "applied_index": 900})
    assert d.status == "deferred" and "takes effect on resume" in desk.lines()[-1]
    assert changes == ["pending", "timeout", "accepted", "pending", "deferred"]
    rec = c.record()
    assert rec["seq"] == c.seq and rec["rtt_s"] == 2.5 and rec["applied_index"] == 777 and rec["late"]


def test_refusals_name_their_reason():
    up = LinkInfo(connected=True)
    b = BoardInfo(n_controllers=3, controller=0, controller_names=["A", "C", "F"])
    assert safety.check_controller("B", b, up)[0] == "controller B was not generated (this board has A, C, F)"
    assert safety.check_controller("C", b, up) == (None, 1)
    # the board's own order, not the sorted one: a board generated with --controllers F,A
    assert safety.check_controller("A", BoardInfo(n_controllers=2, controller_names=["F", "A"]), up) == (None, 1)
    assert "no PONG" in safety.check_controller("C", BoardInfo(n_controllers=None), up)[0]
    assert "latched" in safety.check_controller(
        "C", BoardInfo(n_controllers=3, faults=1, controller_names=["A", "C", "F"]), up)[0]
    assert "down" in safety.check_controller("C", b, LinkInfo(connected=False))[0]
    assert "read-only" in safety.check_scale(0.5, LinkInfo(connected=True, read_only=True))
    for bad in (0.0, -0.1, 1.01, float("nan")):
        assert safety.check_scale(bad, up)
    assert safety.check_scale(1.0, up) is None and safety.check_scale(0.05, up) is None
