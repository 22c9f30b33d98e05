"""Typed records of the two documents that cross stages: the suite file and the firmware model.

Why msgspec: its Structs are typed records with fixed attributes (a misspelt field in code is an
AttributeError, not a silent default), and msgspec.convert checks a loaded document against them
in one pass, naming the place of the first problem ("Expected `array`, got `str` - at
`$.controllers.A.kfb_sos[0]`"); it has no dependencies and converts the suite's large arrays
fast.  jsonschema would check the dicts but give no typed record; pydantic does both but brings a
larger dependency for no gain here.  Unknown fields are refused, so a misspelt key in a file fails
at load (ODrive checks its interface file the same way before it renders C from it).
"""
from __future__ import annotations

from typing import Annotated

import msgspec
from msgspec import Meta, Struct

from .errors import InputError

Floats = list[float]
SosRow = Annotated[list[float], Meta(min_length=6, max_length=6)]


class _Record(Struct, forbid_unknown_fields=True, omit_defaults=True):
    pass


class Tf(_Record):
    """Transfer function, descending powers (of s, or of z with dt)."""
    num: Floats
    den: Floats


class TfZ(Tf):
    dt: float


class NominalPlant(_Record):
    continuous: Tf | None = None
    lvdt_output: Tf | None = None
    discrete: TfZ | None = None


class Uncertainty(_Record):
    freqs_hz: Floats = []
    m_nominal: Floats = []
    m_fit: Floats = []
    m_resolved: Floats = []      # M over deviations beyond two standard errors: what W_r bounds


class Condition11(_Record):
    amplitude_mm: float
    in_range: bool
    peak: float
    peak_freq_hz: float
    met: bool
    condition: str = ""          # the operating condition of the response (a family design)


class ConditionFamily(_Record):
    """The responses of one operating condition in a family design: their M about the nominal."""
    max_m: float
    m: Floats = []


class KrCandidate(_Record):
    """One robustly stable learning gain of the chosen Q and its predicted steady-state error (m)."""
    k_r: float
    level: float
    predicted_rms_m: float
    repeatable_rms_m: float
    non_repeating_rms_m: float


class KrRule(_Record):
    """How k_r was chosen (generator.design.plugins.predicted_error_rms)."""
    rule: str
    candidates: list[KrCandidate] = []


class RcPlugin(_Record):
    """Repetitive plug-in (generator.design.repetitive.RepetitiveDesign as stored)."""
    n: int
    d: int
    k_r: float
    q_taps: Floats
    m_taps: Floats
    m_lead: int
    b_plus: Floats
    b_norm: float
    b_cl: Floats
    a_cl: Floats
    q_name: str = ""
    q_margin: float = 0.0
    m_cl_peak: float = 0.0
    k_r_rule: KrRule | None = None     # absent: a suite of the former rule (the largest stable k_r)


class FfPlugin(_Record):
    """ZPETC plug-in (generator.design.zpetc.ZpetcDesign as stored)."""
    d: int
    num: Floats
    preview: int
    b_a: Floats
    b_u: Floats
    a: Floats
    b: Floats


class Plugins(_Record):
    rc: RcPlugin
    ff: FfPlugin


class Controller(_Record):
    """One controller of the suite (generator.design.suite.design_range)."""
    range_amplitudes_mm: Floats
    break_frequency_rad_s: float
    rp_peak: float
    kfb_z: TfZ
    kfb_sos: list[SosRow]
    uncertainty: Uncertainty
    order_full: int
    order_kept: int
    regularisation: float | dict[str, float]
    condition_11: list[Condition11]
    stable: bool
    plugins: Plugins | None = None
    nominal_plant: NominalPlant | None = None
    wr: Tf | None = None
    rp_peak_omega_rad_s: float | None = None
    gamma: float | None = None
    reduction: str | None = None
    closed_loop_spectral_radius: float | None = None
    syntheses: int | None = None
    conditions: dict[str, ConditionFamily] | None = None    # a design over several operating conditions


Range = Annotated[list[float], Meta(min_length=2, max_length=2)]


class Band(_Record):
    """An operating band of a banded suite (schema hydracam-suite/2): the condition ranges it holds
    (key of generator.core.suitefile.BAND_KEYS -> [low, high], both inclusive; a key left out is
    not bounded), its controllers (range name -> key in the suite's `controllers`) and what it
    was designed from (the FRF files and the conditions of their sweeps)."""
    name: str
    controllers: dict[str, str]
    ranges: dict[str, Range] = {}
    frf: list[str] = []
    designed_at: list[str] = []
    note: str = ""


class Suite(_Record):
    """The suite document (schema hydracam-suite/1: one band, implicit; hydracam-suite/2: `bands`)."""
    schema: str
    sample_time_s: float
    controllers: dict[str, Controller]
    content_hash: str = ""
    source: str = ""
    frf_sha256: str = ""
    k_wp: float | None = None
    lvdt: Tf | None = None
    plugin_n_per_rev: int | None = None
    timing: dict | None = None
    bands: list[Band] | None = None


class FwRc(_Record):
    """Repetitive block as the C sees it: g = M * Q with its lead, Q, buffer size, and 1/B+ as
    DF2T sections [b0, b1, b2, a1, a2] (scipy signs; none when 1/B+ is folded into g)."""
    n: int
    g_taps: Floats
    g_lead: int
    q_taps: Floats
    q_lead: int
    size: int
    sec: list[Annotated[list[float], Meta(min_length=5, max_length=5)]]
    # k_relearn / k_r: the factor on the memory's learning input in a relearn window (after a switch
    # into the controller or a master speed change; generator.codegen.fwmodel.relearn_gain); 1: none
    relearn_beta: float = 1.0


class FwFf(_Record):
    num: Floats
    preview: int
    p: int
    b_a: Floats
    hist_len: int


class FwController(_Record):
    name: str
    sos: list[Annotated[list[float], Meta(min_length=5, max_length=5)]]
    rc: FwRc
    ff: FwFf


class FwCam(_Record):
    n: int
    table_m: Floats
    alt_m: list[Floats] = []     # select_cam's further tables (same n), absent when none
    blend_rev: float = 0.25      # master revolutions a table change blends over


class FwSelRow(_Record):
    index: int                   # controller index in the generated firmware
    name: str
    top_m: float                 # top of its design range (amplitude it covers)
    band: int = 0                # its operating band (a banded suite; generator.codegen.selection)


class FwSelExcluded(_Record):
    name: str
    why: str


class FwSelection(_Record):
    """Automatic selection table (generator.codegen.selection): eligible controllers by range top."""
    cam_amp_m: float
    margin: float
    hysteresis: float
    validated: bool
    table: list[FwSelRow]
    excluded: list[FwSelExcluded] = []
    note: str = ""


class FwBand(_Record):
    """An operating band of a banded board: its condition ranges (absent = unbounded) and its
    controllers (indices, the same ranges in each band)."""
    name: str
    controllers: list[int]
    oil_temp_c: Range | None = None
    mass_kg: Range | None = None


class FwMaster(_Record):
    """The master speed range a build serves (generator.core.master) and its memory interpolator."""
    rpm_min: float
    rpm_max: float
    interp: int = 4


class FirmwareModel(_Record):
    """The flat model the templates render (schema hydracam-fwmodel/3, generator.codegen.fwmodel)."""
    schema: str
    suite_hash: str
    generator_version: str
    dt: float
    cam: FwCam
    u_limit_m: float
    controllers: list[FwController]
    selection: FwSelection | None = None
    master: FwMaster | None = None
    bands: list[FwBand] | None = None
    pong_names: str = ""         # a banded board's PONG names: one band's ranges ("A,F")


def check(doc, record_type, where: str):
    """doc converted to record_type; a mismatch is one InputError naming `where` and the place."""
    try:
        return msgspec.convert(doc, record_type)
    except msgspec.ValidationError as exc:
        raise InputError(f"{where}: {exc}") from None
