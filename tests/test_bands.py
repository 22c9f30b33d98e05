"""Operating bands (issue 25): the banded suite (schema hydracam-suite/2) and its loader, the band
spec, the selection by band then by motion (with the master speed, issue 29 item 5) in C against
its Python twin, and set_condition on the generated firmware closed around a plant: the band
follows the measured condition, a condition outside every band is refused and the band kept, a
band change while tracking goes through the bumpless switch, telemetry carries the band."""
import json
import shutil
import subprocess

import numpy as np
import pytest

from testsupport import fw_fixtures as fx
from generator.codegen import render as fw
from generator.codegen import selection
from generator.codegen.fwmodel import build_firmware_model, controller_order
from generator.core import wire as pr
from generator.core.errors import InputError
from generator.core.suitefile import band_of, band_suite, bands, load_suite, write_suite
from generator.design.bands import assemble, load_band_spec

RANGES = {"A": [0.5], "F": [0.5, 1.0, 2.0, 3.0, 4.0, 5.0]}
COLD = {"oil_temp_c": [20.0, 40.0], "mass_kg": [8.0, 11.0]}
WARM = {"oil_temp_c": [40.0, 60.0], "mass_kg": [8.0, 11.0]}


def _one_band_suite():
    s = fx.make_suite(("A", "F"))
    for n, r in RANGES.items():
        s["controllers"][n]["range_amplitudes_mm"] = r
    s["frf_sha256"] = "0" * 64
    return s


def _banded(tmp_path):
    """Two bands (cold, warm), each the hand-made A and F; written and loaded as a suite file."""
    spec = {"path": tmp_path / "bands.toml", "ranges": ["A", "F"],
            "bands": [{"name": "cold", "ranges": COLD, "frf": [tmp_path / "c.csv"], "designed_at": ["oil_temp_c=30"]},
                      {"name": "warm", "ranges": WARM, "frf": [tmp_path / "w.csv"], "designed_at": ["oil_temp_c=50"]}]}
    doc = assemble(spec, [_one_band_suite(), _one_band_suite()])
    write_suite(doc, tmp_path / "suite.json")
    return load_suite(tmp_path / "suite.json")


def test_banded_suite_round_trip_and_old_suites_are_one_band(tmp_path):
    s = _banded(tmp_path)
    assert s["schema"] == "hydracam-suite/2" and [b["name"] for b in s["bands"]] == ["cold", "warm"]
    assert sorted(s["controllers"]) == ["cold/A", "cold/F", "warm/A", "warm/F"]
    one = band_suite(s, s["bands"][1])
    assert one["schema"] == "hydracam-suite/1" and sorted(one["controllers"]) == ["A", "F"]
    assert one["controllers"]["F"] == s["controllers"]["warm/F"]
    old = _one_band_suite()
    (b,) = bands(old)
    assert b["ranges"] == {} and b["controllers"] == {"A": "A", "F": "F"}
    assert band_of([b], {"oil_temp_c": 99.0}) is b       # unbounded: every condition selects it
    # the first band whose ranges hold it (edges inclusive); outside every band: none
    bl = bands(s)
    assert band_of(bl, {"oil_temp_c": 40.0, "mass_kg": 9.5})["name"] == "cold"
    assert band_of(bl, {"oil_temp_c": 40.001, "mass_kg": 9.5})["name"] == "warm"
    assert band_of(bl, {"oil_temp_c": 61.0, "mass_kg": 9.5}) is None
    assert band_of(bl, {"oil_temp_c": 30.0}) is None                # a bounded key not given: not held


@pytest.mark.parametrize("edit, words", [
    (lambda d: d["bands"][1]["controllers"].pop("A"), "every band carries the same ranges"),
    (lambda d: d["bands"][0]["ranges"].update(p_supply_pa=[1.0, 2.0]), "unknown condition 'p_supply_pa'"),
    (lambda d: d["bands"][0]["ranges"].update(oil_temp_c=[50.0, 20.0]), "is empty"),
    (lambda d: d["bands"][1].update(name="cold"), "given twice"),
    (lambda d: d["bands"][1]["controllers"].update(F="cold/F"), "is in bands cold and warm"),
    (lambda d: d.update(schema="hydracam-suite/1"), "'bands' needs schema"),
])
def test_bad_bands_are_one_line(tmp_path, edit, words):
    from generator.core.suitefile import content_hash
    doc = json.loads(json.dumps(_banded(tmp_path)))
    edit(doc)
    doc["content_hash"] = content_hash(doc)
    p = tmp_path / "bad.json"
    p.write_text(json.dumps(doc))
    with pytest.raises(InputError, match=words) as e:
        load_suite(p)
    assert "\n" not in str(e.value)


def test_band_spec_is_checked(tmp_path):
    good = ('schema = "hydracam-bands/1"\nranges = ["A", "F"]\n[[band]]\nname = "b1"\noil_temp_c = [20, 30]\n'
            'frf = ["x.csv"]\ndesigned_at = ["oil_temp_c=25,mass_kg=9.5"]\n')
    (tmp_path / "s.toml").write_text(good)
    spec = load_band_spec(tmp_path / "s.toml")
    assert spec["bands"][0]["ranges"] == {"oil_temp_c": [20.0, 30.0]} and spec["ranges"] == ["A", "F"]
    (tmp_path / "s2.toml").write_text(good + '[band.frf_by_range]\nA = ["y.csv", "z.csv"]\n')
    assert [p.name for p in load_band_spec(tmp_path / "s2.toml")["bands"][0]["frf_by_range"]["A"]] == ["y.csv", "z.csv"]
    (tmp_path / "s4.toml").write_text(good + 'memory_frf = ["y.csv", "z.csv"]\n')
    assert [p.name for p in load_band_spec(tmp_path / "s4.toml")["bands"][0]["memory_frf"]] == ["y.csv", "z.csv"]
    (tmp_path / "s5.toml").write_text(good + 'memory_frf = "y.csv"\n')
    with pytest.raises(InputError, match="memory_frf must be a list"):
        load_band_spec(tmp_path / "s5.toml")
    (tmp_path / "s3.toml").write_text(good + '[band.frf_by_range]\nC = ["y.csv"]\n')
    with pytest.raises(InputError, match="frf_by_range"):
        load_band_spec(tmp_path / "s3.toml")
    for bad, words in ((good.replace("= [20, 30]", "= [30, 20]"), "low <= high"),
                       (good.replace("oil_temp_c=25", "oil_temp_c=35"), "outside the band"),
                       (good.replace('"A", "F"', '"A", "Z"'), "ranges"),
                       (good.replace("frf =", "frq ="), "unknown key")):
        (tmp_path / "b.toml").write_text(bad)
        with pytest.raises(InputError, match=words):
            load_band_spec(tmp_path / "b.toml")
    # the repository's band spec loads, and its bands cover the tolerance spec's ranges
    from pathlib import Path
    spec = load_band_spec(Path(__file__).resolve().parents[1] / "examples" / "bands-drift.toml")
    bl = [{"ranges": b["ranges"]} for b in spec["bands"]]
    for t in np.linspace(20.0, 60.0, 41):
        for m in np.linspace(9.5 * 0.85, 9.5 * 1.15, 31):
            assert band_of(bl, {"oil_temp_c": float(t), "mass_kg": float(m)}) is not None, (t, m)


def _model(tmp_path):
    s = _banded(tmp_path)
    return build_firmware_model(s, controller_order(s["controllers"]), fx.cam_table(), suite_hash=s["content_hash"])


def test_banded_model_orders_band_by_band(tmp_path):
    m = _model(tmp_path)
    assert [c["name"] for c in m["controllers"]] == ["A0", "F0", "A1", "F1"]
    assert m["pong_names"] == "A,F"                  # PONG: one band's ranges (NAMES_LEN stays 32)
    assert [(b["name"], b["controllers"]) for b in m["bands"]] == [("cold", [0, 1]), ("warm", [2, 3])]
    assert [(r["index"], r.get("band", 0)) for r in m["selection"]["table"]] == [(0, 0), (1, 0), (2, 1), (3, 1)]
    s = _banded(tmp_path)
    with pytest.raises(InputError, match="every band's controllers"):
        build_firmware_model(s, ["cold/A", "cold/F"], fx.cam_table(), suite_hash=s["content_hash"])


pytestmark = pytest.mark.skipif(shutil.which("gcc") is None, reason="gcc not installed")


@pytest.fixture(scope="module")
def sel_lib(tmp_path_factory):
    import cffi
    tmp = tmp_path_factory.mktemp("bands")
    model = _model(tmp)
    out = tmp / "fw"
    fw.render(model, "host", out)
    so = out / "libsel.so"
    subprocess.run(["gcc", "-std=c99", "-O2", *fw.WARN, "-fPIC", "-shared", str(out / "hc_select.c"),
                    "-o", str(so)], check=True)
    ffi = cffi.FFI()
    ffi.cdef("uint32_t hc_select(uint32_t current, double scale, double cam_amp_m, double speed_ratio, "
             "uint32_t band, uint8_t *reason); uint32_t hc_select_band(double oil_temp_c, double tool_mass_kg);")
    return model, ffi, ffi.dlopen(str(so))


def test_c_band_and_speed_selection_equal_python_twin(sel_lib):
    model, ffi, lib = sel_lib
    sel, bl = model["selection"], model["bands"]
    why = ffi.new("uint8_t *")
    for t in (-25.0, 19.9, 20.0, 33.0, 40.0, 40.5, 60.0, 60.1):
        for m in (7.9, 8.0, 9.5, 11.0, 11.1):
            b, ok = selection.select_band(bl, t, m)
            assert lib.hc_select_band(t, m) == (b if ok else len(bl)), (t, m)
    n = 0
    for band in (0, 1):
        for cur in (0, 1, 2, 3, 9):
            for scale in (0.0, 0.05, 0.1, 0.11, 0.5, 1.0):
                for rho in (0.0, 0.25, 0.5, 0.9, 1.0, 1.1, 1.5):
                    got = lib.hc_select(cur, scale, sel["cam_amp_m"], rho, band, why)
                    assert (got, why[0]) == selection.select(sel, cur, scale, speed_ratio=rho, band=band)
                    assert got in model["bands"][band]["controllers"] or got == cur
                    n += 1
    assert n == 2 * 5 * 6 * 7
    # at the design speed the choice is the scale's alone; a faster master moves up, a slower down
    amp, mg = sel["cam_amp_m"], sel["margin"]
    s_af = 0.5e-3 / (amp * (1 + mg))                   # the A/F boundary scale at the design speed
    assert selection.select(sel, -1, 0.9 * s_af, speed_ratio=1.0) == selection.select(sel, -1, 0.9 * s_af)
    assert selection.select(sel, -1, 0.9 * s_af, speed_ratio=1.0)[0] == 0
    assert selection.select(sel, -1, 0.9 * s_af, speed_ratio=1.1)[0] == 1      # 0.9 x 1.21 > 1
    assert selection.select(sel, -1, 1.05 * s_af, speed_ratio=0.9)[0] == 0     # 1.05 x 0.9 < 1
    assert selection.select(sel, -1, 0.9 * s_af, speed_ratio=0.0)[0] == 0      # master stopped: the scale's


@pytest.fixture(scope="module")
def fw_lib(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("bands-fw")
    return fw.build_host_library(_model(tmp), tmp / "lib")


def _run(lib, n, events):
    rec = fx.c_closed_loop(fw.HostFirmware(lib), n, events, extra={"band": "band", "auto": "auto_select"})
    return rec, pr.FrameDecoder().feed(rec["tx"])


_changes = fx.changes


def test_set_condition_selects_the_band_then_the_motion(fw_lib):
    ev = {0: pr.encode_auto_select(1),
          3000: pr.encode_set_condition(2, 50.0, 9.5),      # the oil warms: band warm, its F
          6000: pr.encode_set_condition(3, 75.0, 9.5),      # outside every band: refused, warm kept
          7000: pr.encode_set_controller(4, 0),             # manual A0 (cold A)...
          8000: pr.encode_set_condition(5, 30.0, 9.5),      # ...then cold again: stays cold's A
          9000: pr.encode_set_condition(6, 45.0, 9.5)}      # manual: the same range of warm, A1
    rec, frames = _run(fw_lib, 11000, ev)
    c, b = rec["controller"], rec["band"]
    assert b[0] == 0 and c[0] == 1                          # auto at full scale in band 0: F0
    assert _changes(b) == [0, 1, 0, 1]
    assert _changes(c[:7000]) == [1, 3]                     # F0 -> F1 by the bumpless switch
    assert c[6999] == 3 and b[6999] == 1                    # the refused condition kept band and controller
    assert _changes(c[7000:8000])[-1] == 0 and c[8999] == 0 and c[-1] == 2
    acks = {f.values["cmd_seq"]: f.values for f in frames if f.name == "ack"}
    assert acks[2]["result"] == pr.RESULT["ACCEPTED"]
    assert acks[3]["result"] == pr.RESULT["REJECTED"] and acks[3]["reason"] == pr.REASON["NO_BAND"]
    assert acks[5]["result"] == acks[6]["result"] == pr.RESULT["ACCEPTED"]
    got = {}
    for f in frames:
        if f.name == "telemetry":
            for j in range(len(f.records)):
                got[f.values["first_index"] + j * f.values["decimation"]] = f.values["band"]
    assert len(got) == 11000 and all(got[i] == int(b[i]) for i in range(11000))


def test_a_rig_outside_every_band_is_a_row_not_a_run(tmp_path):
    from sim.campaign.runner import run_case_task
    s = _banded(tmp_path)
    payload = {"suite": s, "rig_path": "x.toml", "rig_name": "x", "rig_values": {"hydraulics_beta": 0.8e9,
                                                                                "actuator_mass": 9.5},
               "cam": None, "plugins": ["fb"], "rpm": 600, "settle_cycles": 5, "supervision": "reference",
               "bands": [{**b, "suite": band_suite(s, b)} for b in s["bands"]],
               "condition_model": {"t_ref": 40.0, "beta_temp_coeff": -0.0125, "beta_ref": 0.8e9}}
    case = {"index": 0, "sample": 0, "controller": "F", "scale": 1.0, "noise_seed": 0,
            "values": [("hydraulics_beta", 0.5e9)]}           # 0.5 GPa: oil at 70 C, beyond the warm band
    row = run_case_task(payload, case)
    assert row["status"] == "no band" and "oil_temp_c=70" in row["reason"] and "outside every band" in row["reason"]


def test_supervisor_shows_the_band_of_a_banded_board():
    from types import SimpleNamespace

    from supervisor.panels import board_text
    from supervisor.state import BoardInfo
    b = BoardInfo()
    b.controller, b.controller_names, b.band, b.n_controllers = 3, ["A", "F"], 1, 4   # PONG: one band's ranges
    text = board_text(SimpleNamespace(board=b, fault=None), None).plain
    assert "band        1 (its controllers: A1, F1)" in text
    assert "controller  F1" in text
    b.n_controllers = 2                              # a one-band board: no band line
    assert "band  " not in board_text(SimpleNamespace(board=b, fault=None), None).plain


def test_design_cli_band_errors_are_one_line(tmp_path, capsys):
    from generator import cli
    assert cli.main(["design", "--out", str(tmp_path / "s.json")]) == 2
    (tmp_path / "b.toml").write_text('schema = "hydracam-bands/0"\n')
    assert cli.main(["design", "--bands", str(tmp_path / "b.toml"), "--out", str(tmp_path / "s.json")]) == 2
    assert cli.main(["design", "--bands", str(tmp_path / "b.toml"), "--frf", "x.csv"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 3 and "--frf FILE" in err[0] and "hydracam-bands/1" in err[1] and "give no --frf" in err[2]
