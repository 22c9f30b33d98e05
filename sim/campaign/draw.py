"""Cases and their seeded draws: a case's rig and noise depend on (seed, sample) only.

Case index = (sample * n_controllers + controller) * n_scales + scale, in the file's order; every
controller and scale of a sample runs on the same drawn rig with the same noise seed, so the
controllers are compared on the same rigs (paired, as a commissioning engineer would).

Each parameter of each sample has its own stream, numpy's SeedSequence(seed, spawn_key=(sample,
crc32(name))): adding a parameter to the file does not move the others' draws, and drawing
sample 7 alone gives what drawing samples 0-49 gives for it.  One uniform u per draw; a uniform
is low + u (high - low), a normal truncated to [low, high] is its inverse CDF at u (exact, no
rejection loop).
"""
from __future__ import annotations

import zlib
from dataclasses import dataclass

import numpy as np
from scipy.special import ndtr, ndtri

from sim.campaign.spec import Campaign, Dist

NOISE_STREAM = "noise_seed"


@dataclass(frozen=True)
class Case:
    index: int
    sample: int
    controller: str
    scale: float
    noise_seed: int
    values: tuple[tuple[str, float], ...]     # (C field name, drawn value in the rig file's unit)


def _u(seed: int, sample: int, stream: str) -> np.random.Generator:
    ss = np.random.SeedSequence(int(seed), spawn_key=(int(sample), zlib.crc32(stream.encode())))
    return np.random.Generator(np.random.PCG64(ss))


def draw_value(d: Dist, u: float) -> float:
    """The value at uniform u in [0, 1) of distribution d."""
    if d.dist == "uniform":
        return float(d.low + u * (d.high - d.low))
    a, b = ndtr((d.low - d.mean) / d.std), ndtr((d.high - d.mean) / d.std)
    x = float(d.mean + d.std * ndtri(a + u * (b - a)))
    return min(max(x, d.low), d.high)          # rounding at the tails


def draw_sample(c: Campaign, sample: int) -> tuple[int, dict[str, float]]:
    """(noise seed, {parameter: value}) of one sample rig."""
    noise = int(_u(c.seed, sample, NOISE_STREAM).integers(0, 2 ** 62))
    return noise, {d.name: draw_value(d, float(_u(c.seed, sample, d.name).random())) for d in c.dists}


def case_index(c: Campaign, sample: int, controller: int, scale: int) -> int:
    return (sample * len(c.controllers) + controller) * len(c.scales) + scale


def all_cases(c: Campaign) -> list[Case]:
    out = []
    for s in range(c.samples):
        noise, vals = draw_sample(c, s)
        items = tuple(vals.items())
        for ci, ctrl in enumerate(c.controllers):
            for si, scale in enumerate(c.scales):
                out.append(Case(case_index(c, s, ci, si), s, ctrl, scale, noise, items))
    return out
